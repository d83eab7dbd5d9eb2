#include "renderer/renderer_metrics.h"

#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <array>

#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/code_counters.h"
#include "common/metrics_endpoint.h"

namespace pb {
namespace {

constexpr std::array<const char*, kNumRendererMethods> kMethodNames = {
    "Open", "Render", "Apply", "Checkpoint", "Export", "Close"};

// From a Checkpoint of a tiny model (~1 ms) to an Open or Export of a large mesh on CPU.
const prometheus::Histogram::BucketBoundaries& DurationBuckets() {
  static const auto* buckets = new prometheus::Histogram::BucketBoundaries{
      0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300};
  return *buckets;
}

}  // namespace

const char* RendererMethodName(RendererMethod method) {
  const int index = int(method);
  return index >= 0 && index < kNumRendererMethods ? kMethodNames[size_t(index)] : "unknown";
}

bool ParseRendererMethod(absl::string_view path, RendererMethod* method) {
  if (!absl::ConsumePrefix(&path, "/paintbrush.v1.Renderer/")) return false;
  for (int i = 0; i < kNumRendererMethods; ++i) {
    if (path == kMethodNames[size_t(i)]) {
      *method = RendererMethod(i);
      return true;
    }
  }
  return false;
}

struct RendererMetrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  std::array<CodeCounters, kNumRendererMethods> requests{};
  std::array<prometheus::Histogram*, kNumRendererMethods> durations{};
  prometheus::Gauge* in_flight = nullptr;
  prometheus::Gauge* edits = nullptr;
  prometheus::Gauge* charged = nullptr;
};

RendererMetrics::RendererMetrics(int64_t memory_budget_bytes) : impl_(std::make_unique<Impl>()) {
  prometheus::Registry& registry = *impl_->registry;
  auto& requests = prometheus::BuildCounter()
                       .Name("paintbrush_renderer_requests_total")
                       .Help("Renderer calls answered, by method and gRPC status code.")
                       .Register(registry);
  auto& durations = prometheus::BuildHistogram()
                        .Name("paintbrush_renderer_request_duration_seconds")
                        .Help("Renderer calls from arrival to the answer sent, by method.")
                        .Register(registry);
  for (int m = 0; m < kNumRendererMethods; ++m) {
    const std::string method = kMethodNames[size_t(m)];
    impl_->requests[size_t(m)] = CodeCounters(requests, {{"method", method}});
    impl_->durations[size_t(m)] = &durations.Add({{"method", method}}, DurationBuckets());
  }
  const auto gauge = [&](const char* name, const char* help) {
    return &prometheus::BuildGauge().Name(name).Help(help).Register(registry).Add({});
  };
  impl_->in_flight = gauge("paintbrush_renderer_in_flight_requests",
                           "Renderer calls arrived and not yet answered.");
  impl_->edits = gauge("paintbrush_renderer_edits", "Edits open on this renderer.");
  impl_->charged = gauge("paintbrush_renderer_memory_charged_bytes",
                         "Estimated memory of the open edits, charged against the budget.");
  gauge("paintbrush_renderer_memory_budget_bytes",
        "Estimated memory all open edits may take together.")
      ->Set(double(memory_budget_bytes));
  RegisterBuildInfo(registry);
}

RendererMetrics::~RendererMetrics() = default;

std::shared_ptr<prometheus::Registry> RendererMetrics::registry() const { return impl_->registry; }

void RendererMetrics::RecordRequest(RendererMethod method, absl::StatusCode code,
                                    absl::Duration duration) {
  const int m = int(method);
  if (m < 0 || m >= kNumRendererMethods) return;
  impl_->requests[size_t(m)].Increment(code);
  impl_->durations[size_t(m)]->Observe(absl::ToDoubleSeconds(duration));
}

void RendererMetrics::AddInFlight(int delta) { impl_->in_flight->Increment(delta); }

void RendererMetrics::SetEdits(int edits, int64_t charged_bytes) {
  impl_->edits->Set(edits);
  impl_->charged->Set(double(charged_bytes));
}

std::string RendererMetrics::Text() const { return MetricsText(*impl_->registry); }

}  // namespace pb
