#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "common/rng.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scorer/cascade_stage.h"
#include "scorer/colour_words.h"
#include "tests/scorer/scorer_test_util.h"

namespace pb {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

using Params = std::map<std::string, std::string>;

constexpr char kLocalPrompt[] = "a 3d render of a gray cow with yellow necklace";
constexpr char kStylePrompt[] = "a 3d render of a gray cow with gold chain necklace";
constexpr char kBackgroundPrompt[] = "a 3d render of a cow with yellow necklace";
const Vec3 kYellow{0.8f, 1.0f, 0.0f};
const Vec3 kGray{0.71f, 0.71f, 0.71f};

StageConfig Config(const std::string& type, int stage, int resolution, int lower_resolution,
                   Params params = {}) {
  StageConfig config;
  config.type = type;
  config.stage = stage;
  config.resolution = resolution;
  config.lower_resolution = lower_resolution;
  config.params = std::move(params);
  return config;
}

std::unique_ptr<CascadeStage> Make(const StageConfig& config) {
  absl::StatusOr<std::unique_ptr<CascadeStage>> stage = CreateStage(config);
  EXPECT_TRUE(stage.ok()) << stage.status();
  return stage.ok() ? std::move(*stage) : nullptr;
}

void ExpectConfigError(const StageConfig& config, const std::string& message_part) {
  absl::StatusOr<std::unique_ptr<CascadeStage>> stage = CreateStage(config);
  EXPECT_EQ(stage.status().code(), absl::StatusCode::kInvalidArgument) << stage.status();
  EXPECT_THAT(stage.status().message(), HasSubstr(message_part));
}

// A CHW image of constant colour per channel.
std::vector<float> Uniform(Vec3 colour, int resolution) {
  const size_t plane = size_t(resolution) * resolution;
  std::vector<float> image(3 * plane);
  for (int c = 0; c < 3; ++c) std::fill_n(image.begin() + c * plane, plane, colour[c]);
  return image;
}

// Checks every view of `residual` against the closed form for targets[b] (CHW).
void ExpectClosedForm(const ImageBatch& residual, const ScoreRequest& request,
                      const NoiseSchedule& schedule, double sigma,
                      const std::vector<std::vector<float>>& targets) {
  ASSERT_TRUE(residual.SameShape(request.images));
  for (int b = 0; b < residual.batch; ++b) {
    const std::vector<double> expected =
        ClosedFormResidual(schedule, request.t[b], sigma, request.images.image(b),
                           targets[b].data(), request.noise_seeds[b], residual.image_size());
    for (size_t i = 0; i < expected.size(); ++i) {
      ASSERT_NEAR(residual.image(b)[i], expected[i], 1e-5) << "view " << b << " index " << i;
    }
  }
}

TEST(CreateStageTest, RejectsBadConfig) {
  ExpectConfigError(Config("warp", 1, 64, 0),
                    "type: unknown stage backend 'warp' (valid: zero, gaussian, region, mock)");
  ExpectConfigError(Config("zero", 0, 64, 0), "stage: expected a 1-based cascade position, got 0");
  ExpectConfigError(Config("zero", 1, 0, 0), "resolution: expected [1, 4096], got 0");
  ExpectConfigError(Config("zero", 1, 64, 16), "lower_resolution: must be 0 for the base stage");
  ExpectConfigError(Config("zero", 2, 256, 0), "lower_resolution: stage 2 needs [1, 256], got 0");
  ExpectConfigError(Config("zero", 2, 64, 128), "lower_resolution: stage 2 needs [1, 64], got 128");
  StageConfig bad_schedule = Config("zero", 1, 64, 0);
  bad_schedule.schedule = "quadratic";
  ExpectConfigError(bad_schedule, "schedule: unknown noise schedule 'quadratic'");
}

TEST(CreateStageTest, UnknownParamsListValidKeys) {
  ExpectConfigError(Config("gaussian", 1, 64, 0, {{"sigmaa", "0.1"}}),
                    "params: unknown key 'sigmaa' for stage type 'gaussian' (valid: colour, "
                    "fallback_colour, max_batch, sigma)");
  ExpectConfigError(Config("region", 1, 64, 0, {{"colour", "red"}}),
                    "(valid: base_colour, fraction, max_batch, region_colour, sigma)");
  ExpectConfigError(Config("zero", 1, 64, 0, {{"sigma", "1"}}), "(valid: max_batch)");
}

TEST(CreateStageTest, RejectsBadParamValues) {
  ExpectConfigError(Config("gaussian", 1, 64, 0, {{"sigma", "abc"}}),
                    "params.sigma: expected a number in [0.001, 10], got 'abc'");
  ExpectConfigError(Config("gaussian", 1, 64, 0, {{"sigma", "0"}}), "params.sigma");
  ExpectConfigError(Config("gaussian", 1, 64, 0, {{"colour", "chartreuse"}}),
                    "params.colour: expected a colour word or r,g,b");
  ExpectConfigError(Config("gaussian", 1, 64, 0, {{"fallback_colour", "1,2,3"}}),
                    "params.fallback_colour");
  ExpectConfigError(Config("region", 1, 64, 0, {{"fraction", "1.5"}}), "params.fraction");
  ExpectConfigError(Config("region", 1, 64, 0, {{"base_colour", "0.1,0.2"}}), "params.base_colour");
  ExpectConfigError(Config("zero", 1, 64, 0, {{"max_batch", "0"}}),
                    "params.max_batch: expected an integer in [1, 4096], got '0'");
}

TEST(CreateStageTest, InfoDescribesTheStage) {
  std::unique_ptr<CascadeStage> stage = Make(Config("gaussian", 2, 32, 8, {{"sigma", "0.2"}}));
  ASSERT_NE(stage, nullptr);
  const StageInfo& info = stage->info();
  EXPECT_EQ(info.stage, 2);
  EXPECT_EQ(info.resolution, 32);
  EXPECT_EQ(info.lower_resolution, 8);
  EXPECT_EQ(info.schedule.name, "cosine");
  EXPECT_EQ(info.schedule.num_timesteps(), 1000);
  EXPECT_EQ(info.max_batch, 64);
  EXPECT_THAT(info.model_id, StartsWith("mock:gaussian sigma=0.2"));
  std::unique_ptr<CascadeStage> mock = Make(Config("mock", 1, 16, 0));
  ASSERT_NE(mock, nullptr);
  EXPECT_THAT(mock->info().model_id, StartsWith("mock:region"));
}

TEST(MockStageTest, MaxBatchParamLimitsRequests) {
  std::unique_ptr<CascadeStage> stage = Make(Config("zero", 1, 8, 0, {{"max_batch", "2"}}));
  ASSERT_NE(stage, nullptr);
  EXPECT_EQ(stage->info().max_batch, 2);
  EXPECT_TRUE(stage->Score(MakeTestRequest(1, 2, 8, 0, kLocalPrompt)).ok());
  EXPECT_EQ(stage->Score(MakeTestRequest(1, 3, 8, 0, kLocalPrompt)).status().code(),
            absl::StatusCode::kResourceExhausted);
}

TEST(MockStageTest, UpperStageRequiresLowerImages) {
  for (const char* type : {"zero", "gaussian", "region"}) {
    std::unique_ptr<CascadeStage> stage = Make(Config(type, 2, 16, 8));
    ASSERT_NE(stage, nullptr);
    ScoreRequest request = MakeTestRequest(2, 2, 16, 8, kLocalPrompt);
    EXPECT_TRUE(stage->Score(request).ok()) << type;
    request.lower_images = ImageBatch();
    absl::StatusOr<ImageBatch> residual = stage->Score(request);
    EXPECT_EQ(residual.status().code(), absl::StatusCode::kInvalidArgument) << type;
    EXPECT_THAT(residual.status().message(), HasSubstr("lower_images: required")) << type;
  }
}

TEST(MockStageTest, ZeroStageHasNoResidual) {
  std::unique_ptr<CascadeStage> stage = Make(Config("zero", 1, 8, 0));
  ASSERT_NE(stage, nullptr);
  absl::StatusOr<ImageBatch> residual = stage->Score(MakeTestRequest(1, 3, 8, 0, kLocalPrompt));
  ASSERT_TRUE(residual.ok()) << residual.status();
  EXPECT_EQ(residual->batch, 3);
  EXPECT_EQ(residual->channels, 3);
  EXPECT_EQ(residual->height, 8);
  EXPECT_THAT(residual->data, ::testing::Each(0.f));
}

TEST(MockStageTest, NoiseIsAPureFunctionOfEachViewsSeed) {
  std::unique_ptr<CascadeStage> stage = Make(Config("gaussian", 1, 16, 0));
  ASSERT_NE(stage, nullptr);
  const ScoreRequest request = MakeTestRequest(1, 3, 16, 0, kStylePrompt);
  absl::StatusOr<ImageBatch> first = stage->Score(request);
  absl::StatusOr<ImageBatch> again = stage->Score(request);
  ASSERT_TRUE(first.ok() && again.ok());
  EXPECT_EQ(std::memcmp(first->data.data(), again->data.data(), first->data.size() * 4), 0);

  ScoreRequest reseeded = request;
  reseeded.noise_seeds[1] += 1;
  absl::StatusOr<ImageBatch> other = stage->Score(reseeded);
  ASSERT_TRUE(other.ok());
  const size_t n = first->image_size();
  EXPECT_EQ(std::memcmp(first->image(0), other->image(0), n * 4), 0);
  EXPECT_NE(std::memcmp(first->image(1), other->image(1), n * 4), 0);
  EXPECT_EQ(std::memcmp(first->image(2), other->image(2), n * 4), 0);

  // Views are independent: scoring view 2 alone gives the same residual.
  ScoreRequest single = MakeTestRequest(1, 1, 16, 0, kStylePrompt);
  std::copy_n(request.images.image(2), n, single.images.image(0));
  single.t = {request.t[2]};
  single.noise_seeds = {request.noise_seeds[2]};
  absl::StatusOr<ImageBatch> alone = stage->Score(single);
  ASSERT_TRUE(alone.ok());
  EXPECT_EQ(std::memcmp(first->image(2), alone->image(0), n * 4), 0);
}

TEST(GaussianStageTest, MatchesClosedFormOnBaseStage) {
  std::unique_ptr<CascadeStage> stage = Make(Config("gaussian", 1, 16, 0));
  ASSERT_NE(stage, nullptr);
  ScoreRequest request = MakeTestRequest(1, 5, 16, 0, kStylePrompt);
  request.t = {20, 250, 500, 750, 980};
  absl::StatusOr<ImageBatch> residual = stage->Score(request);
  ASSERT_TRUE(residual.ok()) << residual.status();
  const std::vector<float> gold = Uniform(*ColourByName("gold"), 16);
  ExpectClosedForm(*residual, request, stage->info().schedule, 0.1, {5, gold});
}

TEST(GaussianStageTest, MatchesClosedFormOnUpperStageIgnoringLowerImage) {
  std::unique_ptr<CascadeStage> stage = Make(Config("gaussian", 2, 32, 16, {{"sigma", "0.3"}}));
  ASSERT_NE(stage, nullptr);
  ScoreRequest request = MakeTestRequest(2, 3, 32, 16, kLocalPrompt);
  request.t = {20, 600, 980};
  request.s = {980, 20, 500};
  absl::StatusOr<ImageBatch> residual = stage->Score(request);
  ASSERT_TRUE(residual.ok()) << residual.status();
  ExpectClosedForm(*residual, request, stage->info().schedule, 0.3, {3, Uniform(kYellow, 32)});
}

TEST(GaussianStageTest, ColourParamOverridesAndFallbackApplies) {
  std::unique_ptr<CascadeStage> fixed =
      Make(Config("gaussian", 1, 8, 0, {{"colour", "0.2,0.4,0.6"}}));
  ASSERT_NE(fixed, nullptr);
  const ScoreRequest request = MakeTestRequest(1, 1, 8, 0, kStylePrompt);
  absl::StatusOr<ImageBatch> residual = fixed->Score(request);
  ASSERT_TRUE(residual.ok());
  ExpectClosedForm(*residual, request, fixed->info().schedule, 0.1,
                   {Uniform(Vec3{0.2f, 0.4f, 0.6f}, 8)});

  std::unique_ptr<CascadeStage> plain = Make(Config("gaussian", 1, 8, 0));
  ASSERT_NE(plain, nullptr);
  const ScoreRequest colourless = MakeTestRequest(1, 1, 8, 0, "a 3d render of a cow");
  residual = plain->Score(colourless);
  ASSERT_TRUE(residual.ok());
  ExpectClosedForm(*residual, colourless, plain->info().schedule, 0.1,
                   {Uniform(Vec3{0.5f, 0.5f, 0.5f}, 8)});
}

// Averaged over many seeds the residual is a b (x - mu) / D per pixel. With sigma = 1, D = 1
// and the noise term is -abar eps, so the seed average has standard deviation abar / sqrt(N).
TEST(GaussianStageTest, MeanOverSeedsIsProportionalToDistanceFromTarget) {
  std::unique_ptr<CascadeStage> stage =
      Make(Config("gaussian", 1, 8, 0, {{"sigma", "1"}, {"colour", "0.25,0.5,0.75"}}));
  ASSERT_NE(stage, nullptr);
  constexpr int kViews = 64, kRounds = 8, kSeeds = kViews * kRounds;
  const int t = 300;
  ScoreRequest request = MakeTestRequest(1, kViews, 8, 0, kLocalPrompt);
  for (int b = 1; b < kViews; ++b)
    std::copy_n(request.images.image(0), 192, request.images.image(b));
  request.t.assign(kViews, t);
  std::vector<double> mean(192, 0.0);
  for (int round = 0; round < kRounds; ++round) {
    for (int b = 0; b < kViews; ++b) request.noise_seeds[b] = SplitMix64(round * kViews + b);
    absl::StatusOr<ImageBatch> residual = stage->Score(request);
    ASSERT_TRUE(residual.ok());
    for (size_t i = 0; i < residual->data.size(); ++i) mean[i % 192] += residual->data[i] / kSeeds;
  }
  const double abar = stage->info().schedule.alphas_cumprod[t];
  const double factor = std::sqrt(abar * (1 - abar));
  const double tolerance = 5 * abar / std::sqrt(double(kSeeds));
  const float target[3] = {0.25f, 0.5f, 0.75f};
  for (int i = 0; i < 192; ++i) {
    const double x = 2.0 * request.images.data[i] - 1, mu = 2.0 * target[i / 64] - 1;
    EXPECT_NEAR(mean[i], factor * (x - mu), tolerance) << "pixel " << i;
  }
}

TEST(GaussianStageTest, ResidualAtTargetIsPureNoise) {
  std::unique_ptr<CascadeStage> stage = Make(Config("gaussian", 1, 16, 0));
  ASSERT_NE(stage, nullptr);
  ScoreRequest request = MakeTestRequest(1, 8, 16, 0, kStylePrompt);
  const std::vector<float> gold = Uniform(*ColourByName("gold"), 16);
  for (int b = 0; b < 8; ++b) std::copy(gold.begin(), gold.end(), request.images.image(b));
  absl::StatusOr<ImageBatch> residual = stage->Score(request);
  ASSERT_TRUE(residual.ok());
  // Each residual is -abar sigma^2 eps / D: zero mean, so its average over all pixels is tiny.
  double sum = 0, sum_abs_mean_part = 0;
  for (int b = 0; b < 8; ++b) {
    const double abar = stage->info().schedule.alphas_cumprod[request.t[b]];
    const double scale = abar * 0.01 / (abar * 0.01 + 1 - abar);
    std::vector<float> eps(residual->image_size());
    FillNormal(request.noise_seeds[b], kNoiseT, eps.data(), eps.size());
    for (size_t i = 0; i < eps.size(); ++i) {
      sum += residual->image(b)[i];
      sum_abs_mean_part += std::abs(residual->image(b)[i] + scale * eps[i]);
    }
  }
  EXPECT_NEAR(sum / residual->data.size(), 0.0, 1e-3);
  EXPECT_LT(sum_abs_mean_part / residual->data.size(), 1e-6);
}

// A disk of gray 0.5 on white, one per view, with its own centre and radius.
struct Disk {
  double cx, cy, radius;
  bool Contains(int x, int y) const {
    return (x - cx) * (x - cx) + (y - cy) * (y - cy) <= radius * radius;
  }
};

std::vector<float> DiskImage(const Disk& disk, int res) {
  std::vector<float> image(3 * res * res, 1.f);
  for (int y = 0; y < res; ++y)
    for (int x = 0; x < res; ++x)
      if (disk.Contains(x, y))
        for (int c = 0; c < 3; ++c) image[(c * res + y) * res + x] = 0.5f;
  return image;
}

// The expected target: rows of the disk with y - ymin < fraction * height are `top`.
std::vector<float> DiskTarget(const Disk& disk, int res, double fraction, Vec3 top, Vec3 rest) {
  int ymin = res, ymax = -1;
  for (int y = 0; y < res; ++y)
    for (int x = 0; x < res; ++x)
      if (disk.Contains(x, y)) ymin = std::min(ymin, y), ymax = std::max(ymax, y);
  std::vector<float> target(3 * res * res, 1.f);
  for (int y = 0; y < res; ++y)
    for (int x = 0; x < res; ++x) {
      if (!disk.Contains(x, y)) continue;
      const Vec3 colour = y - ymin < fraction * (ymax - ymin + 1) ? top : rest;
      for (int c = 0; c < 3; ++c) target[(c * res + y) * res + x] = colour[c];
    }
  return target;
}

class RegionStageTest : public ::testing::Test {
 protected:
  static constexpr int kRes = 32;
  const std::vector<Disk> disks_ = {{15.5, 14, 9}, {10, 22, 6}, {20, 9, 4.5}};

