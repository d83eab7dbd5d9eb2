// The scorer service in this process, over real loopback sockets: results against the
// in-process stage, batching, deadlines, cancellation, health and bad requests.
#include "scorer/scorer_server.h"

#include <grpcpp/grpcpp.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <thread>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "paintbrush/v1/scorer.grpc.pb.h"
#include "scorer/score_request_codec.h"
#include "scorer/scorer_client.h"
#include "tests/service/service_test_util.h"
#include "tests/support/health_check.h"
#include "tests/support/prometheus_text.h"
#include "tests/support/raw_call.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;
using ::testing::HasSubstr;
using ::testing::UnorderedElementsAre;

constexpr char kPrompt[] = "a gray cow with gold chain necklace";
constexpr absl::Duration kWait = absl::Seconds(10);

struct Geometry {
  int stage, resolution, lower_resolution;
};
void PrintTo(const Geometry& g, std::ostream* os) {
  *os << "stage " << g.stage << " at " << g.resolution << "^2 over " << g.lower_resolution << "^2";
}
constexpr Geometry kStage1{1, 32, 0};
constexpr Geometry kStage2{2, 32, 16};

std::unique_ptr<CascadeStage> Mock(const std::string& type, Geometry g, int max_batch = 64) {
  return test::MakeMockStage(type, g.stage, g.resolution, g.lower_resolution, max_batch);
}

ScoreRequest Request(Geometry g, int views, const std::string& prompt = kPrompt,
                     uint64_t seed = 1000) {
  return test::MakeRequest(g.stage, views, g.resolution, g.lower_resolution, prompt, seed);
}

// A started, ready server on 127.0.0.1 with a free port.
struct Running {
  std::unique_ptr<ScorerServer> server;
  std::string target;
};

Running Serve(std::unique_ptr<CascadeStage> stage, ScorerServerOptions options = {}) {
  options.stage = stage->info().stage;
  Running running{std::make_unique<ScorerServer>(std::move(stage)), ""};
  absl::StatusOr<int> port = running.server->Start("127.0.0.1:0", options);
  EXPECT_TRUE(port.ok()) << port.status();
  EXPECT_TRUE(running.server->WaitUntilReady().ok());
  running.target = absl::StrCat("127.0.0.1:", port.value_or(0));
  return running;
}

std::unique_ptr<CascadeStage> Connect(const std::string& target, ClientOptions options = {}) {
  options.connect_timeout = kWait;
  absl::StatusOr<std::unique_ptr<CascadeStage>> client = ConnectScorer(target, options);
  EXPECT_TRUE(client.ok()) << client.status();
  return client.ok() ? std::move(*client) : nullptr;
}

