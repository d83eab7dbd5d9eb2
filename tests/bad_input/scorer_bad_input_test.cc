// Bad Score requests to one real `paintbrush scorer` (stage 2, mock backend, 32 px over 16 px,
// max batch 4, 1 MiB messages) on loopback. Each case damages a good request, or sends raw bytes
// past the client's serializer; the answer must carry the case's code and words, and a good
// Score on the same process must still succeed afterwards.
#include <gtest/gtest.h>

#include <climits>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "paintbrush/v1/scorer.grpc.pb.h"
#include "tests/bad_input/bad_input_util.h"
#include "tests/support/scratch_dir.h"

namespace pb::bad_input {
namespace {

namespace v1 = paintbrush::v1;
using grpc::StatusCode;

constexpr char kScoreMethod[] = "/paintbrush.v1.Scorer/Score";
constexpr int kResolution = 32, kLower = 16, kMaxBatch = 4, kMaxMessageBytes = 1 << 20;

// Two views of mid-grey at t 400/500, s 250/260: a request the stage answers.
v1::ScoreRequest GoodRequest() {
  v1::ScoreRequest r;
  r.set_id("good");
  r.set_stage(2);
  *r.mutable_images() = FloatTensor({2, 3, kResolution, kResolution}, 0.5f);
  *r.mutable_lower_images() = FloatTensor({2, 3, kLower, kLower}, 0.5f);
  r.add_t(400);
  r.add_t(500);
  r.add_s(250);
  r.add_s(260);
  r.set_prompt("a creature with a blue tail");
  r.add_noise_seeds(1);
  r.add_noise_seeds(2);
  return r;
}

struct ScoreCase {
  std::string name;
  std::function<void(v1::ScoreRequest&)> damage;  // applied to GoodRequest()
  std::function<std::string()> raw;               // when set: these bytes are the request
  Want want;
};

void PrintTo(const ScoreCase& c, std::ostream* os) { *os << c.name; }

ScoreCase Damaged(const std::string& name, std::function<void(v1::ScoreRequest&)> damage,
                  StatusCode code, std::vector<std::string> words,
                  std::vector<std::string> forbidden = {}) {
  return {name, std::move(damage), nullptr, {code, std::move(words), std::move(forbidden)}};
}

// What a message that does not parse as a ScoreRequest must say.
const std::vector<std::string> kUnparsable = {"parse|decode|malformed|deserial|ScoreRequest"};

ScoreCase Raw(const std::string& name, std::function<std::string()> bytes,
              StatusCode code = StatusCode::INVALID_ARGUMENT,
              std::vector<std::string> words = kUnparsable) {
  return {name, nullptr, std::move(bytes), {code, std::move(words)}};
}

// Sets pixel `i` of the tensor's float32 data.
void SetPixel(v1::Tensor* t, size_t i, float v) {
  std::memcpy(t->mutable_data()->data() + 4 * i, &v, 4);
}

// The good request, serialized, with the first `from` replaced by `to` (same length).
std::string GoodBytesReplacing(const std::string& prompt, const std::string& from,
                               const std::string& to) {
  v1::ScoreRequest r = GoodRequest();
  r.set_prompt(prompt);
  std::string bytes = r.SerializeAsString();
  bytes.replace(bytes.find(from), from.size(), to);
  return bytes;
}

const float kNan = std::numeric_limits<float>::quiet_NaN();
const float kInf = std::numeric_limits<float>::infinity();
const std::string kLongPrompt(1100, 'x');  // the scorer takes up to 1024 bytes

std::vector<ScoreCase> Cases() {
  using S = StatusCode;
  return {
      Damaged("Good", [](v1::ScoreRequest&) {}, S::OK, {}),
      // The stage and the images.
      Damaged("WrongStage", [](v1::ScoreRequest& r) { r.set_stage(1); }, S::INVALID_ARGUMENT,
              {"stage"}),
      Damaged("StageZero", [](v1::ScoreRequest& r) { r.set_stage(0); }, S::INVALID_ARGUMENT,
              {"stage"}),
      Damaged("ImagesMissing", [](v1::ScoreRequest& r) { r.clear_images(); }, S::INVALID_ARGUMENT,
              {"images"}),
      Damaged("ImagesRank3",
              [](v1::ScoreRequest& r) {
                *r.mutable_images() = FloatTensor({2, 3, 32}, 0.5f);
              },
              S::INVALID_ARGUMENT, {"images"}),
      Damaged("ImagesWrongResolution",
              [](v1::ScoreRequest& r) {
                *r.mutable_images() = FloatTensor({2, 3, 16, 16}, 0.5f);
              },
              S::INVALID_ARGUMENT, {"images", "32"}),
      Damaged("ImagesFourChannels",
              [](v1::ScoreRequest& r) {
                *r.mutable_images() = FloatTensor({2, 4, 32, 32}, 0.5f);
              },
              S::INVALID_ARGUMENT, {"images"}),
      Damaged("ImagesBatchZero",
              [](v1::ScoreRequest& r) {
                *r.mutable_images() = FloatTensor({0, 3, 32, 32}, 0.5f);
              },
              S::INVALID_ARGUMENT, {"images"}),
      Damaged("ImagesNegativeDimension",
              [](v1::ScoreRequest& r) { r.mutable_images()->set_shape(2, -32); },
              S::INVALID_ARGUMENT, {"images"}),
      Damaged("ImagesShapeOverflows",
              [](v1::ScoreRequest& r) {
                r.mutable_images()->set_shape(0, int64_t(1) << 40);
                r.mutable_images()->set_shape(2, int64_t(1) << 20);
                r.mutable_images()->set_shape(3, int64_t(1) << 20);
              },
              S::INVALID_ARGUMENT, {"images"}),
      Damaged("ImagesDataShort",
              [](v1::ScoreRequest& r) { r.mutable_images()->mutable_data()->resize(100); },
              S::INVALID_ARGUMENT, {"images"}),
      Damaged("ImagesDataOddBytes",
              [](v1::ScoreRequest& r) { r.mutable_images()->mutable_data()->push_back('\0'); },
              S::INVALID_ARGUMENT, {"images"}),
      Damaged("ImagesDtypeUnspecified",
              [](v1::ScoreRequest& r) { r.mutable_images()->set_dtype(v1::DTYPE_UNSPECIFIED); },
              S::INVALID_ARGUMENT, {"images", "dtype"}),
      Damaged("ImagesDtypeUnknown",
              [](v1::ScoreRequest& r) { r.mutable_images()->set_dtype(v1::DType(7)); },
              S::INVALID_ARGUMENT, {"images", "dtype"}),
      Damaged("ImagesNan", [](v1::ScoreRequest& r) { SetPixel(r.mutable_images(), 77, kNan); },
              S::INVALID_ARGUMENT, {"images", "nan|finite"}),
      Damaged("ImagesInfinite", [](v1::ScoreRequest& r) { SetPixel(r.mutable_images(), 5, -kInf); },
              S::INVALID_ARGUMENT, {"images", "inf|finite"}),
      Damaged("ImagesOutOfRange",
              [](v1::ScoreRequest& r) { SetPixel(r.mutable_images(), 0, 2.0f); },
              S::INVALID_ARGUMENT, {"images", "[0,1]|[0, 1]|range"}),
      // The stage-1 renders a stage 2 needs.
      Damaged("LowerMissing", [](v1::ScoreRequest& r) { r.clear_lower_images(); },
              S::INVALID_ARGUMENT, {"lower_images"}),
      Damaged("LowerWrongResolution",
              [](v1::ScoreRequest& r) {
                *r.mutable_lower_images() = FloatTensor({2, 3, 8, 8}, 0.5f);
              },
              S::INVALID_ARGUMENT, {"lower_images", "16"}),
      Damaged("LowerBatchMismatch",
              [](v1::ScoreRequest& r) {
                *r.mutable_lower_images() = FloatTensor({3, 3, 16, 16}, 0.5f);
              },
              S::INVALID_ARGUMENT, {"lower_images"}),
      Damaged("LowerNan", [](v1::ScoreRequest& r) { SetPixel(r.mutable_lower_images(), 3, kNan); },
              S::INVALID_ARGUMENT, {"lower_images", "nan|finite"}),
      // Timesteps.
      Damaged("TNegative", [](v1::ScoreRequest& r) { r.set_t(0, -1); }, S::INVALID_ARGUMENT,
              {"t[0]"}),
      Damaged("TPastEnd", [](v1::ScoreRequest& r) { r.set_t(1, 1000); }, S::INVALID_ARGUMENT,
              {"t[1]", "1000"}),
      Damaged("TInt32Min", [](v1::ScoreRequest& r) { r.set_t(0, INT_MIN); }, S::INVALID_ARGUMENT,
              {"t[0]"}),
      Damaged("TCountWrong", [](v1::ScoreRequest& r) { r.mutable_t()->RemoveLast(); },
              S::INVALID_ARGUMENT, {"values|view"}),
      Damaged("SNegative", [](v1::ScoreRequest& r) { r.set_s(0, -5); }, S::INVALID_ARGUMENT,
              {"s[0]"}),
      Damaged("SPastEnd", [](v1::ScoreRequest& r) { r.set_s(1, 5000); }, S::INVALID_ARGUMENT,
              {"s[1]", "5000"}),
      Damaged("SMissing", [](v1::ScoreRequest& r) { r.clear_s(); }, S::INVALID_ARGUMENT,
              {"values|view"}),
      Damaged("SeedsCountWrong", [](v1::ScoreRequest& r) { r.add_noise_seeds(3); },
              S::INVALID_ARGUMENT, {"noise_seeds"}),
      // The prompt and the answer's type.
      Damaged("PromptEmpty", [](v1::ScoreRequest& r) { r.clear_prompt(); }, S::INVALID_ARGUMENT,
              {"prompt"}),
      Damaged("PromptTooLong", [](v1::ScoreRequest& r) { r.set_prompt(kLongPrompt); },
              S::INVALID_ARGUMENT, {"prompt", "1024"}, {kLongPrompt.substr(0, 100)}),
      Damaged("ResponseDtypeUnknown",
              [](v1::ScoreRequest& r) { r.set_response_dtype(v1::DType(7)); }, S::INVALID_ARGUMENT,
              {"response_dtype"}),
      // Over the server's limits.
      Damaged("BatchOverMax",
              [](v1::ScoreRequest& r) {
                *r.mutable_images() = FloatTensor({kMaxBatch + 1, 3, 32, 32}, 0.5f);
                *r.mutable_lower_images() = FloatTensor({kMaxBatch + 1, 3, 16, 16}, 0.5f);
                for (int i = 2; i <= kMaxBatch; ++i) {
                  r.add_t(400);
                  r.add_s(250);
                  r.add_noise_seeds(i + 1);
                }
              },
              S::RESOURCE_EXHAUSTED, {"batch", "4"}),
      Damaged("MessageOverMax",
              [](v1::ScoreRequest& r) {
                *r.mutable_images() = FloatTensor({2, 3, 512, 512}, 0.5f);
              },
              S::RESOURCE_EXHAUSTED, {"larger|max|size|bytes"}),
      // Bytes that are no ScoreRequest, past the client's serializer.
      Raw("RawAllOnes", [] { return std::string(32, '\xff'); }),
      Raw("RawTruncated",
          [] {
            const std::string good = GoodRequest().SerializeAsString();
            return good.substr(0, good.size() / 3);
          }),
      Raw("RawBadWireType", [] { return std::string("\x0f\x01\x02\x03", 4); }),
      Raw("RawFieldNumberZero", [] { return std::string("\x00\x01\x02", 3); }),
      Raw("RawLengthPastEnd", [] { return std::string("\x1a\xff\xff\xff\x0f\x01\x02", 7); }),
      Raw("RawUnclosedGroup", [] { return std::string("\x0b\x08\x01", 3); }),
      Raw("RawPromptNotUtf8",
          [] { return GoodBytesReplacing("a bZue tail", "bZue", "b\xff\xfeu"); },
          StatusCode::INVALID_ARGUMENT, {"prompt|UTF-8|parse|decode|malformed|ScoreRequest"}),
      Raw("RawEmptyMessage", [] { return std::string(); }, StatusCode::INVALID_ARGUMENT, {"stage"}),
  };
}

class ScorerBadInput : public ::testing::TestWithParam<ScoreCase> {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test_support::ScratchDir();
    server_ = new Service(
        {"scorer", "--stage", "2", "--resolution", std::to_string(kResolution),
         "--lower-resolution", std::to_string(kLower), "--max-batch", std::to_string(kMaxBatch),
         "--max-message-bytes", std::to_string(kMaxMessageBytes)},
        *dir_ / "scorer.log");
    server_->Restart();
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }

  static grpc::Status Score(const v1::ScoreRequest& request) {
    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(64 << 20);  // the server, not this client, must refuse big ones
    auto stub = v1::Scorer::NewStub(
        grpc::CreateCustomChannel(server_->address(), grpc::InsecureChannelCredentials(), args));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::ScoreResponse response;
    return stub->Score(&context, request, &response);
  }

  static test_support::ScratchDir* dir_;
  static Service* server_;
};

test_support::ScratchDir* ScorerBadInput::dir_ = nullptr;
Service* ScorerBadInput::server_ = nullptr;

TEST_P(ScorerBadInput, RefusedAndTheServerStillScores) {
  const ScoreCase& c = GetParam();
  if (!server_->Serving()) ASSERT_TRUE(server_->Restart());  // an earlier case took it down
  grpc::Status status;
  if (c.raw) {
    status = RawUnaryCall(server_->address(), kScoreMethod, c.raw(), std::chrono::seconds(30));
  } else {
    v1::ScoreRequest request = GoodRequest();
    c.damage(request);
    status = Score(request);
  }
  const std::string message = c.want.code == 0 && status.ok() ? "ok" : status.error_message();
  EXPECT_EQ(Verdict(c.name, c.want, Codes::kGrpc, int(status.error_code()), message), "");
  const grpc::Status good = Score(GoodRequest());
  EXPECT_TRUE(good.ok()) << "BADINPUT " << c.name
                         << ": a good Score after it failed: " << CodeName(good.error_code())
                         << ": " << good.error_message() << "\nscorer log:\n"
                         << server_->LogTail();
}

INSTANTIATE_TEST_SUITE_P(Scorer, ScorerBadInput, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<ScoreCase>& info) {
                           return info.param.name;
                         });

}  // namespace
}  // namespace pb::bad_input