  ScoreRequest DiskRequest(const std::string& prompt, int stage = 1) const {
    ScoreRequest request = MakeTestRequest(stage, int(disks_.size()), kRes, kRes / 2, prompt);
    for (size_t b = 0; b < disks_.size(); ++b) {
      const std::vector<float> image = DiskImage(disks_[b], kRes);
      std::copy(image.begin(), image.end(), request.images.image(int(b)));
    }
    return request;
  }

  std::vector<std::vector<float>> Targets(double fraction, Vec3 top, Vec3 rest) const {
    std::vector<std::vector<float>> targets;
    for (const Disk& disk : disks_) targets.push_back(DiskTarget(disk, kRes, fraction, top, rest));
    return targets;
  }
};

TEST_F(RegionStageTest, TopOfSilhouetteTakesTheEditColour) {
  std::unique_ptr<CascadeStage> stage = Make(Config("region", 1, kRes, 0));
  ASSERT_NE(stage, nullptr);
  const Vec3 gold = *ColourByName("gold");
  const Vec3 base{0.3f, 0.5f, 0.9f};
  const struct {
    const char* prompt;
    Vec3 top, rest;
  } cases[] = {
      {kLocalPrompt, kYellow, kGray},
      {kStylePrompt, gold, kGray},
      {kBackgroundPrompt, kYellow, base},
      // No colour after " with ": the region colour falls back to the highlight yellow.
      {"a 3d render of a gray cow with tiger stripe belt", kYellow, kGray},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.prompt);
    const ScoreRequest request = DiskRequest(c.prompt);
    absl::StatusOr<ImageBatch> residual = stage->Score(request);
    ASSERT_TRUE(residual.ok()) << residual.status();
    ExpectClosedForm(*residual, request, stage->info().schedule, 0.1, Targets(0.35, c.top, c.rest));
  }
}

