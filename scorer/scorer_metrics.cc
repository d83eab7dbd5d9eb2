#include "scorer/scorer_metrics.h"

#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <array>

#include "absl/strings/str_cat.h"
#include "common/code_counters.h"
#include "common/metrics_endpoint.h"

namespace pb {
namespace {

// From a 0.5 ms mock pass to a minute-long CPU forward pass of a real UNet.
const prometheus::Histogram::BucketBoundaries& DurationBuckets() {
  static const auto* buckets = new prometheus::Histogram::BucketBoundaries{
      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60};
  return *buckets;
}

const prometheus::Histogram::BucketBoundaries& BatchBuckets() {
  static const auto* buckets =
      new prometheus::Histogram::BucketBoundaries{1, 2, 4, 8, 16, 32, 64, 128, 256};
  return *buckets;
}

}  // namespace

struct ScorerMetrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  CodeCounters requests;
  prometheus::Histogram* request_duration = nullptr;
  prometheus::Histogram* queue_duration = nullptr;
  prometheus::Histogram* compute_duration = nullptr;
  prometheus::Histogram* batch_size = nullptr;
  prometheus::Gauge* pending = nullptr;
};

ScorerMetrics::ScorerMetrics(int stage) : impl_(std::make_unique<Impl>()) {
  prometheus::Registry& registry = *impl_->registry;
  const prometheus::Labels labels{{"stage", absl::StrCat(stage)}};
  auto& requests = prometheus::BuildCounter()
                       .Name("paintbrush_scorer_requests_total")
                       .Help("Score calls answered, by gRPC status code.")
                       .Register(registry);
  impl_->requests = CodeCounters(requests, labels);
  const auto histogram = [&](const char* name, const char* help,
                             const prometheus::Histogram::BucketBoundaries& buckets) {
    return &prometheus::BuildHistogram().Name(name).Help(help).Register(registry).Add(labels,
                                                                                      buckets);
  };
  impl_->request_duration = histogram("paintbrush_scorer_request_duration_seconds",
                                      "Score calls from arrival to answer.", DurationBuckets());
  impl_->queue_duration =
      histogram("paintbrush_scorer_queue_duration_seconds",
                "Time a request waited in the batcher before its forward pass.", DurationBuckets());
  impl_->compute_duration =
      histogram("paintbrush_scorer_compute_duration_seconds",
                "Forward pass (ScoreMany) a request was part of.", DurationBuckets());
  impl_->batch_size = histogram("paintbrush_scorer_batch_size",
                                "Views per forward pass (dynamic batching).", BatchBuckets());
  impl_->pending = &prometheus::BuildGauge()
                        .Name("paintbrush_scorer_pending_requests")
                        .Help("Score calls accepted and not yet answered.")
                        .Register(registry)
                        .Add(labels);
  RegisterBuildInfo(registry);
}

ScorerMetrics::~ScorerMetrics() = default;

std::shared_ptr<prometheus::Registry> ScorerMetrics::registry() const { return impl_->registry; }

void ScorerMetrics::RecordRequest(absl::StatusCode code, absl::Duration duration) {
  impl_->requests.Increment(code);
  impl_->request_duration->Observe(absl::ToDoubleSeconds(duration));
}

void ScorerMetrics::RecordQueueAndCompute(absl::Duration queue, absl::Duration compute) {
  impl_->queue_duration->Observe(absl::ToDoubleSeconds(queue));
  impl_->compute_duration->Observe(absl::ToDoubleSeconds(compute));
}

void ScorerMetrics::RecordBatch(int views) { impl_->batch_size->Observe(views); }

void ScorerMetrics::AddPending(int delta) { impl_->pending->Increment(delta); }

std::string ScorerMetrics::Text() const { return MetricsText(*impl_->registry); }

}  // namespace pb
