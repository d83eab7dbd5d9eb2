/** @file scorer_server.h
 *  @brief The gRPC scorer (paintbrush.v1.Scorer) around one CascadeStage: dynamic batching,
 *  deadlines and cancellation, deliberate message limits, grpc.health.v1 health that reports
 *  SERVING only after the backend is loaded and warmed up, Prometheus metrics, graceful drain. */
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "absl/time/time.h"
#include "common/grpc_security.h"
#include "common/status.h"
#include "scorer/cascade_stage.h"
#include "scorer/dynamic_batcher.h"
#include "scorer/scorer_metrics.h"

namespace pb {

struct ScorerServerOptions {
  /// The stage this server serves (the metrics' stage label); the backend must agree.
  int stage = 1;
  /// batching.max_batch 0 takes the backend's max_batch; more than the backend's is an error.
  BatcherOptions batching = {/*max_batch=*/0};
  /// Largest message received or sent. A stage-2 request of 64 views at 256^2 float32 is ~53 MB.
  int max_message_bytes = 64 << 20;
  /// "host:port" for GET /metrics; empty serves no metrics endpoint.
  std::string metrics_address;
  /// On Shutdown, how long health says NOT_SERVING while still serving, so that probes and
  /// load balancers stop sending before the listener closes.
  absl::Duration drain_notice = absl::ZeroDuration();
  /// After the listener closes, how long in-flight calls may take before they are cancelled.
  absl::Duration drain_grace = absl::Seconds(25);
  /// Certificate and key of the listener (empty: plaintext); with ca_file and
  /// require_client_cert, only clients with a certificate from that CA get in (mutual TLS).
  TlsOptions tls;
};

/// Creates the backend; runs on a background thread so the server answers health checks
/// (NOT_SERVING) while a large model loads.
using StageLoader = std::function<absl::StatusOr<std::unique_ptr<CascadeStage>>()>;

class ScorerServer {
 public:
  explicit ScorerServer(StageLoader loader);
  explicit ScorerServer(std::unique_ptr<CascadeStage> stage);
  /// Shutdown().
  ~ScorerServer();
  ScorerServer(const ScorerServer&) = delete;
  ScorerServer& operator=(const ScorerServer&) = delete;

  /// Listens on `address` ("host:port"; port 0 picks a free one) and returns the bound port.
  /// Health is NOT_SERVING and Score/Info answer UNAVAILABLE until the loader's stage has
  /// answered a warm-up Score; then both health names ("" and "paintbrush.v1.Scorer") are
  /// SERVING. At most once per instance.
  absl::StatusOr<int> Start(const std::string& address, const ScorerServerOptions& options);
  /// Blocks until loading and warm-up finished; their status (a failed load keeps the server
  /// NOT_SERVING; the caller decides to shut down).
  absl::Status WaitUntilReady();
  /// Graceful drain: health NOT_SERVING, drain_notice, close the listener, let in-flight calls
  /// finish within drain_grace, stop the batcher and the metrics endpoint. Idempotent and safe
  /// from any thread (e.g. a signal-waiting one).
  void Shutdown();
  /// Blocks until Shutdown() has finished.
  void Wait();

  /// The /metrics port, 0 when not exposed.
  int metrics_port() const;
  /// Valid after Start().
  const ScorerMetrics& metrics() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