TEST_F(RegionStageTest, ParamsSetFractionAndColours) {
  std::unique_ptr<CascadeStage> stage = Make(Config(
      "region", 2, kRes, kRes / 2,
      {{"fraction", "0.6"}, {"region_colour", "red"}, {"base_colour", "0,1,0"}, {"sigma", "0.2"}}));
  ASSERT_NE(stage, nullptr);
  const ScoreRequest request = DiskRequest("a 3d render of a cow with a tiger stripe belt", 2);
  absl::StatusOr<ImageBatch> residual = stage->Score(request);
  ASSERT_TRUE(residual.ok()) << residual.status();
  ExpectClosedForm(*residual, request, stage->info().schedule, 0.2,
                   Targets(0.6, *ColourByName("red"), Vec3{0, 1, 0}));
}

TEST_F(RegionStageTest, EmptyViewTargetsWhite) {
  std::unique_ptr<CascadeStage> stage = Make(Config("region", 1, kRes, 0));
  ASSERT_NE(stage, nullptr);
  const ScoreRequest request = MakeTestRequest(1, 1, kRes, 0, kLocalPrompt, 1.f);
  absl::StatusOr<ImageBatch> residual = stage->Score(request);
  ASSERT_TRUE(residual.ok());
  ExpectClosedForm(*residual, request, stage->info().schedule, 0.1, {Uniform(Vec3{1, 1, 1}, kRes)});
}

