#include "tests/support/health_check.h"

#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"
#include "absl/time/clock.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace pb::test_support {

std::string CheckHealth(const std::string& target, const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(2)));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) return absl::StatusCodeToString(absl::StatusCode(int(status.error_code())));
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
}

std::string AwaitHealth(const std::string& target, const std::string& service,
                        const std::string& want, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  std::string got = CheckHealth(target, service);
  while (got != want && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
    got = CheckHealth(target, service);
  }
  return got;
}

}  // namespace pb::test_support
