#include <cmath>
#include <limits>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scorer/cascade_stage.h"
#include "tests/scorer/scorer_test_util.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

constexpr char kPrompt[] = "a 3d render of a gray cow with yellow necklace";

StageInfo BaseInfo() {
  StageInfo info;
  info.stage = 1;
  info.resolution = 8;
  info.schedule = CosineSchedule(1000);
  info.max_batch = 4;
  return info;
}

StageInfo UpperInfo() {
  StageInfo info = BaseInfo();
  info.stage = 2;
  info.lower_resolution = 4;
  return info;
}

ScoreRequest BaseRequest() { return MakeTestRequest(1, 2, 8, 0, kPrompt); }
ScoreRequest UpperRequest() { return MakeTestRequest(2, 2, 8, 4, kPrompt); }

void ExpectInvalid(const StageInfo& info, const ScoreRequest& request,
                   const std::string& message_part) {
  const absl::Status status = ValidateScoreRequest(info, request);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_THAT(status.message(), HasSubstr(message_part));
}

TEST(ValidateScoreRequestTest, AcceptsValidRequests) {
  EXPECT_TRUE(ValidateScoreRequest(BaseInfo(), BaseRequest()).ok());
  EXPECT_TRUE(ValidateScoreRequest(UpperInfo(), UpperRequest()).ok());
  ScoreRequest full = MakeTestRequest(1, 4, 8, 0, std::string(1024, 'a'));
  full.t = {0, 999, 20, 980};
  EXPECT_TRUE(ValidateScoreRequest(BaseInfo(), full).ok());
}

TEST(ValidateScoreRequestTest, StageMustMatch) {
  ScoreRequest request = BaseRequest();
  request.stage = 2;
  ExpectInvalid(BaseInfo(), request, "stage: request is for stage 2, this backend serves stage 1");
}

TEST(ValidateScoreRequestTest, ImageShapeIsNamed) {
  ExpectInvalid(BaseInfo(), MakeTestRequest(1, 2, 4, 0, kPrompt),
                "images: expected [B,3,8,8] with B >= 1, got [2,3,4,4]");
  ScoreRequest four_channels = BaseRequest();
  four_channels.images = ImageBatch(2, 4, 8, 8, 0.5f);
  ExpectInvalid(BaseInfo(), four_channels, "got [2,4,8,8]");
  ScoreRequest not_square = BaseRequest();
  not_square.images = ImageBatch(2, 3, 8, 6, 0.5f);
  ExpectInvalid(BaseInfo(), not_square, "got [2,3,8,6]");
  ScoreRequest empty = BaseRequest();
  empty.images = ImageBatch();
  ExpectInvalid(BaseInfo(), empty, "images: expected [B,3,8,8] with B >= 1, got [0,0,0,0]");
}

TEST(ValidateScoreRequestTest, DataSizeMustMatchShape) {
  ScoreRequest request = BaseRequest();
  request.images.data.pop_back();
  ExpectInvalid(BaseInfo(), request, "images: shape [2,3,8,8] needs 384 floats, data has 383");
}

TEST(ValidateScoreRequestTest, BatchAboveLimitIsResourceExhausted) {
  const absl::Status status =
      ValidateScoreRequest(BaseInfo(), MakeTestRequest(1, 5, 8, 0, kPrompt));
  EXPECT_EQ(status.code(), absl::StatusCode::kResourceExhausted) << status;
  EXPECT_THAT(status.message(), HasSubstr("images: batch 5 exceeds max_batch 4"));
}

TEST(ValidateScoreRequestTest, FirstBadPixelIsNamed) {
  ScoreRequest request = BaseRequest();
  // b=1, c=2, y=3, x=4 in NCHW; a later bad pixel must not be the one reported.
  const size_t index = 1 * 192 + 2 * 64 + 3 * 8 + 4;
  request.images.data[index] = std::numeric_limits<float>::quiet_NaN();
  request.images.data[index + 1] = std::numeric_limits<float>::infinity();
  ExpectInvalid(BaseInfo(), request, "images: pixel [b=1,c=2,y=3,x=4] (flat index 348) is nan");

  for (float bad : {std::numeric_limits<float>::infinity(), 1.02f, -0.02f, 7.f}) {
    ScoreRequest out_of_range = BaseRequest();
    out_of_range.images.data[5] = bad;
    ExpectInvalid(BaseInfo(), out_of_range, "images: pixel [b=0,c=0,y=0,x=5]");
  }
}

