/** @file grpc_server.h
 *  @brief The skeleton every paintbrush gRPC server stands on (scorer, renderer, coordinator):
 *  credentials, listening port, message limits, interceptors, health, reflection and the
 *  Prometheus /metrics endpoint at start; the drain's last steps at the end; absl <-> gRPC
 *  status. What a server serves, which metrics it keeps and how it waits for its calls in flight
 *  stay its own. */
#pragma once

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/server_interceptor.h>

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/time/time.h"
#include "common/call_gate.h"
#include "common/grpc_security.h"
#include "common/metrics_endpoint.h"
#include "common/status.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace pb {

/// absl and gRPC share the canonical status codes, number for number.
grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

/// Where a server process listens: gRPC on host:port, GET /metrics on host:metrics_port (port 0
/// picks a free one; a metrics_port of -1 serves none).
struct ListenAddress {
  std::string host = "0.0.0.0";
  int port = 0;
  int metrics_port = 0;
  std::string Grpc() const;
  /// Empty when no metrics are served.
  std::string Metrics() const;
  /// "HOST:PORT metrics HOST:MPORT" with the bound ports ("metrics none" when not served): what
  /// every server prints once it listens, after its name.
  std::string Listening(int bound_port, int bound_metrics_port) const;
};

struct GrpcServerSpec {
  /// The service's full name, for health ("" and this name).
  std::string service_name;
  /// Largest message received or sent.
  int max_message_bytes = 0;
  TlsOptions tls;
  /// Channel arguments (connection age, ping policy, ...).
  std::vector<std::pair<std::string, int>> channel_args;
  /// UndecodableRequestInterceptor first (the others then observe the code it sends); off for a
  /// service that decodes its requests itself.
  bool rewrite_undecodable = true;
  /// Further interceptors, in order.
  std::vector<std::function<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>()>>
      interceptors;
  /// Health SERVING from the start; false leaves it NOT_SERVING until SetServing(true).
  bool serving_at_start = true;
  /// Prefix of the error when the address cannot be bound ("address", "coordinator").
  std::string address_name = "address";
  /// "host:port" of GET /metrics (port 0 picks one), serving `metrics` and the process_*
  /// metrics; empty serves none.
  std::string metrics_address;
  std::shared_ptr<prometheus::Registry> metrics;
  /// Called once per call of this service (health and reflection aside) when it ends: the
  /// method's name ("Submit"), the status code sent (CANCELLED when none was) and the time from
  /// arrival until the answer was sent. Optional; for request metrics.
  std::function<void(const std::string& method, absl::StatusCode code, absl::Duration duration)> on_call_end;
};

class GrpcServer {
 public:
  GrpcServer() = default;
  GrpcServer(const GrpcServer&) = delete;
  GrpcServer& operator=(const GrpcServer&) = delete;

  /// Takes the spec and reads its TLS files, so a server can refuse bad ones before it sets
  /// anything else up.
  absl::Status Configure(GrpcServerSpec spec);
  /// Serves the metrics endpoint, then builds and starts the server of `service` on `address`
  /// ("host:port"; port 0 picks a free one), with the health service and reflection; returns the
  /// bound port. After Configure. On an error nothing is left serving.
  absl::StatusOr<int> Start(const std::string& address, grpc::Service* service);
  bool started() const { return server_ != nullptr; }
  /// The /metrics port; 0 when none is served.
  int metrics_port() const { return metrics_port_; }

  /// Health of "" and the service name; ignored once StopHealth ran.
  void SetServing(bool serving);
  /// NOT_SERVING for every name, and no later changes: the drain's first step.
  void StopHealth();
  /// Cancels the calls still running and stops listening at once; gRPC's Shutdown(deadline)
  /// would also wait for idle client connections, which a hung client never closes.
  void Close();
  /// Returns once every handler has returned (after Close), and stops the metrics endpoint.
  void Wait();
  /// The whole drain of a server whose calls pass `calls`: StopHealth, refuse calls arriving
  /// from now on, give those in flight `grace`, then Close and Wait. A no-op when not started.
  void Drain(CallGate& calls, absl::Duration grace);

 private:
  GrpcServerSpec spec_;
  std::shared_ptr<grpc::ServerCredentials> credentials_;
  std::unique_ptr<grpc::Server> server_;
  MetricsEndpoint metrics_endpoint_;
  int metrics_port_ = 0;
};

}  // namespace pb
