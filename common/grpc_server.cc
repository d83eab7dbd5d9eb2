#include "common/grpc_server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/undecodable_request.h"

namespace pb {
namespace {

// Sees one call from its arrival until its ServerContext is destroyed (in the synchronous
// server, after the answer has been sent), and reports it then.
class CallEndObserver final : public grpc::experimental::Interceptor {
 public:
  CallEndObserver(std::string method, const GrpcServerSpec* spec)
      : method_(std::move(method)), spec_(spec), arrival_(absl::Now()) {}
  ~CallEndObserver() override { spec_->on_call_end(method_, code_, absl::Now() - arrival_); }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS))
      code_ = absl::StatusCode(int(methods->GetSendStatus().error_code()));
    methods->Proceed();
  }

 private:
  const std::string method_;
  const GrpcServerSpec* const spec_;
  const absl::Time arrival_;
  absl::StatusCode code_ = absl::StatusCode::kCancelled;  // no answer was sent
};

class CallEndObserverFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit CallEndObserverFactory(const GrpcServerSpec* spec)
      : spec_(spec), prefix_(absl::StrCat("/", spec->service_name, "/")) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(grpc::experimental::ServerRpcInfo* info) override {
    absl::string_view method = info->method();
    if (!absl::ConsumePrefix(&method, prefix_)) return nullptr;  // health, reflection
    return new CallEndObserver(std::string(method), spec_);
  }

 private:
  const GrpcServerSpec* const spec_;
  const std::string prefix_;
};

}  // namespace

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(grpc::StatusCode(int(status.code())), std::string(status.message()));
}

absl::Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(absl::StatusCode(int(status.error_code())), status.error_message());
}

std::string ListenAddress::Grpc() const { return absl::StrCat(host, ":", port); }

std::string ListenAddress::Metrics() const { return metrics_port < 0 ? "" : absl::StrCat(host, ":", metrics_port); }

std::string ListenAddress::Listening(int bound_port, int bound_metrics_port) const {
  return absl::StrCat(host, ":", bound_port, " metrics ",
                      metrics_port < 0 ? std::string("none") : absl::StrCat(host, ":", bound_metrics_port));
}

absl::Status GrpcServer::Configure(GrpcServerSpec spec) {
  // Checked here for every server: gRPC would take 0 as "no message fits".
  if (spec.max_message_bytes < 1)
    return absl::InvalidArgumentError(
        absl::StrCat("max_message_bytes: expected > 0, got ", spec.max_message_bytes));
  if (!spec.metrics_address.empty() && spec.metrics == nullptr)
    return absl::InvalidArgumentError("metrics_address without a metrics registry");
  ASSIGN_OR_RETURN(credentials_, ServerCredentials(spec.tls));
  spec_ = std::move(spec);
  return absl::OkStatus();
}

absl::StatusOr<int> GrpcServer::Start(const std::string& address, grpc::Service* service) {
  if (server_ != nullptr) return absl::FailedPreconditionError("Start: already started");
  if (credentials_ == nullptr) return absl::FailedPreconditionError("Start: not configured");
  const GrpcServerSpec& spec = spec_;
  if (!spec.metrics_address.empty() && metrics_port_ == 0) {
    ASSIGN_OR_RETURN(metrics_port_, metrics_endpoint_.Expose(spec.metrics_address, spec.metrics));
  }
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(address, credentials_, &port);
  builder.RegisterService(service);
  builder.SetMaxReceiveMessageSize(spec.max_message_bytes);
  builder.SetMaxSendMessageSize(spec.max_message_bytes);
  for (const auto& [name, value] : spec.channel_args) builder.AddChannelArgument(name, value);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  if (spec.rewrite_undecodable) {
    interceptors.push_back(std::make_unique<UndecodableRequestInterceptorFactory>());
  }
  for (const auto& make : spec.interceptors) interceptors.push_back(make());
  if (spec.on_call_end) interceptors.push_back(std::make_unique<CallEndObserverFactory>(&spec_));
  if (!interceptors.empty()) builder.experimental().SetInterceptorCreators(std::move(interceptors));
  server_ = builder.BuildAndStart();
  if (server_ == nullptr || port == 0) {
    server_.reset();
    metrics_endpoint_.Stop();
    metrics_port_ = 0;
    return absl::UnavailableError(absl::StrCat(spec.address_name, ": cannot listen on ", address,
                                               spec.tls.enabled() ? kTlsListenHint : ""));
  }
  SetServing(spec.serving_at_start);
  return port;
}

void GrpcServer::SetServing(bool serving) {
  if (server_ == nullptr) return;
  if (grpc::HealthCheckServiceInterface* health = server_->GetHealthCheckService()) {
    health->SetServingStatus("", serving);
    health->SetServingStatus(spec_.service_name, serving);
  }
}

void GrpcServer::StopHealth() {
  if (server_ == nullptr) return;
  if (grpc::HealthCheckServiceInterface* health = server_->GetHealthCheckService()) {
    health->Shutdown();
  }
}

void GrpcServer::Close() {
  if (server_ != nullptr) server_->Shutdown(absl::ToChronoTime(absl::Now()));
}

void GrpcServer::Wait() {
  if (server_ != nullptr) server_->Wait();
  metrics_endpoint_.Stop();
}

void GrpcServer::Drain(CallGate& calls, absl::Duration grace) {
  if (server_ == nullptr) return;
  StopHealth();
  calls.BeginDrain();
  calls.AwaitIdle(grace);
  Close();  // cancels what still runs after the grace period
  Wait();
}

}  // namespace pb
