// The prior's training renders and ground truth: captions are the edit's prompts, parts and
// patterns are where they should be, held-out prompts never appear.
#include "prior/prior_dataset.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <set>

#include "common/rng.h"
#include "coordinator/prompts.h"
#include "renderer/rasterizer.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

TEST(PriorCaptions, AreTheEditBranchPrompts) {
  PromptSpec spec;
  spec.object = "creature";
  spec.edit = "tail";
  spec.style = "blue striped";
  const BranchPrompts prompts = BuildPrompts(spec).value();
  EXPECT_EQ(Caption({Look::kTexture, "tail", "blue", Pattern::kStriped}), prompts.texture);
  EXPECT_EQ(Caption({Look::kLocalization, "tail", "blue", Pattern::kStriped}), prompts.localization);
  EXPECT_EQ(Caption({Look::kBackground, "tail", "blue", Pattern::kStriped}), prompts.background);
  EXPECT_EQ(Caption({Look::kTexture, "legs", "red", Pattern::kSolid}),
            "a 3d render of a gray creature with red legs");
}

TEST(PriorCaptions, StyleParsesBackAndNamesUnknownWords) {
  std::string colour;
  Pattern pattern;
  ASSERT_TRUE(ParseStyle("orange dotted", &colour, &pattern).ok());
  EXPECT_EQ(colour, "orange");
  EXPECT_EQ(pattern, Pattern::kDotted);
  ASSERT_TRUE(ParseStyle("green", &colour, &pattern).ok());
  EXPECT_EQ(pattern, Pattern::kSolid);
  EXPECT_THAT(std::string(ParseStyle("yellow", &colour, &pattern).message()), HasSubstr("unknown colour \"yellow\""));
  EXPECT_THAT(std::string(ParseStyle("red wavy", &colour, &pattern).message()), HasSubstr("unknown pattern \"wavy\""));
  EXPECT_FALSE(ParseStyle("", &colour, &pattern).ok());
  EXPECT_FALSE(ParseStyle("red striped body", &colour, &pattern).ok());
}

TEST(PriorParts, LegsAreFourLabelsAndTheTailAxisFollowsTheTail) {
  const Mesh mesh = NormalizedCreature(3).value();
  const PartFrame legs = FindPart(mesh, "legs").value();
  EXPECT_EQ(legs.labels.size(), 4u);
  const PartFrame leg = FindPart(mesh, "leg_front_left").value();
  EXPECT_EQ(leg.labels.size(), 1u);
  // A leg stands along +y.
  EXPECT_GT(std::fabs(leg.axis.y), 0.95f);
  // The tail leaves the body backwards (-z) and up: its axis has no x and the largest
  // component positive (the fixed sign).
  const PartFrame tail = FindPart(mesh, "tail").value();
  EXPECT_LT(std::fabs(tail.axis.x), 0.05f);
  EXPECT_GT(std::max(std::fabs(tail.axis.y), std::fabs(tail.axis.z)), 0.5f);
  const PartFrame body = FindPart(mesh, "body").value();
  EXPECT_GT(std::fabs(body.axis.z), 0.9f);
  EXPECT_THAT(std::string(FindPart(mesh, "wing").status().message()), HasSubstr("no part \"wing\""));
}

TEST(PriorPatterns, StripesHaveTheirPeriodAlongTheAxis) {
  PartFrame part;
  part.axis = {0, 0, 1};
  int changes = 0;
  float last = PatternValue(Pattern::kStriped, part, {0, 0, 0.001f});
  for (int i = 1; i <= 1200; ++i) {
    const float v = PatternValue(Pattern::kStriped, part, {0.3f, -0.2f, 0.001f + i * 0.001f});
    changes += v != last;
    last = v;
  }
  // 1.2 units / 0.12 period = 10 periods = 20 edges; nothing changes across the axis.
  EXPECT_EQ(changes, 20);
  EXPECT_EQ(PatternValue(Pattern::kStriped, part, {0, 0, 0.03f}), PatternValue(Pattern::kStriped, part, {0.5f, 0.7f, 0.03f}));
  // Half a period of phase swaps colour and white.
  EXPECT_NE(PatternValue(Pattern::kStriped, part, {0, 0, 0.03f}),
            PatternValue(Pattern::kStriped, part, {0, 0, 0.03f}, {0.5f, 0, 0}));
}

TEST(PriorPatterns, DottedIsSevenTenthsColourAndCheckerHalf) {
  PartFrame part;
  Rng rng(5);
  double dots = 0, checker = 0;
  const int n = 200000;
  const double h = 8 * kDotSpacing;  // whole lattice cells, so the fraction is exact in expectation
  for (int i = 0; i < n; ++i) {
    const Vec3 p{float(rng.Uniform(-h, h)), float(rng.Uniform(-h, h)), float(rng.Uniform(-h, h))};
    dots += PatternValue(Pattern::kDotted, part, p);
    checker += PatternValue(Pattern::kCheckered, part, p);
  }
  // The colour is all but the white spheres: 1 - 4/3 pi r^3 / spacing^3 of the volume (0.70).
  const double expected = 1 - 4.0 / 3.0 * M_PI * std::pow(kDotRadius / kDotSpacing, 3);
  EXPECT_NEAR(dots / n, expected, 0.005);
  EXPECT_NEAR(checker / n, 0.5, 0.01);
  EXPECT_EQ(PatternValue(Pattern::kSolid, part, {0.1f, 0.2f, 0.3f}), 1.f);
}

