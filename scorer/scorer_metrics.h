/** @file scorer_metrics.h
 *  @brief The Prometheus metrics of one scorer process (prometheus-cpp), in base units:
 *  paintbrush_scorer_requests_total{stage,code}, paintbrush_scorer_request_duration_seconds,
 *  _queue_duration_seconds and _compute_duration_seconds{stage} histograms,
 *  paintbrush_scorer_batch_size{stage} histogram, paintbrush_scorer_pending_requests{stage}
 *  gauge and paintbrush_build_info{version,git_sha} = 1. */
#pragma once

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "common/status.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace pb {

class ScorerMetrics {
 public:
  /// Registers the metrics; `stage` is the value of every series' stage label.
  explicit ScorerMetrics(int stage);
  ~ScorerMetrics();
  ScorerMetrics(const ScorerMetrics&) = delete;
  ScorerMetrics& operator=(const ScorerMetrics&) = delete;

  /// What the server's /metrics serves (GrpcServerSpec::metrics).
  std::shared_ptr<prometheus::Registry> registry() const;

  /// One answered Score call: its status code and time from arrival to answer.
  void RecordRequest(absl::StatusCode code, absl::Duration duration);
  /// Time a request waited in the batcher, and the forward pass it was part of.
  void RecordQueueAndCompute(absl::Duration queue, absl::Duration compute);
  /// Views in one ScoreMany call.
  void RecordBatch(int views);
  /// Requests accepted and not yet answered.
  void AddPending(int delta);

  /// The current values in the Prometheus text exposition format (what /metrics serves).
  std::string Text() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
