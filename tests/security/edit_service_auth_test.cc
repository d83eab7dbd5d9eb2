// EditService behind mutual TLS and bearer tokens: an in-process CoordinatorServer (over a
// scheduler whose renderer is never reached) and raw gRPC clients that choose their metadata.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "coordinator/coordinator_server.h"
#include "coordinator/edit_scheduler.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "paintbrush/v1/coordinator.grpc.pb.h"
#include "scorer/cascade_stage.h"
#include "tests/security/certificates_util.h"
#include "tests/security/grpc_log_util.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;
using test::Certificates;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr char kToken[] = "0123456789abcdef0123456789abcdef";
constexpr char kOtherToken[] = "QUJDREVGR0hJSktMTU5PUA==";
constexpr char kRefusal[] = "missing or invalid bearer token";

std::shared_ptr<CascadeStage> Stage(int stage, int resolution, int lower_resolution) {
  StageConfig config;
  config.type = "gaussian";
  config.stage = stage;
  config.resolution = resolution;
  config.lower_resolution = lower_resolution;
  return CreateStage(config).value();
}

// A scheduler and its EditService on loopback; `tls` empty serves plaintext.
class Coordinator {
 public:
  Coordinator(const TlsOptions& tls, std::vector<std::string> tokens) {
    SchedulerOptions options;
    options.data_dir = dir_.path();
    options.renderers = {"127.0.0.1:1"};  // no edit runs in these tests
    options.stages = {Stage(1, 16, 0), Stage(2, 32, 16)};
    options.max_running = 1;
    absl::StatusOr<std::unique_ptr<EditScheduler>> scheduler = EditScheduler::Create(options);
    EXPECT_TRUE(scheduler.ok()) << scheduler.status();
    if (!scheduler.ok()) return;
    scheduler_ = *std::move(scheduler);
    server_ = std::make_unique<CoordinatorServer>(scheduler_.get());
    CoordinatorServerOptions server_options;
    server_options.tls = tls;
    server_options.bearer_tokens = std::move(tokens);
    server_options.drain_grace = absl::ZeroDuration();
    absl::StatusOr<int> port = server_->Start("127.0.0.1:0", server_options);
    EXPECT_TRUE(port.ok()) << port.status();
    target_ = absl::StrCat("127.0.0.1:", port.value_or(0));
  }
  ~Coordinator() {
    if (server_ != nullptr) server_->Shutdown();
    if (scheduler_ != nullptr) scheduler_->Shutdown();
  }

  std::shared_ptr<grpc::Channel> Channel(const TlsOptions& tls) const {
    return grpc::CreateChannel(target_, ChannelCredentials(tls).value());
  }

 private:
  test_support::ScratchDir dir_;
  std::unique_ptr<EditScheduler> scheduler_;
  std::unique_ptr<CoordinatorServer> server_;
  std::string target_;
};

// A context with a 10 s deadline and, unless empty, this `authorization` metadata.
std::unique_ptr<grpc::ClientContext> Context(const std::string& authorization) {
  auto context = std::make_unique<grpc::ClientContext>();
  context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  if (!authorization.empty()) context->AddMetadata(kAuthorizationMetadata, authorization);
  return context;
}

grpc::Status List(v1::EditService::Stub& stub, const std::string& authorization) {
  v1::ListResponse response;
  return stub.List(Context(authorization).get(), v1::ListRequest(), &response);
}

class EditServiceAuthTest : public ::testing::Test {
 protected:
  EditServiceAuthTest()
      : coordinator_(Certificates().Server(/*mutual=*/true), {kToken, kOtherToken}),
        channel_(coordinator_.Channel(Certificates().Client(/*with_cert=*/true))),
        stub_(v1::EditService::NewStub(channel_)) {}

  Coordinator coordinator_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::EditService::Stub> stub_;
};

TEST_F(EditServiceAuthTest, CallWithoutTokenIsUnauthenticatedAndLogged) {
  ::testing::internal::CaptureStderr();
  const grpc::Status status = List(*stub_, "");
  const std::string log = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(status.error_message(), kRefusal);
  EXPECT_THAT(log, HasSubstr("refused List from ipv4:127.0.0.1:"));
  EXPECT_THAT(log, HasSubstr("no bearer token"));
}