// A 20-row square with fraction 0.25: exactly its top 5 rows (6..10) are the region.
TEST_F(RegionStageTest, RegionRowsAreTheTopFractionOfTheRowExtent) {
  std::unique_ptr<CascadeStage> stage = Make(Config("region", 1, kRes, 0, {{"fraction", "0.25"}}));
  ASSERT_NE(stage, nullptr);
  ScoreRequest request = MakeTestRequest(1, 1, kRes, 0, kLocalPrompt, 1.f);
  std::vector<float> target = Uniform(Vec3{1, 1, 1}, kRes);
  for (int y = 6; y < 26; ++y) {
    for (int x = 3; x < 9; ++x) {
      const Vec3 colour = y <= 10 ? kYellow : kGray;
      for (int c = 0; c < 3; ++c) {
        request.images.data[(c * kRes + y) * kRes + x] = 0.2f;
        target[(c * kRes + y) * kRes + x] = colour[c];
      }
    }
  }
  absl::StatusOr<ImageBatch> residual = stage->Score(request);
  ASSERT_TRUE(residual.ok());
  ExpectClosedForm(*residual, request, stage->info().schedule, 0.1, {target});
}

// The render equal to its target is a fixed point: the target's own silhouette is the disk.
TEST_F(RegionStageTest, TargetRenderIsTheOptimum) {
  std::unique_ptr<CascadeStage> stage = Make(Config("region", 1, kRes, 0));
  ASSERT_NE(stage, nullptr);
  ScoreRequest request = DiskRequest(kLocalPrompt);
  const std::vector<std::vector<float>> targets = Targets(0.35, kYellow, kGray);
  for (size_t b = 0; b < targets.size(); ++b) {
    std::copy(targets[b].begin(), targets[b].end(), request.images.image(int(b)));
  }
  absl::StatusOr<ImageBatch> residual = stage->Score(request);
  ASSERT_TRUE(residual.ok());
  for (int b = 0; b < residual->batch; ++b) {
    const double abar = stage->info().schedule.alphas_cumprod[request.t[b]];
    const double scale = abar * 0.01 / (abar * 0.01 + 1 - abar);
    std::vector<float> eps(residual->image_size());
    FillNormal(request.noise_seeds[b], kNoiseT, eps.data(), eps.size());
    for (size_t i = 0; i < eps.size(); ++i) {
      ASSERT_NEAR(residual->image(b)[i], -scale * eps[i], 1e-5) << "view " << b << " index " << i;
    }
  }
}

}  // namespace
}  // namespace pb
