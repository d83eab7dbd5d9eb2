/** @file raw_call.h
 *  @brief Sends arbitrary bytes as a unary gRPC request, as a broken or hostile client would. */
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "absl/time/time.h"

namespace pb::test_support {

/// Calls `method` ("/package.Service/Method") with `bytes` as the request; the call's status.
grpc::Status RawUnaryCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                          const std::string& bytes, absl::Duration timeout = absl::Seconds(30));

}  // namespace pb::test_support