TEST_F(EditServiceAuthTest, WrongTokensAreRefusedAndNeverLogged) {
  const std::string near_misses[] = {
      "Bearer wrong-token-0123456789abcdef",
      absl::StrCat("Bearer ", kToken, "0"),                        // a longer token
      absl::StrCat("Bearer ", std::string(kToken).substr(0, 31)),  // a prefix
      absl::StrCat("Basic ", kToken),                              // another scheme
      kToken,                                                      // no scheme
      "Bearer ",
  };
  for (const std::string& authorization : near_misses) {
    ::testing::internal::CaptureStderr();
    const grpc::Status status = List(*stub_, authorization);
    const std::string log = ::testing::internal::GetCapturedStderr();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << authorization;
    EXPECT_THAT(log, AllOf(HasSubstr("refused List"), HasSubstr("invalid bearer token"),
                           Not(HasSubstr("0123456789")), Not(HasSubstr("wrong-token"))))
        << authorization;
  }
}

TEST_F(EditServiceAuthTest, EveryConfiguredTokenIsAccepted) {
  EXPECT_TRUE(List(*stub_, absl::StrCat("Bearer ", kToken)).ok());
  EXPECT_TRUE(
      List(*stub_, absl::StrCat("bearer ", kOtherToken)).ok());  // the scheme is case-insensitive
}

TEST_F(EditServiceAuthTest, EveryMethodChecksTheToken) {
  v1::SubmitRequest submit;
  submit.mutable_spec()->set_config_json(R"({"steps": -1})");
  v1::SubmitResponse submitted;
  v1::GetRequest get;
  get.set_edit_id("absent");
  v1::GetResponse got;
  v1::CancelRequest cancel;
  cancel.set_edit_id("absent");
  v1::CancelResponse cancelled;
  v1::WatchRequest watch;
  watch.set_edit_id("absent");
  for (const std::string& authorization : {std::string(), absl::StrCat("Bearer ", kToken)}) {
    const grpc::StatusCode expected =
        authorization.empty() ? grpc::StatusCode::UNAUTHENTICATED : grpc::StatusCode::NOT_FOUND;
    EXPECT_EQ(stub_->Get(Context(authorization).get(), get, &got).error_code(), expected);
    EXPECT_EQ(stub_->Cancel(Context(authorization).get(), cancel, &cancelled).error_code(),
              expected);
    std::unique_ptr<grpc::ClientContext> context = Context(authorization);
    std::unique_ptr<grpc::ClientReader<v1::EditStatus>> stream = stub_->Watch(context.get(), watch);
    v1::EditStatus status;
    EXPECT_FALSE(stream->Read(&status));
    EXPECT_EQ(stream->Finish().error_code(), expected);
    // Past the check, the config is refused on its merits.
    EXPECT_EQ(stub_->Submit(Context(authorization).get(), submit, &submitted).error_code(),
              authorization.empty() ? grpc::StatusCode::UNAUTHENTICATED
                                    : grpc::StatusCode::INVALID_ARGUMENT);
  }
}

TEST_F(EditServiceAuthTest, HealthNeedsNoToken) {
  auto health = grpc::health::v1::Health::NewStub(channel_);
  for (const std::string& service :
       {std::string(), std::string(v1::EditService::service_full_name())}) {
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(service);
    grpc::health::v1::HealthCheckResponse response;
    const grpc::Status status = health->Check(Context("").get(), request, &response);
    ASSERT_TRUE(status.ok()) << status.error_message();
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING) << service;
  }
}

TEST_F(EditServiceAuthTest, ClientWithoutCertificateNeverReachesTheService) {
  test::GrpcLog log;
  auto stub =
      v1::EditService::NewStub(coordinator_.Channel(Certificates().Client(/*with_cert=*/false)));
  const grpc::Status status = List(*stub, absl::StrCat("Bearer ", kToken));
  // The server dropped the handshake (its client is told only that the socket closed; a wrong
  // port would be "Connection refused"), and gRPC logged why.
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("Socket closed"));
  EXPECT_TRUE(log.AwaitLine("peer did not return a certificate", absl::Seconds(30))) << log.Text();
  // The fixture's client, with the certificate, reaches the same address.
  EXPECT_TRUE(List(*stub_, absl::StrCat("Bearer ", kToken)).ok());
}

TEST(EditServicePlaintextAuthTest, TokensAreCheckedWithoutTlsToo) {
  Coordinator coordinator(TlsOptions{}, {kToken});
  auto stub = v1::EditService::NewStub(coordinator.Channel(TlsOptions{}));
  EXPECT_EQ(List(*stub, "").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(List(*stub, absl::StrCat("Bearer ", kToken)).ok());
}

TEST(EditServicePlaintextAuthTest, NoTokensMeansNoCheck) {
  Coordinator coordinator(TlsOptions{}, {});
  auto stub = v1::EditService::NewStub(coordinator.Channel(TlsOptions{}));
  EXPECT_TRUE(List(*stub, "").ok());
}

}  // namespace
}  // namespace pb
