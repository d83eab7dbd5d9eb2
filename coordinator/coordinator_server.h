/** @file coordinator_server.h
 *  @brief The coordinator's gRPC front (paintbrush.v1.EditService: Submit, Get, Watch, Cancel,
 *  List) over an EditScheduler, with grpc.health.v1; optionally TLS and bearer tokens. */
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "common/grpc_security.h"
#include "common/status.h"
#include "coordinator/edit_scheduler.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace pb {

struct CoordinatorServerOptions {
  /// Largest request or response (a mesh upload, a result's files).
  int max_message_bytes = 512 << 20;
  /// After the listener closes, how long in-flight calls may take before they are cancelled.
  absl::Duration drain_grace = absl::Seconds(10);
  /// Certificate and key of the listener (empty: plaintext); with ca_file and
  /// require_client_cert, only clients with a certificate from that CA get in (mutual TLS).
  TlsOptions tls;
  /// EditService calls must carry "authorization: Bearer T" with T one of these (empty: no
  /// check). Health and reflection stay open.
  std::vector<std::string> bearer_tokens;
  /// "host:port" of GET /metrics (port 0 picks one), serving `metrics`; empty serves none.
  std::string metrics_address;
  std::shared_ptr<prometheus::Registry> metrics;
  /// Each EditService call when it ends (GrpcServerSpec::on_call_end); optional.
  std::function<void(const std::string& method, absl::StatusCode code, absl::Duration duration)> on_call_end;
};

class CoordinatorServer {
 public:
  explicit CoordinatorServer(EditScheduler* scheduler);  // not owned
  ~CoordinatorServer();                                  // Shutdown()
  CoordinatorServer(const CoordinatorServer&) = delete;
  CoordinatorServer& operator=(const CoordinatorServer&) = delete;

  /// Listens on `address` ("host:port"; port 0 picks one); returns the bound port. At most once.
  absl::StatusOr<int> Start(const std::string& address, const CoordinatorServerOptions& options);
  /// The /metrics port; 0 when none is served.
  int metrics_port() const;
  /// Health NOT_SERVING, close the listener, end Watch streams, let other calls finish within
  /// drain_grace. Idempotent.
  void Shutdown();
  void Wait();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