// A raw stub, for requests the C++ client would never build.
grpc::Status RawScore(const std::string& target, const v1::ScoreRequest& request,
                      v1::ScoreResponse* response, grpc::ClientContext* context = nullptr) {
  grpc::ChannelArguments args;
  args.SetMaxSendMessageSize(-1);
  args.SetMaxReceiveMessageSize(-1);
  auto stub = v1::Scorer::NewStub(
      grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext local;
  if (context == nullptr) context = &local;
  context->set_deadline(absl::ToChronoTime(absl::Now() + kWait));
  return stub->Score(context, request, response);
}

v1::ScoreRequest Encoded(const ScoreRequest& request) {
  v1::ScoreRequest message;
  EXPECT_TRUE(EncodeScoreRequest(request, v1::FLOAT32, &message).ok());
  return message;
}

double RequestsWithCode(const ScorerServer& server, const std::string& code, int stage = 1) {
  return test_support::MetricValue(server.metrics().Text(), "paintbrush_scorer_requests_total",
                                   {{"code", code}, {"stage", std::to_string(stage)}});
}

// Polls the server's metrics until calls answered with any of `codes` reach `count`.
bool AwaitAnswered(const ScorerServer& server, const std::vector<std::string>& codes,
                   double count) {
  const absl::Time deadline = absl::Now() + kWait;
  while (true) {
    double answered = 0;
    for (const std::string& code : codes) answered += RequestsWithCode(server, code);
    if (answered >= count) return true;
    if (absl::Now() > deadline) return false;
    absl::SleepFor(absl::Milliseconds(2));
  }
}

class GrpcEqualsInProcessTest : public ::testing::TestWithParam<std::tuple<std::string, Geometry>> {
};

TEST_P(GrpcEqualsInProcessTest, ResidualsAndInfoAreIdentical) {
  const auto& [type, geometry] = GetParam();
  Running running = Serve(Mock(type, geometry));
  std::unique_ptr<CascadeStage> reference = Mock(type, geometry);
  std::unique_ptr<CascadeStage> remote = Connect(running.target);
  ASSERT_NE(remote, nullptr);

  const StageInfo &got = remote->info(), &want = reference->info();
  EXPECT_EQ(got.stage, want.stage);
  EXPECT_EQ(got.resolution, want.resolution);
  EXPECT_EQ(got.lower_resolution, want.lower_resolution);
  EXPECT_EQ(got.schedule.name, want.schedule.name);
  EXPECT_EQ(got.schedule.alphas_cumprod, want.schedule.alphas_cumprod);
  EXPECT_EQ(got.model_id, want.model_id);
  EXPECT_EQ(got.max_batch, want.max_batch);

  const ScoreRequest request = Request(geometry, 3);
  absl::StatusOr<ImageBatch> local = reference->Score(request);
  absl::StatusOr<ImageBatch> over_grpc = remote->Score(request);
  ASSERT_TRUE(local.ok()) << local.status();
  ASSERT_TRUE(over_grpc.ok()) << over_grpc.status();
  ASSERT_TRUE(over_grpc->SameShape(*local));
  EXPECT_EQ(over_grpc->data, local->data);  // bitwise: float32 on the wire, same arithmetic

  // The test pattern is exact in float16, so half-precision images change nothing either.
  ClientOptions half_images;
  half_images.float16_images = true;
  absl::StatusOr<ImageBatch> from_half = Connect(running.target, half_images)->Score(request);
  ASSERT_TRUE(from_half.ok()) << from_half.status();
  EXPECT_EQ(from_half->data, local->data);

  // float16 residuals are the float32 ones rounded: within half a unit in the last place.
  ClientOptions half_residuals;
  half_residuals.float16_residuals = true;
  absl::StatusOr<ImageBatch> rounded = Connect(running.target, half_residuals)->Score(request);
  ASSERT_TRUE(rounded.ok()) << rounded.status();
  for (size_t i = 0; i < local->data.size(); ++i) {
    const float x = local->data[i];
    EXPECT_LE(std::abs(rounded->data[i] - x), std::abs(x) * std::ldexp(1.f, -11) + 1e-7f) << i;
  }
}

INSTANTIATE_TEST_SUITE_P(MockBackends, GrpcEqualsInProcessTest,
                         ::testing::Combine(::testing::Values("gaussian", "region"),
                                            ::testing::Values(kStage1, kStage2)),
                         [](const auto& info) {
                           return absl::StrCat(std::get<0>(info.param), "_stage",
                                               std::get<1>(info.param).stage);
                         });

TEST(ScorerServiceTest, ConcurrentClientsAreBatchedWithUnchangedResidualsAndMetrics) {
  constexpr int kClients = 6;
  ScorerServerOptions options;
  // A full batch goes out at once; the long delay only makes sure all clients get in.
  options.batching = {kClients, absl::Seconds(5), 64};
  Running running = Serve(Mock("region", kStage2), options);
  std::unique_ptr<CascadeStage> reference = Mock("region", kStage2);
  std::vector<std::unique_ptr<CascadeStage>> clients;
  for (int i = 0; i < kClients; ++i) clients.push_back(Connect(running.target));

  std::vector<ScoreRequest> requests;
  std::vector<absl::StatusOr<ImageBatch>> results(kClients);
  const char* colours[] = {"gold", "red", "blue", "green", "pink", "black"};
  for (int i = 0; i < kClients; ++i) {
    requests.push_back(
        Request(kStage2, 1, absl::StrCat("a gray cow with ", colours[i], " hat"), 100 * i));
  }
  std::vector<std::thread> threads;
  for (int i = 0; i < kClients; ++i) {
    threads.emplace_back([&, i] { results[i] = clients[i]->Score(requests[i]); });
  }
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < kClients; ++i) {
    ASSERT_TRUE(results[i].ok()) << results[i].status();
    absl::StatusOr<ImageBatch> alone = reference->Score(requests[i]);
    ASSERT_TRUE(alone.ok());
    EXPECT_EQ(results[i]->data, alone->data) << "client " << i;
  }

  const std::string text = running.server->metrics().Text();
  const double batches = test_support::MetricValue(text, "paintbrush_scorer_batch_size_count", {});
  const double views = test_support::MetricValue(text, "paintbrush_scorer_batch_size_sum", {});
  const double single =
      test_support::MetricValue(text, "paintbrush_scorer_batch_size_bucket", {{"le", "1"}});
  EXPECT_EQ(views, kClients);
  EXPECT_GE(batches, 1);
  EXPECT_LT(single, batches) << "some forward pass served more than one request\n" << text;
  EXPECT_EQ(RequestsWithCode(*running.server, "OK", 2), kClients);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_scorer_request_duration_seconds_count", {}),
            kClients);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_scorer_pending_requests", {}), 0);
}

