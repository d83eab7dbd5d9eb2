/** @file renderer_server.h
 *  @brief The gRPC renderer (paintbrush.v1.Renderer): one process holds several edits'
 *  EditModels, keyed by edit id, within a memory budget; Render and Apply are tied to the
 *  model's step so a retried call is never applied twice. Prometheus metrics, graceful drain. */
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/time/time.h"
#include "common/grpc_security.h"
#include "common/status.h"
#include "renderer/model_spec.h"
#include "renderer/renderer_metrics.h"

namespace pb {

struct RendererServerOptions {
  /// Estimated bytes all open edits may take together (parameters with their gradients and
  /// Adam moments, render buffers, texel maps); an Open over it is RESOURCE_EXHAUSTED.
  int64_t memory_budget_bytes = int64_t(8) << 30;
  /// Largest message received or sent. 8 views x 3 branches at 256^2 float32 are ~19 MB.
  int max_message_bytes = 256 << 20;
  /// On Shutdown, how long calls in flight may take before they are cancelled.
  absl::Duration drain_grace = absl::Seconds(25);
  /// Edits whose Render/Apply/Checkpoint/Export run at once; the others wait their turn.
  /// One edit already uses every core, so 1 is fastest on a CPU renderer.
  int compute_slots = 1;
  /// "host:port" for GET /metrics; empty serves no metrics endpoint.
  std::string metrics_address;
  /// Certificate and key of the listener (empty: plaintext); with ca_file and
  /// require_client_cert, only clients with a certificate from that CA get in (mutual TLS).
  TlsOptions tls;
  /// Reads OpenRequest.model_config_json (the edit config's schema: DecodeModelSpec); required.
  ModelSpecDecoder decode_model_spec;
};

class RendererServer {
 public:
  RendererServer();
  /// Shutdown().
  ~RendererServer();
  RendererServer(const RendererServer&) = delete;
  RendererServer& operator=(const RendererServer&) = delete;

  /// Listens on `address` ("host:port"; port 0 picks a free one) and returns the bound port;
  /// health ("" and "paintbrush.v1.Renderer") is SERVING from then on. At most once.
  absl::StatusOr<int> Start(const std::string& address, const RendererServerOptions& options);
  /// Graceful drain: health NOT_SERVING, calls arriving from now on are refused (UNAVAILABLE),
  /// calls that arrived before get drain_grace to finish and send their answers, then the
  /// server closes at once (idle client connections do not hold it open) and the metrics
  /// endpoint stops. Idempotent and safe from any thread.
  void Shutdown();
  /// Blocks until Shutdown() has finished.
  void Wait();

  /// Open edits and the memory charged for them, for metrics and tests.
  int num_edits() const;
  int64_t memory_bytes() const;
  /// The /metrics port, 0 when not exposed.
  int metrics_port() const;
  /// Valid after Start().
  const RendererMetrics& metrics() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
