/** @file grpc_server.h
 *  @brief The skeleton every paintbrush gRPC server stands on (scorer, renderer, coordinator):
 *  credentials, listening port, message limits, interceptors, health and reflection at start;
 *  the drain's last steps at the end; absl <-> gRPC status. What a server serves and how it waits
 *  for its calls in flight stay its own. */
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
#include "common/status.h"

namespace pb {

/// absl and gRPC share the canonical status codes, number for number.
grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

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
};

class GrpcServer {
 public:
  GrpcServer() = default;
  GrpcServer(const GrpcServer&) = delete;
  GrpcServer& operator=(const GrpcServer&) = delete;

  /// Takes the spec and reads its TLS files, so a server can refuse bad ones before it sets
  /// anything else up.
  absl::Status Configure(GrpcServerSpec spec);
  /// Builds and starts the server of `service` on `address` ("host:port"; port 0 picks a free
  /// one), with the health service and reflection; returns the bound port. After Configure.
  absl::StatusOr<int> Start(const std::string& address, grpc::Service* service);
  bool started() const { return server_ != nullptr; }

  /// Health of "" and the service name; ignored once StopHealth ran.
  void SetServing(bool serving);
  /// NOT_SERVING for every name, and no later changes: the drain's first step.
  void StopHealth();
  /// Cancels the calls still running and stops listening at once; gRPC's Shutdown(deadline)
  /// would also wait for idle client connections, which a hung client never closes.
  void Close();
  /// Returns once every handler has returned (after Close).
  void Wait();
  /// The whole drain of a server whose calls pass `calls`: StopHealth, refuse calls arriving
  /// from now on, give those in flight `grace`, then Close and Wait. A no-op when not started.
  void Drain(CallGate& calls, absl::Duration grace);

 private:
  GrpcServerSpec spec_;
  std::shared_ptr<grpc::ServerCredentials> credentials_;
  std::unique_ptr<grpc::Server> server_;
};

}  // namespace pb