TEST(ScorerServiceTest, ClientScoreManyIsBatchedByTheServer) {
  ScorerServerOptions options;
  options.batching = {4, absl::Seconds(5), 64};
  Running running = Serve(Mock("gaussian", kStage1), options);
  std::unique_ptr<CascadeStage> reference = Mock("gaussian", kStage1);
  std::unique_ptr<CascadeStage> remote = Connect(running.target);
  std::vector<ScoreRequest> requests;
  for (int i = 0; i < 3; ++i) requests.push_back(Request(kStage1, i == 0 ? 2 : 1, kPrompt, 10 * i));
  const std::vector<absl::StatusOr<ImageBatch>> results =
      remote->ScoreMany({&requests[0], &requests[1], &requests[2]});
  ASSERT_EQ(results.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(results[i].ok()) << results[i].status();
    EXPECT_EQ(results[i]->data, reference->Score(requests[i])->data);
  }
  const std::string text = running.server->metrics().Text();
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_scorer_batch_size_count", {}), 1) << text;
}

TEST(ScorerServiceTest, ExpiredDeadlineIsDeadlineExceededAndTheServerGoesOn) {
  auto slow = std::make_unique<test::InstrumentedStage>(Mock("gaussian", kStage1));
  slow->set_delay(absl::Milliseconds(300));
  Running running = Serve(std::move(slow));
  ClientOptions impatient;
  impatient.timeout = absl::Milliseconds(50);
  absl::StatusOr<ImageBatch> late = Connect(running.target, impatient)->Score(Request(kStage1, 1));
  EXPECT_EQ(late.status().code(), absl::StatusCode::kDeadlineExceeded) << late.status();
  absl::StatusOr<ImageBatch> next = Connect(running.target)->Score(Request(kStage1, 1));
  EXPECT_TRUE(next.ok()) << next.status();
}

// Occupies the (gated) stage with one call from a background thread.
class QueuedRequestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto stage = std::make_unique<test::InstrumentedStage>(Mock("gaussian", kStage1));
    stage_ = stage.get();
    running_ = Serve(std::move(stage));
    stage_->CloseGate();
    occupant_ = std::thread([this] {
      occupant_result_ = Connect(running_.target)->Score(Request(kStage1, 1, "occupant"));
    });
    ASSERT_TRUE(stage_->WaitEntered(kWait));
  }
  void TearDown() override {
    stage_->Open();
    if (occupant_.joinable()) occupant_.join();
  }

  test::InstrumentedStage* stage_ = nullptr;
  Running running_;
  std::thread occupant_;
  absl::StatusOr<ImageBatch> occupant_result_;
};

TEST_F(QueuedRequestTest, ExpiredWhileQueuedIsNotComputed) {
  ClientOptions impatient;
  impatient.timeout = absl::Seconds(2);  // ample to arrive, then expire in the queue
  // One attempt, so the server's answer awaited below is the last: a retry still queued when
  // the gate opens (its server-side deadline a little after the client's) would be computed.
  impatient.attempts = 1;
  absl::StatusOr<ImageBatch> late =
      Connect(running_.target, impatient)->Score(Request(kStage1, 1, "late"));
  EXPECT_EQ(late.status().code(), absl::StatusCode::kDeadlineExceeded);
  ASSERT_TRUE(AwaitAnswered(*running_.server, {"DEADLINE_EXCEEDED", "CANCELLED"}, 1));
  stage_->Open();
  occupant_.join();
  EXPECT_TRUE(occupant_result_.ok()) << occupant_result_.status();
  EXPECT_TRUE(Connect(running_.target)->Score(Request(kStage1, 1, "after")).ok());
  EXPECT_THAT(stage_->computed_prompts(), UnorderedElementsAre("occupant", "after"));
}

