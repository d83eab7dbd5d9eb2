/** @file undecodable_request.h
 *  @brief A synchronous gRPC service answers bytes it cannot decode as its request message with
 *  INTERNAL and an empty message (proto3 has no initialization errors to report). That reads as
 *  a server bug and says nothing to the client. This interceptor rewrites exactly that answer to
 *  INVALID_ARGUMENT naming the method. The services' own INTERNAL errors always carry a text. */
#pragma once

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/server_interceptor.h>

#include <string>

namespace pb {

class UndecodableRequestInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit UndecodableRequestInterceptor(std::string method) : method_(std::move(method)) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      if (status.error_code() == grpc::StatusCode::INTERNAL && status.error_message().empty())
        methods->ModifySendStatus(grpc::Status(
            grpc::StatusCode::INVALID_ARGUMENT,
            "request: bytes that are not the request message of " + method_ +
                " (malformed protobuf, or a string field that is not UTF-8)"));
    }
    methods->Proceed();
  }

 private:
  const std::string method_;
};

class UndecodableRequestInterceptorFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(grpc::experimental::ServerRpcInfo* info) override {
    return new UndecodableRequestInterceptor(info->method());
  }
};

}  // namespace pb
