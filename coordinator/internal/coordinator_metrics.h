/** @file coordinator_metrics.h
 *  @brief The coordinator's Prometheus metrics (prometheus-cpp), in base units:
 *  paintbrush_coordinator_steps_total, _step_duration_seconds histogram,
 *  _edits{state} and _queue_length / _running_edits gauges, _edits_submitted_total,
 *  _stage_fanout_duration_seconds{stage} histogram, _stage_retries_total{stage},
 *  _renderer_failovers_total, _requests_total{method,code} and _request_duration_seconds{method}
 *  of the EditService calls, and paintbrush_build_info. */
#pragma once

#include <map>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "common/status.h"
#include "coordinator/job_store.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace pb {

class CoordinatorMetrics {
 public:
  /// `stages`: the number of cascade stages (one series per stage label).
  explicit CoordinatorMetrics(int stages);
  ~CoordinatorMetrics();
  CoordinatorMetrics(const CoordinatorMetrics&) = delete;
  CoordinatorMetrics& operator=(const CoordinatorMetrics&) = delete;

  /// What the coordinator's /metrics serves (CoordinatorServerOptions::metrics).
  std::shared_ptr<prometheus::Registry> registry() const;

  void RecordStep(double seconds);
  void RecordFanout(int stage, double seconds);
  void RecordRetry(int stage);
  void RecordFailover();
  void RecordSubmit();
  /// One EditService call ended ("Submit", "Get", "Watch", "Cancel", "List"; others ignored).
  void RecordRequest(const std::string& method, absl::StatusCode code, absl::Duration duration);
  /// Snapshot of the job table and the scheduler (called periodically).
  void SetEdits(const std::map<EditState, int>& by_state, int queue_length, int running);

  std::string Text() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