TEST_F(QueuedRequestTest, CancelledWhileQueuedIsNotComputed) {
  grpc::ClientContext context;
  v1::ScoreResponse response;
  grpc::Status status;
  std::thread cancelled([&] {
    status =
        RawScore(running_.target, Encoded(Request(kStage1, 1, "cancelled")), &response, &context);
  });
  // Cancel once the server holds it (pending: the occupant and this one).
  const absl::Time deadline = absl::Now() + kWait;
  double pending = 0;
  while ((pending = test_support::MetricValue(running_.server->metrics().Text(),
                                              "paintbrush_scorer_pending_requests", {})) < 2 &&
         absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(2));
  }
  EXPECT_EQ(pending, 2) << "the call never reached the server's queue";
  context.TryCancel();
  cancelled.join();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::CANCELLED);
  ASSERT_TRUE(AwaitAnswered(*running_.server, {"CANCELLED"}, 1));
  stage_->Open();
  occupant_.join();
  EXPECT_TRUE(occupant_result_.ok());
  EXPECT_TRUE(Connect(running_.target)->Score(Request(kStage1, 1, "after")).ok());
  EXPECT_THAT(stage_->computed_prompts(), UnorderedElementsAre("occupant", "after"));
}

TEST(ScorerShutdownTest, NotServingDuringTheNoticeThenInFlightCallsFinish) {
  auto stage = std::make_unique<test::InstrumentedStage>(Mock("gaussian", kStage1));
  test::InstrumentedStage* gated = stage.get();
  ScorerServerOptions options;
  options.drain_notice = absl::Milliseconds(500);
  Running running = Serve(std::move(stage), options);
  gated->CloseGate();
  absl::StatusOr<ImageBatch> in_flight;
  std::thread occupant(
      [&] { in_flight = Connect(running.target)->Score(Request(kStage1, 1, "in flight")); });
  ASSERT_TRUE(gated->WaitEntered(kWait));
  std::thread stopper([&] { running.server->Shutdown(); });
  EXPECT_EQ(test_support::AwaitHealth(running.target, "", "NOT_SERVING", kWait), "NOT_SERVING");
  // After the notice new calls are refused while the call in flight is still computing.
  auto stub =
      v1::Scorer::NewStub(grpc::CreateChannel(running.target, grpc::InsecureChannelCredentials()));
  grpc::Status info_status;
  for (const absl::Time deadline = absl::Now() + kWait; absl::Now() < deadline;) {
    grpc::ClientContext context;
    v1::InfoResponse info;
    info_status = stub->Info(&context, v1::InfoRequest(), &info);
    if (!info_status.ok()) break;
    absl::SleepFor(absl::Milliseconds(10));
  }
  EXPECT_EQ(info_status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(info_status.error_message(), HasSubstr("draining"));
  v1::ScoreResponse response;
  const grpc::Status refused = RawScore(running.target, Encoded(Request(kStage1, 1)), &response);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(refused.error_message(), HasSubstr("draining"));
  gated->Open();
  occupant.join();
  EXPECT_TRUE(in_flight.ok()) << in_flight.status();
  stopper.join();
  running.server->Wait();
}

TEST(ScorerHealthTest, ServingOnlyAfterTheBackendIsLoadedAndWarmedUp) {
  absl::Notification release;
  ScorerServer server([&]() -> absl::StatusOr<std::unique_ptr<CascadeStage>> {
    release.WaitForNotification();  // a model that takes a while to load
    return Mock("gaussian", kStage1);
  });
  absl::StatusOr<int> port = server.Start("127.0.0.1:0", {});
  ASSERT_TRUE(port.ok()) << port.status();
  const std::string target = absl::StrCat("127.0.0.1:", *port);
  EXPECT_EQ(test_support::CheckHealth(target, ""), "NOT_SERVING");
  EXPECT_EQ(test_support::CheckHealth(target, "paintbrush.v1.Scorer"), "NOT_SERVING");
  v1::ScoreResponse response;
  EXPECT_EQ(RawScore(target, Encoded(Request(kStage1, 1)), &response).error_code(),
            grpc::StatusCode::UNAVAILABLE);

  // A client connecting now waits for the load instead of failing. A dns: target gets
  // round_robin with client-side health checking: the scorer is skipped until SERVING.
  absl::StatusOr<std::unique_ptr<CascadeStage>> client;
  std::thread connecting([&] {
    ClientOptions options;
    options.connect_timeout = kWait;
    client = ConnectScorer(absl::StrCat("dns:///", target), options);
  });
  release.Notify();
  ASSERT_TRUE(server.WaitUntilReady().ok());
  EXPECT_EQ(test_support::CheckHealth(target, ""), "SERVING");
  EXPECT_EQ(test_support::CheckHealth(target, "paintbrush.v1.Scorer"), "SERVING");
  EXPECT_EQ(test_support::CheckHealth(target, "no.such.Service"), "NOT_FOUND");
  connecting.join();
  ASSERT_TRUE(client.ok()) << client.status();
  EXPECT_TRUE((*client)->Score(Request(kStage1, 1)).ok());
}

class FailingWarmUpStage : public CascadeStage {
 public:
  FailingWarmUpStage() { info_.model_id = "broken"; }
  const StageInfo& info() const override { return info_; }
  absl::StatusOr<ImageBatch> Score(const ScoreRequest&) override {
    return absl::InternalError("weights are corrupt");
  }

 private:
  StageInfo info_ = Mock("zero", kStage1)->info();
};

TEST(ScorerHealthTest, FailedWarmUpStaysNotServing) {
  ScorerServer server(std::make_unique<FailingWarmUpStage>());
  absl::StatusOr<int> port = server.Start("127.0.0.1:0", {});
  ASSERT_TRUE(port.ok());
  const absl::Status ready = server.WaitUntilReady();
  EXPECT_EQ(ready.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(ready.message()), HasSubstr("warm-up Score failed: weights are corrupt"));
  EXPECT_EQ(test_support::CheckHealth(absl::StrCat("127.0.0.1:", *port), ""), "NOT_SERVING");
}

TEST(ScorerHealthTest, StageOrBatchMismatchFailsTheLoad) {
  ScorerServerOptions options;
  options.stage = 2;
  ScorerServer wrong_stage(Mock("gaussian", kStage1));
  ASSERT_TRUE(wrong_stage.Start("127.0.0.1:0", options).ok());
  EXPECT_THAT(std::string(wrong_stage.WaitUntilReady().message()),
              HasSubstr("stage: the backend serves stage 1"));
  options.stage = 1;
  options.batching.max_batch = 100;
  ScorerServer too_big(Mock("gaussian", kStage1, 8));
  ASSERT_TRUE(too_big.Start("127.0.0.1:0", options).ok());
  EXPECT_THAT(std::string(too_big.WaitUntilReady().message()),
              HasSubstr("max_batch: 100 exceeds the backend's max_batch 8"));
}

TEST(ScorerServiceTest, InfoReportsTheServedLimits) {
  ScorerServerOptions options;
  options.batching = {4, absl::Microseconds(1500), 32};
  options.max_message_bytes = 8 << 20;
  Running running = Serve(Mock("gaussian", kStage2, 16), options);
  auto stub =
      v1::Scorer::NewStub(grpc::CreateChannel(running.target, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  v1::InfoResponse info;
  ASSERT_TRUE(stub->Info(&context, v1::InfoRequest(), &info).ok());
  EXPECT_EQ(info.stage(), 2);
  EXPECT_EQ(info.resolution(), 32);
  EXPECT_EQ(info.lower_resolution(), 16);
  EXPECT_EQ(info.schedule(), "cosine");
  EXPECT_EQ(info.alphas_cumprod_size(), 1000);
  EXPECT_EQ(info.model_id(), Mock("gaussian", kStage2)->info().model_id);
  EXPECT_EQ(info.max_batch(), 4);
  EXPECT_EQ(info.max_queue_delay_us(), 1500);
  EXPECT_EQ(info.max_message_bytes(), 8 << 20);
}

struct BadRequest {
  std::string name;
  std::function<void(v1::ScoreRequest&)> spoil;
  grpc::StatusCode code;
  std::string message;
};

TEST(ScorerServiceTest, BadRequestsAreRefusedWithTheFieldAndTheServerGoesOn) {
  ScorerServerOptions options;
  options.batching.max_batch = 2;
  options.max_message_bytes = 1 << 20;
  Running running = Serve(Mock("gaussian", kStage2), options);
  const v1::ScoreRequest good = Encoded(Request(kStage2, 2));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<BadRequest> cases = {
      {"shape", [](v1::ScoreRequest& r) { r = Encoded(test::MakeRequest(2, 2, 16, 16, kPrompt)); },
       grpc::StatusCode::INVALID_ARGUMENT, "images: expected [B,3,32,32]"},
      {"dtype", [](v1::ScoreRequest& r) { r.mutable_images()->set_dtype(v1::DTYPE_UNSPECIFIED); },
       grpc::StatusCode::INVALID_ARGUMENT, "images.dtype: expected FLOAT32 or FLOAT16"},
      {"bytes", [](v1::ScoreRequest& r) { r.mutable_images()->mutable_data()->resize(100); },
       grpc::StatusCode::INVALID_ARGUMENT, "images.data: shape [2,3,32,32] of FLOAT32 needs"},
      {"nan",
       [nan](v1::ScoreRequest& r) {
         std::memcpy(r.mutable_lower_images()->mutable_data()->data() + 4 * 5, &nan, 4);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "lower_images: pixel [b=0,c=0,y=0,x=5]"},
      {"t", [](v1::ScoreRequest& r) { r.set_t(1, 1000); }, grpc::StatusCode::INVALID_ARGUMENT,
       "t[1] = 1000 is outside [0, 1000)"},
      {"s", [](v1::ScoreRequest& r) { r.set_s(0, -1); }, grpc::StatusCode::INVALID_ARGUMENT,
       "s[0] = -1"},
      {"prompt", [](v1::ScoreRequest& r) { r.clear_prompt(); }, grpc::StatusCode::INVALID_ARGUMENT,
       "prompt: expected 1 to"},
      {"seeds", [](v1::ScoreRequest& r) { r.mutable_noise_seeds()->RemoveLast(); },
       grpc::StatusCode::INVALID_ARGUMENT, "noise_seeds: expected 2 values"},
      {"response dtype", [](v1::ScoreRequest& r) { r.set_response_dtype(v1::DType(9)); },
       grpc::StatusCode::INVALID_ARGUMENT, "response_dtype"},
      {"stage", [](v1::ScoreRequest& r) { r.set_stage(1); }, grpc::StatusCode::INVALID_ARGUMENT,
       "stage: request is for stage 1"},
      {"batch", [](v1::ScoreRequest& r) { r = Encoded(Request(kStage2, 3)); },
       grpc::StatusCode::RESOURCE_EXHAUSTED, "images: batch 3 exceeds max_batch 2"},
      {"oversized", [](v1::ScoreRequest& r) { r.set_id(std::string(1 << 20, 'x')); },
       grpc::StatusCode::RESOURCE_EXHAUSTED, "larger than max"},
  };
  for (const BadRequest& c : cases) {
    SCOPED_TRACE(c.name);
    v1::ScoreRequest bad = good;
    c.spoil(bad);
    v1::ScoreResponse response;
    const grpc::Status status = RawScore(running.target, bad, &response);
    EXPECT_EQ(status.error_code(), c.code) << status.error_message();
    EXPECT_THAT(status.error_message(), HasSubstr(c.message));
    ASSERT_TRUE(RawScore(running.target, good, &response).ok());
    EXPECT_EQ(response.residuals().shape_size(), 4);
    EXPECT_EQ(response.batch_size(), 2);
  }
  EXPECT_EQ(RequestsWithCode(*running.server, "INVALID_ARGUMENT", 2), 10);
}

// Bytes that are no ScoreRequest at all (garbage, a truncated message, a string that is not
// UTF-8) get INVALID_ARGUMENT with a reason, not gRPC's bare UNIMPLEMENTED; a good call follows.
TEST(ScorerServiceTest, BytesThatAreNoRequestAreInvalidArgument) {
  Running running = Serve(Mock("gaussian", kStage1));
  auto channel = grpc::CreateChannel(running.target, grpc::InsecureChannelCredentials());
  std::string truncated;
  ASSERT_TRUE(Encoded(Request(kStage1, 1)).SerializeToString(&truncated));
  truncated.resize(truncated.size() / 2);
  v1::ScoreRequest bad_utf8 = Encoded(Request(kStage1, 1));
  bad_utf8.set_prompt("\xff\xfe");
  std::string bad_utf8_bytes;
  ASSERT_TRUE(bad_utf8.SerializeToString(&bad_utf8_bytes));
  for (const std::string& bytes : {std::string("\x07garbage\xff\xff\xff"), truncated, bad_utf8_bytes}) {
    const grpc::Status status = test_support::RawUnaryCall(channel, "/paintbrush.v1.Scorer/Score", bytes);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
    EXPECT_THAT(status.error_message(), HasSubstr("not a paintbrush.v1.ScoreRequest"));
    EXPECT_THAT(status.error_message(), HasSubstr(absl::StrCat(bytes.size(), " bytes")));
    v1::ScoreResponse good;
    EXPECT_TRUE(RawScore(running.target, Encoded(Request(kStage1, 1)), &good).ok());
  }
}

TEST(ScorerClientTest, ErrorsCarryTheServerCodeAndMessage) {
  Running running = Serve(Mock("gaussian", kStage1));
  std::unique_ptr<CascadeStage> remote = Connect(running.target);
  ScoreRequest request = Request(kStage1, 1);
  request.images.data[3] = std::numeric_limits<float>::infinity();
  absl::StatusOr<ImageBatch> result = remote->Score(request);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(result.status().message()),
              HasSubstr(absl::StrCat("scorer ", running.target, ": images: pixel")));

  ClientOptions small;
  small.max_message_bytes = 16 << 10;  // Info (1000 alphas_cumprod) fits, 2 views at 32^2 do not
  std::unique_ptr<CascadeStage> limited = Connect(running.target, small);
  ASSERT_NE(limited, nullptr);
  absl::StatusOr<ImageBatch> big = limited->Score(Request(kStage1, 2));
  EXPECT_EQ(big.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(big.status().message()), HasSubstr("send fewer views per call"));
}

TEST(ScorerClientTest, DnsTargetsSkipAScorerThatIsNotServing) {
  ScorerServerOptions options;
  // NOT_SERVING, yet still answering: long enough for the two calls below on a loaded machine
  // (Shutdown, and so the test, takes all of it).
  options.drain_notice = absl::Seconds(5);
  Running running = Serve(Mock("gaussian", kStage1), options);
  ClientOptions quick;
  quick.timeout = absl::Milliseconds(300);
  std::unique_ptr<CascadeStage> direct = Connect(running.target, quick);
  std::unique_ptr<CascadeStage> balanced = Connect("dns:///" + running.target, quick);
  const ScoreRequest request = Request(kStage1, 1);
  ASSERT_TRUE(balanced->Score(request).ok());
  std::thread stopper([&] { running.server->Shutdown(); });
  ASSERT_EQ(test_support::AwaitHealth(running.target, "", "NOT_SERVING", kWait), "NOT_SERVING");
  EXPECT_TRUE(direct->Score(request).ok());
  // The only replica is unhealthy: the call waits for a ready one until its deadline.
  EXPECT_EQ(balanced->Score(request).status().code(), absl::StatusCode::kDeadlineExceeded);
  stopper.join();
}

TEST(ScorerClientTest, ConnectFailsWithinItsTimeoutWhenNothingListens) {
  ScorerServer placeholder(Mock("zero", kStage1));
  absl::StatusOr<int> port = placeholder.Start("127.0.0.1:0", {});
  ASSERT_TRUE(port.ok());
  placeholder.Shutdown();  // the port is now closed
  ClientOptions options;
  options.connect_timeout = absl::Milliseconds(300);
  absl::StatusOr<std::unique_ptr<CascadeStage>> client =
      ConnectScorer(absl::StrCat("127.0.0.1:", *port), options);
  ASSERT_FALSE(client.ok());
  EXPECT_THAT(std::string(client.status().message()), HasSubstr("no ready scorer within"));
}

}  // namespace
}  // namespace pb
