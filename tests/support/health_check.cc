#include "tests/support/health_check.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <thread>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace pb::test_support {
namespace {

namespace health = grpc::health::v1;

std::string CodeName(const grpc::Status& status) {
  return absl::StatusCodeToString(absl::StatusCode(int(status.error_code())));
}

}  // namespace

std::string CheckHealth(const std::string& target, const std::string& service) {
  auto stub =
      health::Health::NewStub(grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(2)));
  health::HealthCheckRequest request;
  request.set_service(service);
  health::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) return CodeName(status);
  return health::HealthCheckResponse::ServingStatus_Name(response.status());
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

struct HealthWatch::Impl {
  grpc::ClientContext context;
  std::thread reader;
  mutable absl::Mutex mutex;
  std::vector<std::string> seen ABSL_GUARDED_BY(mutex);

  void Push(std::string what) {
    absl::MutexLock lock(&mutex);
    seen.push_back(std::move(what));
  }
};

HealthWatch::HealthWatch(const std::string& target, const std::string& service)
    : impl_(std::make_unique<Impl>()) {
  impl_->reader = std::thread([impl = impl_.get(), target, service] {
    auto stub =
        health::Health::NewStub(grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
    health::HealthCheckRequest request;
    request.set_service(service);
    std::unique_ptr<grpc::ClientReader<health::HealthCheckResponse>> stream =
        stub->Watch(&impl->context, request);
    health::HealthCheckResponse response;
    while (stream->Read(&response))
      impl->Push(health::HealthCheckResponse::ServingStatus_Name(response.status()));
    impl->Push("ended: " + CodeName(stream->Finish()));
  });
}

HealthWatch::~HealthWatch() {
  impl_->context.TryCancel();
  impl_->reader.join();
}

bool HealthWatch::AwaitSeen(const std::string& status, absl::Duration timeout) {
  const auto seen = [this, &status]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(impl_->mutex) {
    return std::find(impl_->seen.begin(), impl_->seen.end(), status) != impl_->seen.end();
  };
  absl::MutexLock lock(&impl_->mutex);
  return impl_->mutex.AwaitWithTimeout(absl::Condition(&seen), timeout);
}

std::vector<std::string> HealthWatch::seen() const {
  absl::MutexLock lock(&impl_->mutex);
  return impl_->seen;
}

}  // namespace pb::test_support
