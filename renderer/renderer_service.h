/** @file renderer_service.h
 *  @brief The gRPC renderer (paintbrush.v1.Renderer): one process holds several edits'
 *  EditModels, keyed by edit id, within a memory budget; Render and Apply are tied to the
 *  model's step so a retried call is never applied twice. */
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/time/time.h"
#include "common/status.h"

namespace pb {

struct RendererServerOptions {
  /// Estimated bytes all open edits may take together (parameters with their gradients and
  /// Adam moments, render buffers, texel maps); an Open over it is RESOURCE_EXHAUSTED.
  int64_t memory_budget_bytes = int64_t(8) << 30;
  /// Largest message received or sent. 8 views x 3 branches at 256^2 float32 are ~19 MB.
  int max_message_bytes = 256 << 20;
  /// After the listener closes, how long in-flight calls may take before they are cancelled.
  absl::Duration drain_grace = absl::Seconds(25);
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
  /// Health NOT_SERVING, close the listener, let in-flight calls finish within drain_grace.
  /// Idempotent and safe from any thread.
  void Shutdown();
  /// Blocks until Shutdown() has finished.
  void Wait();

  /// Open edits and the memory charged for them, for metrics and tests.
  int num_edits() const;
  int64_t memory_bytes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
