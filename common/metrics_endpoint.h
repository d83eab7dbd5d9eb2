/** @file metrics_endpoint.h
 *  @brief The Prometheus HTTP endpoint every paintbrush process serves (prometheus-cpp): one
 *  registry of the process's own metrics, plus the standard process_* metrics (resident and
 *  virtual memory, CPU time, open and maximum fds, start time) read from /proc at scrape time,
 *  and the paintbrush_build_info{version,git_sha} gauge. */
#pragma once

#include <memory>
#include <string>

#include "common/status.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace pb {

class MetricsEndpoint {
 public:
  MetricsEndpoint();
  ~MetricsEndpoint();  // Stop()
  MetricsEndpoint(const MetricsEndpoint&) = delete;
  MetricsEndpoint& operator=(const MetricsEndpoint&) = delete;

  /// Serves GET /metrics over HTTP on `address` ("host:port", port 0 picks a free one):
  /// `registry` and the process_* metrics. Returns the bound port. At most once until Stop().
  absl::StatusOr<int> Expose(const std::string& address,
                             std::shared_ptr<prometheus::Registry> registry);
  /// Stops serving (civetweb takes up to ~2 s to join its threads); a no-op when not exposed.
  void Stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// What an endpoint serving `registry` answers: its families and the process_* ones, in the
/// Prometheus text exposition format.
std::string MetricsText(const prometheus::Registry& registry);

/// Registers paintbrush_build_info{version,git_sha} = 1 (the sha is the one at configure time).
void RegisterBuildInfo(prometheus::Registry& registry);

}  // namespace pb
