// SDS (stage 1) and CSD (stage 2) image gradients against their closed forms for the `gaussian`
// mock, whose ideal denoiser is known exactly.
#include "coordinator/score_distillation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "common/rng.h"
#include "scorer/cascade_stage.h"

namespace pb {
namespace {

constexpr float kSigma = 0.1f;
const float kTarget[3] = {0.2f, 0.4f, 0.9f};  // the "colour" param below

std::unique_ptr<CascadeStage> Gaussian(int stage) {
  StageConfig c;
  c.type = "gaussian";
  c.stage = stage;
  c.resolution = stage == 1 ? 8 : 16;
  c.lower_resolution = stage == 1 ? 0 : 8;
  c.params = {{"colour", "0.2,0.4,0.9"}, {"sigma", "0.1"}};
  auto s = CreateStage(c);
  EXPECT_TRUE(s.ok()) << s.status();
  return std::move(s).value();
}

ImageBatch RandomImages(int b, int r, uint64_t seed) {
  ImageBatch img(b, 3, r, r);
  Rng rng(seed);
  for (float& v : img.data) v = float(rng.Uniform());
  return img;
}

// d loss / d image expected from the paper's equations, computed here from scratch:
// x = 2 img - 1, z = sqrt(ab) x + sqrt(1-ab) eps, eps_hat = sqrt(1-ab) (z - sqrt(ab) mu) / D,
// D = ab sigma^2 + 1 - ab, grad_x = lambda w(t) (eps_hat - eps) / B, grad_img = 2 grad_x.
std::vector<double> ClosedForm(const ImageBatch& img, const std::vector<int>& t, const std::vector<uint64_t>& seeds,
                               const NoiseSchedule& sched, double lambda, bool uniform_weight) {
  std::vector<double> out(img.data.size());
  std::vector<float> eps(img.image_size());
  for (int b = 0; b < img.batch; ++b) {
    FillNormal(seeds[b], kNoiseT, eps.data(), eps.size());
    const double ab = sched.alphas_cumprod[t[b]];
    const double D = ab * kSigma * kSigma + 1 - ab;
    const double w = uniform_weight ? 1.0 : 1 - ab;
    const size_t plane = size_t(img.height) * img.width;
    for (size_t i = 0; i < img.image_size(); ++i) {
      const double mu = 2.0 * kTarget[i / plane] - 1;
      const double x = 2.0 * img.image(b)[i] - 1;
      const double z = std::sqrt(ab) * x + std::sqrt(1 - ab) * eps[i];
      const double eps_hat = std::sqrt(1 - ab) * (z - std::sqrt(ab) * mu) / D;
      out[b * img.image_size() + i] = 2 * lambda * w * (eps_hat - eps[i]) / img.batch;
    }
  }
  return out;
}

struct Case {
  int stage;
  double lambda;
  bool uniform;
};

class ClosedFormTest : public ::testing::TestWithParam<Case> {};

TEST_P(ClosedFormTest, GradientEqualsClosedForm) {
  const Case c = GetParam();
  auto stage = Gaussian(c.stage);
  DistillationSettings settings;
  settings.weighting = c.uniform ? TimestepWeighting::kUniform : TimestepWeighting::kOneMinusAlphaBar;
  const TimestepDraw draw = DrawTimesteps(settings, 11, 5, c.stage, 1, 3);
  ScoreRequest req;
  req.stage = c.stage;
  req.images = RandomImages(3, stage->info().resolution, 1);
  if (c.stage > 1) {
    req.lower_images = RandomImages(3, 8, 2);
    req.s = draw.s;
  }
  req.t = draw.t;
  req.prompt = "a 3d render of a gray cow with blue necklace";
  req.noise_seeds = draw.noise_seeds;
  auto residual = stage->Score(req);
  ASSERT_TRUE(residual.ok()) << residual.status();
  auto g = ImageGradient(*residual, req.t, stage->info().schedule, c.lambda, settings);
  ASSERT_TRUE(g.ok()) << g.status();
  const std::vector<double> want = ClosedForm(req.images, req.t, req.noise_seeds, stage->info().schedule, c.lambda,
                                              c.uniform);
  double sq = 0;
  for (size_t i = 0; i < want.size(); ++i) {
    ASSERT_NEAR(g->gradient.data[i], want[i], 1e-5 * (1 + std::abs(want[i]))) << "element " << i;
    const double gi = want[i] * req.images.batch / (2 * c.lambda);  // back to w (eps_hat - eps)
    sq += gi * gi;
  }
  // The reported loss is the authors' surrogate lambda * 0.5 * sum(g^2) / B.
  EXPECT_NEAR(g->loss, c.lambda * 0.5 * sq / req.images.batch, 1e-4 * g->loss);
}

INSTANTIATE_TEST_SUITE_P(StagesLambdasWeights, ClosedFormTest,
                         ::testing::Values(Case{1, 1.0, false}, Case{1, 0.3, false}, Case{1, 1.0, true},
                                           Case{2, 1.0, false}, Case{2, 0.8, false}, Case{2, 0.5, true}));

TEST(ScoreDistillation, GradientPointsTowardsTheTargetOnAverage) {
  // Averaged over noise, SDS on the ideal denoiser is a pull towards mu: sign(grad) = sign(x - mu).
  auto stage = Gaussian(1);
  ScoreRequest req;
  req.images = ImageBatch(1, 3, 8, 8, 0.7f);
  req.prompt = "x";
  double mean[3] = {0, 0, 0};
  for (int trial = 0; trial < 200; ++trial) {
    req.t = {500};
    req.noise_seeds = {uint64_t(trial)};
    auto r = stage->Score(req);
    ASSERT_TRUE(r.ok());
    auto g = ImageGradient(*r, req.t, stage->info().schedule, 1.0, {});
    for (int c = 0; c < 3; ++c)
      for (int i = 0; i < 64; ++i) mean[c] += g->gradient.data[c * 64 + i] / (200.0 * 64);
  }
  for (int c = 0; c < 3; ++c) EXPECT_EQ(mean[c] > 0, 0.7f > kTarget[c]) << "channel " << c;
}

TEST(ScoreDistillation, NanToNumAndClipping) {
  NoiseSchedule sched = CosineSchedule();
  ImageBatch r(1, 3, 2, 2, 100.f);
  r.data[0] = std::nanf("");
  r.data[1] = INFINITY;
  DistillationSettings s;
  s.grad_clip = 0.5;
  auto g = ImageGradient(r, {500}, sched, 1.0, s);
  ASSERT_TRUE(g.ok());
  EXPECT_EQ(g->gradient.data[0], 0.f);
  EXPECT_EQ(g->gradient.data[1], 0.f);
  EXPECT_FLOAT_EQ(g->gradient.data[2], 2 * 0.5f);  // clipped w*r, times 2 for x = 2 img - 1
  s.nan_to_num = false;
  EXPECT_EQ(ImageGradient(r, {500}, sched, 1.0, s).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(ImageGradient(r, {1000}, sched, 1.0, {}).ok());              // t out of range
  EXPECT_FALSE(ImageGradient(r, {500, 500}, sched, 1.0, {}).ok());          // batch mismatch
  EXPECT_FALSE(ImageGradient(r, {500}, sched, -1.0, {}).ok());              // negative lambda
  EXPECT_FALSE(ImageGradient(r, {500}, sched, std::nan(""), {}).ok());      // NaN lambda
}

TEST(ScoreDistillation, TimestepsAreUniformInRangeAndReproducible) {
  DistillationSettings s;
  std::set<int> seen;
  for (int step = 0; step < 400; ++step) {
    const TimestepDraw a = DrawTimesteps(s, 3, step, 2, 0, 4), b = DrawTimesteps(s, 3, step, 2, 0, 4);
    EXPECT_EQ(a.t, b.t);
    EXPECT_EQ(a.noise_seeds, b.noise_seeds);
    for (int v = 0; v < 4; ++v) {
      EXPECT_GE(a.t[v], 20);
      EXPECT_LE(a.t[v], 980);
      EXPECT_GE(a.s[v], 20);
      EXPECT_LE(a.s[v], 980);
      seen.insert(a.t[v]);
    }
  }
  EXPECT_GT(seen.size(), 700u);  // 1600 draws over 961 values cover most of them
  EXPECT_NE(DrawTimesteps(s, 3, 0, 1, 0, 4).noise_seeds, DrawTimesteps(s, 3, 0, 1, 1, 4).noise_seeds);
}

TEST(ScoreDistillation, LambdaRampIsLinear) {
  const LambdaRamp ramp{0.0, 0.8};
  EXPECT_DOUBLE_EQ(ramp.At(0, 5000), 0.0);
  EXPECT_DOUBLE_EQ(ramp.At(2500, 5000), 0.4);
  EXPECT_NEAR(ramp.At(4999, 5000), 0.8 * 4999 / 5000, 1e-12);
}

}  // namespace
}  // namespace pb
