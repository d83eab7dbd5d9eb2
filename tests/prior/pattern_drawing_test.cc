// eval-prior's drawing score: stage-2 samples of the committed prior over held-out patterned renders.
#include "prior/pattern_drawing.h"

#include <algorithm>
#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "prior/prior_dataset.h"
#include "scorer/tiny_prior.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

DrawingEvalOptions Small() {
  DrawingEvalOptions o;
  o.renders_per_pattern = 3;
  o.samples = 2;
  o.sampling.steps = 8;
  o.sampling.threads = 1;
  return o;
}

TEST(PatternDrawing, TheTrueRenderScoresItsPatternAndTheGivenImageFarLess) {
  const std::vector<PatternDrawing> r = EvaluatePatternDrawing(DefaultTinyPriorFolder(), Small()).value();
  ASSERT_EQ(r.size(), 3u);
  const char* names[] = {"striped", "dotted", "checkered"};
  for (size_t i = 0; i < r.size(); ++i) {
    SCOPED_TRACE(names[i]);
    EXPECT_EQ(r[i].pattern, names[i]);
    EXPECT_EQ(r[i].renders, 3);
    // The score reads each pixel's own surface point: a misaligned pixel, point or colour
    // mapping would not give the true render its pattern back.
    EXPECT_GT(r[i].truth, 0.75);
    // The 16x16 image is about a pixel a period: upsampled it has lost most of the pattern.
    EXPECT_LT(r[i].given, r[i].truth - 0.3);
    for (double v : {r[i].drawn, r[i].unworded}) EXPECT_TRUE(v >= -1 && v <= 1) << v;
    // The best pose includes the trained one, so it never scores less.
    EXPECT_GE(r[i].given_any_pose, r[i].given - 1e-9);
    EXPECT_GE(r[i].drawn_any_pose, r[i].drawn - 1e-9);
    EXPECT_LE(r[i].drawn_any_pose, 1 + 1e-9);
    // So does the best period; the period found lies in the searched range.
    EXPECT_GE(r[i].drawn_any_scale, r[i].drawn - 1e-9);
    EXPECT_LE(r[i].drawn_any_scale, 1 + 1e-9);
    for (double period : {r[i].drawn_period, r[i].given_period}) {
      EXPECT_GE(period, 0.5 - 1e-6);
      EXPECT_LE(period, 2 + 1e-6);
    }
    // Every render is nearer or farther, and the two halves make up the whole geometric mean.
    EXPECT_EQ(r[i].near_renders + r[i].far_renders, r[i].renders);
    double log_sum = 0;
    for (const auto& [n, period] : {std::pair{r[i].near_renders, r[i].drawn_period_near},
                                    std::pair{r[i].far_renders, r[i].drawn_period_far}}) {
      EXPECT_EQ(period == 0, n == 0) << "no renders there, no period";
      if (n) log_sum += n * std::log(period);
    }
    EXPECT_NEAR(std::exp(log_sum / r[i].renders), r[i].drawn_period, 1e-9);
    double renders = 0, drawn = 0, given = 0;
    for (const auto& [n, d, g] : r[i].by_part) renders += n, drawn += d, given += g;
    EXPECT_EQ(renders, 3);
    EXPECT_NEAR(drawn / 3, r[i].drawn, 1e-9);
    EXPECT_NEAR(given / 3, r[i].given, 1e-9);
  }
  // The views' distances (1 to 1.5) reach both halves: the split reads each camera's own radius.
  int near = 0, far = 0;
  for (const PatternDrawing& d : r) near += d.near_renders, far += d.far_renders;
  EXPECT_GT(near, 0);
  EXPECT_GT(far, 0);
  // The same options draw the same samples.
  const std::vector<PatternDrawing> again = EvaluatePatternDrawing(DefaultTinyPriorFolder(), Small()).value();
  for (size_t i = 0; i < r.size(); ++i) EXPECT_EQ(again[i].drawn, r[i].drawn);
  const std::string md = PatternDrawingTable(r);
  EXPECT_THAT(md, HasSubstr("| pattern | renders | true render | given image, upsampled | drawn |"));
  EXPECT_THAT(md, HasSubstr("| given, any pose | drawn, any pose | drawn, any scale | its period (× trained) | given image's period | "
                            "its period, nearer / farther views (renders) |"));
  EXPECT_THAT(md, HasSubstr("| striped | 3 |"));
}

TEST(PatternDrawing, StageTwoSamplesFollowTheirLowResolutionImage) {
  // One held-out creature with a red body and with a blue one, both asked for as red without
  // guidance (guided, the prompt's colour wins): over the body, the blue one's samples stay
  // bluer, so the given image reaches the samples.
  const uint64_t seed = 3'600'000;
  const Mesh mesh = NormalizedCreature(seed).value();
  const Camera camera = SampleCameras(CameraSampling{}, 7, 1)[0];
  PaintSpec red, blue;
  red.part = blue.part = "body";
  red.colour = "red";
  blue.colour = "blue";
  const Image red64 = RenderPainted(mesh, seed, camera, red, 64).value();
  const Image blue64 = RenderPainted(mesh, seed, camera, blue, 64).value();
  ImageBatch low = BoxDownsampled(red64, 4, 2);
  std::copy_n(BoxDownsampled(blue64, 4, 1).image(0), low.image_size(), low.image(1));
  PriorSampleOptions o;
  o.steps = 8;
  o.threads = 1;
  o.augment_level = 20;
  o.guidance_scale = 0;
  const ImageBatch high = SampleTinyStage2(DefaultTinyPriorFolder(), Caption(red), low, o).value();
  ASSERT_EQ(high.batch, 2);
  ASSERT_EQ(high.width, 64);
  // Blue minus red over the pixels where the two renders differ (the body).
  auto blueness = [&](int b) {
    double s = 0;
    int n = 0;
    for (int p = 0; p < 64 * 64; ++p)
      if (std::abs(red64.at(p % 64, p / 64, 0) - blue64.at(p % 64, p / 64, 0)) > 0.5f)
        s += high.image(b)[2 * 4096 + p] - high.image(b)[p], ++n;
    EXPECT_GT(n, 50) << "the body shows";
    return s / std::max(1, n);
  };
  EXPECT_GT(blueness(1), blueness(0) + 0.5);
}

TEST(PatternDrawing, RefusesWhatItCannotRun) {
  ImageBatch wrong(1, 3, 32, 32);
  EXPECT_THAT(std::string(SampleTinyStage2(DefaultTinyPriorFolder(), "a", wrong, {}).status().message()),
              HasSubstr("low-resolution images must be 3x16x16 (stage 1's), got 3x32x32"));
  DrawingEvalOptions none = Small();
  none.renders_per_pattern = 0;
  EXPECT_FALSE(EvaluatePatternDrawing(DefaultTinyPriorFolder(), none).ok());
  EXPECT_FALSE(EvaluatePatternDrawing("/nonexistent/prior", Small()).ok());
}

}  // namespace
}  // namespace pb
