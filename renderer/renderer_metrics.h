/** @file renderer_metrics.h
 *  @brief The Prometheus metrics of one renderer process (prometheus-cpp), in base units:
 *  paintbrush_renderer_requests_total{method,code}, paintbrush_renderer_request_duration_seconds
 *  {method} histogram, paintbrush_renderer_in_flight_requests, paintbrush_renderer_edits,
 *  paintbrush_renderer_memory_budget_bytes and _memory_charged_bytes gauges, the standard
 *  process_* metrics (resident and virtual memory, CPU time, open fds, start time) and
 *  paintbrush_build_info{version,git_sha} = 1. */
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "common/status.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace pb {

/// The RPCs of paintbrush.v1.Renderer, the values of the `method` label.
enum class RendererMethod { kOpen, kRender, kApply, kCheckpoint, kExport, kClose };
constexpr int kNumRendererMethods = 6;

/// "Open", "Render", ... (the RPC's name in the proto).
const char* RendererMethodName(RendererMethod method);
/// The method of a gRPC path ("/paintbrush.v1.Renderer/Render"); false for other services.
bool ParseRendererMethod(absl::string_view path, RendererMethod* method);

class RendererMetrics {
 public:
  /// Registers the metrics; the budget gauge is set once here.
  explicit RendererMetrics(int64_t memory_budget_bytes);
  ~RendererMetrics();
  RendererMetrics(const RendererMetrics&) = delete;
  RendererMetrics& operator=(const RendererMetrics&) = delete;

  /// What the server's /metrics serves (GrpcServerSpec::metrics).
  std::shared_ptr<prometheus::Registry> registry() const;

  /// One finished call: its status code and time from arrival to the answer sent.
  void RecordRequest(RendererMethod method, absl::StatusCode code, absl::Duration duration);
  /// Calls arrived and not yet answered.
  void AddInFlight(int delta);
  /// The open edits and the memory estimate charged for them.
  void SetEdits(int edits, int64_t charged_bytes);

  /// The current values in the Prometheus text exposition format (what /metrics serves).
  std::string Text() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
