#include "coordinator/internal/coordinator_metrics.h"

#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <vector>

#include "absl/strings/str_cat.h"
#include "common/code_counters.h"
#include "common/metrics_endpoint.h"

namespace pb {
namespace {

// paintbrush.v1.EditService's methods, the `method` label's values.
constexpr const char* kMethods[] = {"Submit", "Get", "Watch", "Cancel", "List"};

constexpr EditState kStates[] = {EditState::kQueued, EditState::kRunning, EditState::kSucceeded,
                                 EditState::kFailed, EditState::kCancelled};

// From a mock-scored toy step (ms) to a paper-sized CPU step (tens of seconds).
prometheus::Histogram::BucketBoundaries DurationBuckets() {
  return {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120};
}

}  // namespace

struct CoordinatorMetrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  prometheus::Counter* steps = nullptr;
  prometheus::Histogram* step_duration = nullptr;
  std::vector<prometheus::Histogram*> fanout;
  std::vector<prometheus::Counter*> retries;
  prometheus::Counter* failovers = nullptr;
  prometheus::Counter* submitted = nullptr;
  std::map<EditState, prometheus::Gauge*> edits;
  prometheus::Gauge* queue = nullptr;
  prometheus::Gauge* running = nullptr;
  std::map<std::string, CodeCounters> requests;
  std::map<std::string, prometheus::Histogram*> request_duration;
};

CoordinatorMetrics::CoordinatorMetrics(int stages) : impl_(std::make_unique<Impl>()) {
  prometheus::Registry& r = *impl_->registry;
  impl_->steps = &prometheus::BuildCounter()
                      .Name("paintbrush_coordinator_steps_total")
                      .Help("Optimization steps completed, all edits.")
                      .Register(r)
                      .Add({});
  impl_->step_duration =
      &prometheus::BuildHistogram()
           .Name("paintbrush_coordinator_step_duration_seconds")
           .Help("One step of one edit: render, scoring fan-out, apply (and checkpoints).")
           .Register(r)
           .Add({}, DurationBuckets());
  auto& fanout = prometheus::BuildHistogram()
                     .Name("paintbrush_coordinator_stage_fanout_duration_seconds")
                     .Help(
                         "One step's scoring requests to one stage pool, sent together, until the "
                         "last answer.")
                     .Register(r);
  auto& retries =
      prometheus::BuildCounter()
          .Name("paintbrush_coordinator_stage_retries_total")
          .Help("Score calls sent again after UNAVAILABLE or DEADLINE_EXCEEDED (another replica).")
          .Register(r);
  for (int s = 1; s <= stages; ++s) {
    impl_->fanout.push_back(&fanout.Add({{"stage", absl::StrCat(s)}}, DurationBuckets()));
    impl_->retries.push_back(&retries.Add({{"stage", absl::StrCat(s)}}));
  }
  impl_->failovers =
      &prometheus::BuildCounter()
           .Name("paintbrush_coordinator_renderer_failovers_total")
           .Help("Edits moved to another renderer from their checkpoint after a renderer failed.")
           .Register(r)
           .Add({});
  impl_->submitted = &prometheus::BuildCounter()
                          .Name("paintbrush_coordinator_edits_submitted_total")
                          .Help("Edits accepted by Submit.")
                          .Register(r)
                          .Add({});
  auto& edits = prometheus::BuildGauge()
                    .Name("paintbrush_coordinator_edits")
                    .Help("Edits in the job store, by state.")
                    .Register(r);
  for (EditState s : kStates) impl_->edits[s] = &edits.Add({{"state", EditStateName(s)}});
  impl_->queue = &prometheus::BuildGauge()
                      .Name("paintbrush_coordinator_queue_length")
                      .Help("Edits waiting for a free slot.")
                      .Register(r)
                      .Add({});
  impl_->running = &prometheus::BuildGauge()
                        .Name("paintbrush_coordinator_running_edits")
                        .Help("Edits being optimized now.")
                        .Register(r)
                        .Add({});
  auto& requests = prometheus::BuildCounter()
                       .Name("paintbrush_coordinator_requests_total")
                       .Help("EditService calls answered, by method and gRPC status code.")
                       .Register(r);
  auto& request_duration = prometheus::BuildHistogram()
                               .Name("paintbrush_coordinator_request_duration_seconds")
                               .Help("EditService calls from arrival to the answer sent (a Watch: its whole stream).")
                               .Register(r);
  for (const char* method : kMethods) {
    impl_->requests[method] = CodeCounters(requests, {{"method", method}});
    impl_->request_duration[method] = &request_duration.Add({{"method", method}}, DurationBuckets());
  }
  RegisterBuildInfo(r);
}

void CoordinatorMetrics::RecordRequest(const std::string& method, absl::StatusCode code, absl::Duration duration) {
  const auto it = impl_->requests.find(method);
  if (it == impl_->requests.end()) return;
  it->second.Increment(code);
  impl_->request_duration[method]->Observe(absl::ToDoubleSeconds(duration));
}

CoordinatorMetrics::~CoordinatorMetrics() = default;

std::shared_ptr<prometheus::Registry> CoordinatorMetrics::registry() const { return impl_->registry; }

void CoordinatorMetrics::RecordStep(double seconds) {
  impl_->steps->Increment();
  impl_->step_duration->Observe(seconds);
}

void CoordinatorMetrics::RecordFanout(int stage, double seconds) {
  if (stage >= 1 && stage <= int(impl_->fanout.size())) impl_->fanout[stage - 1]->Observe(seconds);
}

void CoordinatorMetrics::RecordRetry(int stage) {
  if (stage >= 1 && stage <= int(impl_->retries.size())) impl_->retries[stage - 1]->Increment();
}

void CoordinatorMetrics::RecordFailover() { impl_->failovers->Increment(); }
void CoordinatorMetrics::RecordSubmit() { impl_->submitted->Increment(); }

void CoordinatorMetrics::SetEdits(const std::map<EditState, int>& by_state, int queue_length,
                                  int running) {
  for (EditState s : kStates) {
    auto it = by_state.find(s);
    impl_->edits[s]->Set(it == by_state.end() ? 0 : it->second);
  }
  impl_->queue->Set(queue_length);
  impl_->running->Set(running);
}

std::string CoordinatorMetrics::Text() const { return MetricsText(*impl_->registry); }

}  // namespace pb
