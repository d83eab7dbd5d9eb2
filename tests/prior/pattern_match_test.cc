// The three pattern scores of bench-edits against paintings whose pattern and pose are known.
#include "prior/pattern_match.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "common/rng.h"
#include "renderer/mesh.h"

namespace pb {
namespace {

constexpr double kPi = 3.141592653589793;

// `rotate`d about the part's centre by `degrees` about the unit `axis` (Rodrigues).
Vec3 Turn(Vec3 d, Vec3 axis, double degrees) {
  const float c = float(std::cos(degrees * kPi / 180)), s = float(std::sin(degrees * kPi / 180));
  return d * c + Cross(axis, d) * s + axis * (Dot(axis, d) * (1 - c));
}

struct Part {
  Mesh mesh;
  PartFrame frame;
};

Part BodyOf(uint64_t seed, const std::string& name) {
  Part p{NormalizedCreature(seed).value(), {}};
  p.frame = FindPart(p.mesh, name).value();
  return p;
}

// The part's faces, one sample at each centroid weighted by area, painted by `value`.
PaintedPart Paint(const Part& part, const std::function<double(Vec3)>& value) {
  PaintedPart out;
  for (int f = 0; f < part.mesh.num_faces(); ++f) {
    if (!InPart(part.frame, part.mesh.face_labels[f])) continue;
    const Tri& t = part.mesh.faces[f];
    const Vec3 a = part.mesh.positions[t[0]], b = part.mesh.positions[t[1]], c = part.mesh.positions[t[2]];
    const Vec3 centroid = (a + b + c) / 3.f;
    out.points.push_back(centroid);
    out.value.push_back(value(centroid));
    out.weight.push_back(0.5 * Length(Cross(b - a, c - a)));
  }
  return out;
}

// The pattern as the training renders paint it, turned by `degrees` about `axis` and shifted.
PaintedPart Patterned(const Part& part, Pattern pattern, Vec3 axis, double degrees, Vec3 phase) {
  return Paint(part, [&](Vec3 p) {
    return PatternValue(pattern, part.frame, part.frame.centre + Turn(p - part.frame.centre, axis, degrees), phase);
  });
}

// Blotches: a smooth random field, thresholded (what plain SDS paints at 16^2).
PaintedPart Blotches(const Part& part, Rng& rng) {
  std::vector<std::pair<Vec3, float>> waves;
  for (int i = 0; i < 6; ++i)
    waves.push_back({Normalize({float(rng.Uniform(-1, 1)), float(rng.Uniform(-1, 1)), float(rng.Uniform(-1, 1))}) *
                         float(2 * kPi / rng.Uniform(0.3, 0.6)),
                     float(rng.Uniform(0, 2 * kPi))});
  return Paint(part, [&](Vec3 p) {
    double v = 0;
    for (const auto& [k, phase] : waves) v += std::sin(Dot(k, p) + phase);
    return v > 0 ? 1.0 : 0.0;
  });
}

TEST(PatternMatch, TheTrainingPatternScoresOneInBothPoses) {
  const Part body = BodyOf(1000004, "body"), legs = BodyOf(1000004, "legs");
  for (const auto& [part, pattern] : {std::pair{&body, Pattern::kStriped}, std::pair{&legs, Pattern::kDotted},
                                      std::pair{&body, Pattern::kCheckered}}) {
    const PaintedPart painted = Patterned(*part, pattern, {0, 0, 1}, 0, {0, 0, 0});
    EXPECT_GT(TrainedPosePatternScore(pattern, part->frame, painted), 0.99) << int(pattern);
    EXPECT_GT(AnyPosePatternScore(pattern, part->frame, painted), 0.99) << int(pattern);
  }
}

TEST(PatternMatch, ATurnedPatternScoresOnlyInTheBestPose) {
  const Part body = BodyOf(1000004, "body");
  const Vec3 axis = Normalize({0.3f, 1.f, 0.5f});
  for (Pattern pattern : {Pattern::kStriped, Pattern::kDotted, Pattern::kCheckered}) {
    const PaintedPart painted = Patterned(body, pattern, axis, 37, {0.3f, 0.1f, 0.6f});
    const double trained = TrainedPosePatternScore(pattern, body.frame, painted);
    const double any = AnyPosePatternScore(pattern, body.frame, painted);
    EXPECT_LT(trained, 0.4) << int(pattern);
    EXPECT_GT(any, 0.85) << int(pattern);
  }
}

TEST(PatternMatch, PaintingsWithoutThePatternStayLow) {
  const Part body = BodyOf(1000004, "body");
  // Plain colour: nothing to correlate.
  const PaintedPart plain = Paint(body, [](Vec3) { return 1.0; });
  EXPECT_EQ(AnyPosePatternScore(Pattern::kStriped, body.frame, plain), 0);
  // Independent noise a point.
  Rng rng(3);
  const PaintedPart noise = Paint(body, [&](Vec3) { return rng.Uniform(); });
  EXPECT_LT(AnyPosePatternScore(Pattern::kStriped, body.frame, noise), 0.2);
  EXPECT_LT(AnyPosePatternScore(Pattern::kCheckered, body.frame, noise), 0.2);
  const PaintedPart blotches = Blotches(body, rng);
  for (Pattern pattern : {Pattern::kStriped, Pattern::kDotted, Pattern::kCheckered})
    EXPECT_LT(AnyPosePatternScore(pattern, body.frame, blotches), 0.35) << int(pattern);
  // Another pattern than the prompted one.
  const PaintedPart dots = Patterned(body, Pattern::kDotted, {0, 0, 1}, 0, {0, 0, 0});
  EXPECT_LT(AnyPosePatternScore(Pattern::kStriped, body.frame, dots), 0.5);
}

TEST(PatternMatch, ATurnedPatternUnderNoiseIsStillFound) {
  // Half pattern, half noise, on a smaller part (the head), turned 60 degrees.
  const Part head = BodyOf(1000002, "head");
  Rng rng(5);
  for (Pattern pattern : {Pattern::kStriped, Pattern::kCheckered}) {
    const PaintedPart painted = Paint(head, [&](Vec3 p) {
      const Vec3 q = head.frame.centre + Turn(p - head.frame.centre, {1, 0, 0}, 60);
      return 0.5 * PatternValue(pattern, head.frame, q, {0.2f, 0.4f, 0.7f}) + 0.5 * rng.Uniform();
    });
    const double trained = TrainedPosePatternScore(pattern, head.frame, painted);
    const double any = AnyPosePatternScore(pattern, head.frame, painted);
    EXPECT_GT(any, 0.6) << int(pattern);
    EXPECT_GT(any, trained + 0.3) << int(pattern);
  }
}

// The pattern at another period: scale k reads PatternValue at k times the offset, so the
// painted period is 1/k of the trained one.
PaintedPart Scaled(const Part& part, Pattern pattern, double k, Vec3 phase) {
  return Paint(part, [&](Vec3 p) {
    return PatternValue(pattern, part.frame, part.frame.centre + (p - part.frame.centre) * float(k), phase);
  });
}

TEST(PatternMatch, APatternAFifthTooFineScoresOnlyAtTheBestPeriod) {
  const Part body = BodyOf(1000004, "body");
  for (Pattern pattern : {Pattern::kStriped, Pattern::kDotted, Pattern::kCheckered}) {
    SCOPED_TRACE(int(pattern));
    const PaintedPart trained_size = Patterned(body, pattern, {0, 0, 1}, 0, {0, 0, 0});
    EXPECT_GT(AnyScalePatternScore(pattern, body.frame, trained_size), 0.99);
    EXPECT_NEAR(AnyScalePatternFit(pattern, body.frame, trained_size).period, 1, 0.01);
    for (double k : {1.25, 0.8}) {
      const PaintedPart painted = Scaled(body, pattern, k, {0.3f, 0.1f, 0.6f});
      const double trained = TrainedPosePatternScore(pattern, body.frame, painted);
      const ScaleFit fit = AnyScalePatternFit(pattern, body.frame, painted);
      EXPECT_LT(trained, 0.35) << k;
      EXPECT_GT(fit.score, 0.8) << k;
      EXPECT_GE(fit.score, trained);
      EXPECT_EQ(fit.score, AnyScalePatternScore(pattern, body.frame, painted));
      // It says which period it found: 1/k of the trained one, within half the coarse step (the
      // checker's refinement runs on the coarse phase grid, so it settles to about 1%).
      EXPECT_NEAR(fit.period, 1 / k, 0.02 / k) << k;
    }
    // Outside the searched range (1/2 to 2) it is not found.
    EXPECT_LT(AnyScalePatternScore(pattern, body.frame, Scaled(body, pattern, 2.5, {0, 0, 0})), 0.5);
  }
  // The controls of the any-pose score hold here too: noise and another pattern stay low.
  Rng rng(3);
  const PaintedPart noise = Paint(body, [&](Vec3) { return rng.Uniform(); });
  EXPECT_LT(AnyScalePatternScore(Pattern::kStriped, body.frame, noise), 0.2);
  const PaintedPart blotches = Blotches(body, rng);
  for (Pattern pattern : {Pattern::kStriped, Pattern::kDotted, Pattern::kCheckered})
    EXPECT_LT(AnyScalePatternScore(pattern, body.frame, blotches), 0.35) << int(pattern);
  EXPECT_EQ(AnyScalePatternScore(Pattern::kStriped, body.frame, Paint(body, [](Vec3) { return 1.0; })), 0);
  const PaintedPart dots = Patterned(body, Pattern::kDotted, {0, 0, 1}, 0, {0, 0, 0});
  EXPECT_LT(AnyScalePatternScore(Pattern::kStriped, body.frame, dots), 0.5);
}

// The period is the pattern's, not the blotches' it is painted over: half pattern, half blotches
// (which alone land at the coarse end), at the trained period and at 1.25 times it.
TEST(PatternMatch, APatternOverBlotchesIsFoundAtItsOwnPeriod) {
  const Part body = BodyOf(1000004, "body");
  Rng rng(3);
  const PaintedPart blotches = Blotches(body, rng);
  for (Pattern pattern : {Pattern::kStriped, Pattern::kDotted, Pattern::kCheckered})
    for (double k : {1.0, 0.8}) {
      SCOPED_TRACE(testing::Message() << int(pattern) << " at " << 1 / k);
      PaintedPart mix = Scaled(body, pattern, k, {0.3f, 0.1f, 0.6f});
      for (size_t i = 0; i < mix.value.size(); ++i) mix.value[i] = 0.5 * mix.value[i] + 0.5 * blotches.value[i];
      const ScaleFit fit = AnyScalePatternFit(pattern, body.frame, mix);
      EXPECT_GT(fit.score, 0.6);
      EXPECT_NEAR(fit.period, 1 / k, 0.03 / k);
    }
}

}  // namespace
}  // namespace pb
