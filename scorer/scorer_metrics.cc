#include "scorer/scorer_metrics.h"

#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <array>
#include <exception>
#include <mutex>

#include "absl/strings/str_cat.h"

#ifndef PB_VERSION
#define PB_VERSION "unknown"
#endif
#ifndef PB_GIT_SHA
#define PB_GIT_SHA "unknown"
#endif

namespace pb {
namespace {

// absl status codes 0..16 are the gRPC codes; anything else is reported as UNKNOWN.
constexpr int kNumCodes = 17;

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
  std::array<prometheus::Counter*, kNumCodes> requests{};
  prometheus::Histogram* request_duration = nullptr;
  prometheus::Histogram* queue_duration = nullptr;
  prometheus::Histogram* compute_duration = nullptr;
  prometheus::Histogram* batch_size = nullptr;
  prometheus::Gauge* pending = nullptr;
  std::mutex exposer_mutex;
  std::unique_ptr<prometheus::Exposer> exposer;
};

ScorerMetrics::ScorerMetrics(int stage) : impl_(std::make_unique<Impl>()) {
  prometheus::Registry& registry = *impl_->registry;
  const prometheus::Labels labels{{"stage", absl::StrCat(stage)}};
  auto& requests = prometheus::BuildCounter()
                       .Name("paintbrush_scorer_requests_total")
                       .Help("Score calls answered, by gRPC status code.")
                       .Register(registry);
  // Every code gets a series up front, so rate() over an error code is 0 rather than absent.
  for (int code = 0; code < kNumCodes; ++code) {
    prometheus::Labels with_code = labels;
    with_code["code"] = absl::StatusCodeToString(absl::StatusCode(code));
    impl_->requests[code] = &requests.Add(with_code);
  }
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
  prometheus::BuildGauge()
      .Name("paintbrush_build_info")
      .Help("Build of this binary; the value is always 1.")
      .Register(registry)
      .Add({{"version", PB_VERSION}, {"git_sha", PB_GIT_SHA}})
      .Set(1);
}

ScorerMetrics::~ScorerMetrics() { StopExposer(); }

absl::StatusOr<int> ScorerMetrics::Expose(const std::string& address) {
  std::lock_guard<std::mutex> lock(impl_->exposer_mutex);
  if (impl_->exposer != nullptr) {
    return absl::FailedPreconditionError("metrics: already exposed");
  }
  // civetweb reports a bind failure by throwing from the Exposer's constructor.
  try {
    impl_->exposer = std::make_unique<prometheus::Exposer>(address, /*num_threads=*/2);
  } catch (const std::exception& e) {
    return absl::UnavailableError(
        absl::StrCat("metrics: cannot serve on ", address, ": ", e.what()));
  }
  impl_->exposer->RegisterCollectable(impl_->registry);
  const std::vector<int> ports = impl_->exposer->GetListeningPorts();
  if (ports.empty()) {
    return absl::InternalError(absl::StrCat("metrics: no port bound on ", address));
  }
  return ports.front();
}

void ScorerMetrics::StopExposer() {
  std::unique_ptr<prometheus::Exposer> exposer;
  {
    std::lock_guard<std::mutex> lock(impl_->exposer_mutex);
    exposer = std::move(impl_->exposer);
  }
}

void ScorerMetrics::RecordRequest(absl::StatusCode code, absl::Duration duration) {
  const int index =
      int(code) >= 0 && int(code) < kNumCodes ? int(code) : int(absl::StatusCode::kUnknown);
  impl_->requests[index]->Increment();
  impl_->request_duration->Observe(absl::ToDoubleSeconds(duration));
}

void ScorerMetrics::RecordQueueAndCompute(absl::Duration queue, absl::Duration compute) {
  impl_->queue_duration->Observe(absl::ToDoubleSeconds(queue));
  impl_->compute_duration->Observe(absl::ToDoubleSeconds(compute));
}

void ScorerMetrics::RecordBatch(int views) { impl_->batch_size->Observe(views); }

void ScorerMetrics::AddPending(int delta) { impl_->pending->Increment(delta); }

std::string ScorerMetrics::Text() const {
  return prometheus::TextSerializer().Serialize(impl_->registry->Collect());
}

}  // namespace pb