TEST(ValidateScoreRequestTest, PixelsSlightlyOutsideUnitRangeAreTolerated) {
  ScoreRequest request = BaseRequest();
  request.images.data[0] = -0.005f;
  request.images.data[1] = 1.005f;
  EXPECT_TRUE(ValidateScoreRequest(BaseInfo(), request).ok());
}

TEST(ValidateScoreRequestTest, TimestepsArePerViewAndInRange) {
  ScoreRequest too_few = BaseRequest();
  too_few.t.pop_back();
  ExpectInvalid(BaseInfo(), too_few, "t: expected 2 values (one per view), got 1");
  ScoreRequest negative = BaseRequest();
  negative.t[1] = -1;
  ExpectInvalid(BaseInfo(), negative, "t[1] = -1 is outside [0, 1000)");
  ScoreRequest too_large = BaseRequest();
  too_large.t[0] = 1000;
  ExpectInvalid(BaseInfo(), too_large, "t[0] = 1000 is outside [0, 1000)");
}

TEST(ValidateScoreRequestTest, SeedsArePerView) {
  ScoreRequest request = BaseRequest();
  request.noise_seeds.push_back(7);
  ExpectInvalid(BaseInfo(), request, "noise_seeds: expected 2 values (one per view), got 3");
}

TEST(ValidateScoreRequestTest, PromptLengthIsBounded) {
  ScoreRequest empty = BaseRequest();
  empty.prompt.clear();
  ExpectInvalid(BaseInfo(), empty, "prompt: expected 1 to 1024 bytes, got 0");
  ScoreRequest long_prompt = BaseRequest();
  long_prompt.prompt = std::string(1025, 'a');
  ExpectInvalid(BaseInfo(), long_prompt, "prompt: expected 1 to 1024 bytes, got 1025");
}

TEST(ValidateScoreRequestTest, BaseStageRejectsLowerStageFields) {
  ScoreRequest with_lower = BaseRequest();
  with_lower.lower_images = ImageBatch(2, 3, 4, 4, 0.5f);
  ExpectInvalid(BaseInfo(), with_lower, "lower_images: must be empty for the base stage");
  ScoreRequest with_s = BaseRequest();
  with_s.s = {300, 300};
  ExpectInvalid(BaseInfo(), with_s, "s: must be empty for the base stage, got 2 values");
}

TEST(ValidateScoreRequestTest, UpperStageRequiresLowerImages) {
  ScoreRequest missing = UpperRequest();
  missing.lower_images = ImageBatch();
  ExpectInvalid(UpperInfo(), missing,
                "lower_images: required for stage 2: expected [2,3,4,4], got none");
  ScoreRequest wrong_resolution = UpperRequest();
  wrong_resolution.lower_images = ImageBatch(2, 3, 8, 8, 0.5f);
  ExpectInvalid(UpperInfo(), wrong_resolution, "lower_images: expected [2,3,4,4], got [2,3,8,8]");
  ScoreRequest wrong_batch = UpperRequest();
  wrong_batch.lower_images = ImageBatch(1, 3, 4, 4, 0.5f);
  ExpectInvalid(UpperInfo(), wrong_batch, "lower_images: expected [2,3,4,4], got [1,3,4,4]");
  ScoreRequest bad_pixel = UpperRequest();
  bad_pixel.lower_images.data[50] = -1.f;
  ExpectInvalid(UpperInfo(), bad_pixel, "lower_images: pixel [b=1,c=0,y=0,x=2]");
}

TEST(ValidateScoreRequestTest, UpperStageNeedsNoiseLevels) {
  ScoreRequest missing = UpperRequest();
  missing.s.clear();
  ExpectInvalid(UpperInfo(), missing, "s: expected 2 values (one per view), got 0");
  ScoreRequest out_of_range = UpperRequest();
  out_of_range.s[1] = 1000;
  ExpectInvalid(UpperInfo(), out_of_range, "s[1] = 1000 is outside [0, 1000)");
}

}  // namespace
}  // namespace pb
