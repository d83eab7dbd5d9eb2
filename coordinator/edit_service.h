/** @file edit_service.h
 *  @brief The coordinator's gRPC front (paintbrush.v1.EditService: Submit, Get, Watch, Cancel,
 *  List) over an EditScheduler, with grpc.health.v1. */
#pragma once

#include <memory>
#include <string>

#include "absl/time/time.h"
#include "common/status.h"
#include "coordinator/edit_scheduler.h"

namespace pb {

struct CoordinatorServerOptions {
  /// Largest request or response (a mesh upload, a result's files).
  int max_message_bytes = 512 << 20;
  /// After the listener closes, how long in-flight calls may take before they are cancelled.
  absl::Duration drain_grace = absl::Seconds(10);
};

class CoordinatorServer {
 public:
  explicit CoordinatorServer(EditScheduler* scheduler);  // not owned
  ~CoordinatorServer();  // Shutdown()
  CoordinatorServer(const CoordinatorServer&) = delete;
  CoordinatorServer& operator=(const CoordinatorServer&) = delete;

  /// Listens on `address` ("host:port"; port 0 picks one); returns the bound port. At most once.
  absl::StatusOr<int> Start(const std::string& address, const CoordinatorServerOptions& options);
  /// Health NOT_SERVING, close the listener, end Watch streams, let other calls finish within
  /// drain_grace. Idempotent.
  void Shutdown();
  void Wait();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