TEST(PriorRenders, PaintOnlyThePartInTheTextureLook) {
  const Mesh mesh = NormalizedCreature(11).value();
  const Camera camera = OrbitCamera(1.3f, 20, 200);  // from behind: the tail faces the camera
  const RasterBuffers rb = Rasterize(mesh, camera, 64, 64);
  const PartFrame tail = FindPart(mesh, "tail").value();
  const Image img = RenderPainted(mesh, 11, camera, {Look::kTexture, "body", "red", Pattern::kSolid}, 64).value();
  int body = 0, other = 0;
  for (int i = 0; i < 64 * 64; ++i) {
    const float r = img.data[i * 3], g = img.data[i * 3 + 1], b = img.data[i * 3 + 2];
    if (rb.face[i] < 0) {
      EXPECT_EQ(r + g + b, 3.f) << "background must stay white";
      continue;
    }
    if (mesh.face_labels[rb.face[i]] == 0) {
      ++body;
      EXPECT_NEAR(r, 0.9f, 1e-6);
      EXPECT_NEAR(g, 0.1f, 1e-6);
    } else {
      ++other;
      EXPECT_NEAR(r, 0.71f, 1e-6);  // unlit gray
      EXPECT_NEAR(b, 0.71f, 1e-6);
    }
  }
  EXPECT_GT(body, 100);
  EXPECT_GT(other, 10);
}

TEST(PriorRenders, LitLocalizationAndBaseColouredBackgroundLooks) {
  const Mesh mesh = NormalizedCreature(4).value();
  const Camera camera = OrbitCamera(1.3f, 30, 90);
  const RasterBuffers rb = Rasterize(mesh, camera, 64, 64);
  const Image loc = RenderPainted(mesh, 4, camera, {Look::kLocalization, "head", "", Pattern::kSolid}, 64).value();
  const Image bg = RenderPainted(mesh, 4, camera, {Look::kBackground, "head", "", Pattern::kSolid}, 64).value();
  std::set<float> gray_levels;
  const Vec3 base = CreatureBaseColour(4, 0);
  for (int i = 0; i < 64 * 64; ++i) {
    if (rb.face[i] < 0) continue;
    const int label = mesh.face_labels[rb.face[i]];
    if (label == 1) {
      EXPECT_EQ(loc.data[i * 3 + 2], 0.f);  // yellow has no blue, lit or not
      EXPECT_NEAR(bg.data[i * 3 + 1], 1.f, 1e-6);
    } else {
      gray_levels.insert(loc.data[i * 3]);
      if (label == 0) {
        EXPECT_NEAR(bg.data[i * 3], base.x, 1e-6);
      }
    }
  }
  EXPECT_GT(gray_levels.size(), 20u) << "the localization look is shaded";
}

TEST(PriorBaseColours, AreNeverYellowAndVaryWithTheSeed) {
  std::set<int> hues;
  for (uint64_t s = 0; s < 300; ++s) {
    const Vec3 c = CreatureBaseColour(s, 0);
    // Yellow: red and green both well above blue and close to each other.
    const bool yellowish = c.x > c.z + 0.15f && c.y > c.z + 0.15f && std::fabs(c.x - c.y) < 0.12f;
    EXPECT_FALSE(yellowish) << "seed " << s << ": " << c.x << "," << c.y << "," << c.z;
    hues.insert(int(c.x * 4) * 16 + int(c.y * 4) * 4 + int(c.z * 4));
  }
  EXPECT_GT(hues.size(), 10u);
}

TEST(PriorDataset, KeepsHeldOutCaptionsOutAndIsDeterministic) {
  PriorDatasetOptions o;
  o.examples = 400;
  o.resolution = 16;
  o.mesh_seeds = 5;
  o.seed = 3;
  o.held_out_captions = {"a 3d render of a gray creature with red tail",
                         "a 3d render of a gray creature with blue striped body"};
  const PriorDataset a = MakePriorDataset(o).value();
  ASSERT_EQ(a.size(), 400);
  std::set<std::string> captions(a.captions.begin(), a.captions.end());
  for (const std::string& h : o.held_out_captions) EXPECT_EQ(captions.count(h), 0u) << h;
  EXPECT_TRUE(captions.count("a 3d render of a gray creature with yellow tail"));
  EXPECT_TRUE(captions.count("a 3d render of a creature with yellow legs"));
  EXPECT_GT(captions.size(), 60u);
  o.threads = 1;
  const PriorDataset b = MakePriorDataset(o).value();
  EXPECT_EQ(a.captions, b.captions);
  EXPECT_EQ(a.pixels, b.pixels);
  o.seed = 4;
  EXPECT_NE(MakePriorDataset(o).value().captions, a.captions);
  o.mesh_seeds = int(kHeldOutMeshSeedBase) + 1;
  EXPECT_FALSE(MakePriorDataset(o).ok());
}

}  // namespace
}  // namespace pb
