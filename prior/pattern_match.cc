#include "prior/pattern_match.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "common/rng.h"

namespace pb {
namespace {

// A rotation about the part's centre (the 3x3 part of a Mat4).
using Rotation = Mat4;

const Rotation kIdentity;

// `radians` about the x, y or z axis.
Rotation AboutAxis(int axis, double radians) {
  const double h = radians / 2;
  return QuaternionRotation(axis == 0 ? std::sin(h) : 0, axis == 1 ? std::sin(h) : 0, axis == 2 ? std::sin(h) : 0,
                            std::cos(h));
}

// Uniform over rotations (Shoemake's subgroup algorithm), from a fixed seed: the same poses for
// every edit, so scores are comparable.
std::vector<Rotation> PoseDraws(int n) {
  std::vector<Rotation> out;
  Rng rng(0x9A77E2);
  constexpr double kTwoPi = 6.283185307179586;
  for (int i = 0; i < n; ++i) {
    const double u1 = rng.Uniform(), u2 = rng.Uniform(), u3 = rng.Uniform();
    const double a = std::sqrt(1 - u1), b = std::sqrt(u1);
    out.push_back(QuaternionRotation(a * std::sin(kTwoPi * u2), a * std::cos(kTwoPi * u2), b * std::sin(kTwoPi * u3),
                                     b * std::cos(kTwoPi * u3)));
  }
  return out;
}

// Phases per axis: stripes use x only.
std::vector<Vec3> Phases(Pattern pattern, int per_axis) {
  std::vector<Vec3> phases;
  const float step = 1.f / float(per_axis);
  if (pattern == Pattern::kStriped) {
    for (int i = 0; i < per_axis; ++i) phases.push_back({i * step, 0, 0});
  } else {
    for (int i = 0; i < per_axis; ++i)
      for (int j = 0; j < per_axis; ++j)
        for (int k = 0; k < per_axis; ++k) phases.push_back({i * step, j * step, k * step});
  }
  return phases;
}

// The phases the trained-pose score searches: 16 along the stripes' axis, 6^3 for the lattices.
std::vector<Vec3> TrainedPoseGrid(Pattern pattern) { return Phases(pattern, pattern == Pattern::kStriped ? 16 : 6); }

// The painted values centred once; a pattern (0/1 a point) then correlates in one pass.
class Correlator {
 public:
  Correlator(const PartFrame& part, const PaintedPart& painted) : part_(part) {
    double sw = 0, ma = 0;
    for (size_t i = 0; i < painted.points.size(); ++i) sw += painted.weight[i], ma += painted.weight[i] * painted.value[i];
    if (sw > 0) ma /= sw;
    for (size_t i = 0; i < painted.points.size(); ++i) {
      if (painted.weight[i] <= 0) continue;
      d_.push_back(painted.points[i] - part.centre);
      w_.push_back(painted.weight[i]);
      wa_.push_back(painted.weight[i] * (painted.value[i] - ma));
      caa_ += painted.weight[i] * (painted.value[i] - ma) * (painted.value[i] - ma);
    }
    sw_ = sw;
  }

  // 0 where either side is constant.
  // `scale` stretches the offsets: the pattern's period, read on the painting, is 1 / scale.
  double operator()(Pattern pattern, const Rotation& r, Vec3 phase, float scale = 1) const {
    double swf = 0, swaf = 0;
    for (size_t i = 0; i < d_.size(); ++i) {
      const float f = PatternValue(pattern, part_, part_.centre + r.TransformDir(d_[i]) * scale, phase);
      swf += w_[i] * f;
      swaf += wa_[i] * f;
    }
    // With f in {0, 1}, sum w (f - mean f)^2 = swf (1 - swf / sw); sum w (a - mean a) f needs no
    // mean of f, as sum w (a - mean a) = 0.
    const double cff = swf * (1 - swf / sw_);
    if (caa_ < 1e-9 * sw_ || cff < 1e-9 * sw_) return 0;
    return swaf / std::sqrt(caa_ * cff);
  }

  double BestPhase(Pattern pattern, const Rotation& r, const std::vector<Vec3>& phases, float scale = 1) const {
    double best = -1;
    for (const Vec3& phase : phases) best = std::max(best, (*this)(pattern, r, phase, scale));
    return best;
  }

  bool empty() const { return d_.empty() || sw_ <= 0; }
  // Each point's offset from the part's centre, and w (a - mean a).
  const std::vector<Vec3>& offsets() const { return d_; }
  const std::vector<double>& centred() const { return wa_; }

 private:
  const PartFrame& part_;
  std::vector<Vec3> d_;
  std::vector<double> w_, wa_;
  double caa_ = 0, sw_ = 0;
};

// The pattern's fundamental wavevectors in its own frame (where PatternValue reads q = R d):
// the painting's power there says how well a pose fits, whatever the phase, and varies smoothly
// with the pose, so a local search can climb it.
std::vector<Vec3> Fundamentals(Pattern pattern, const PartFrame& part) {
  constexpr float kTwoPi = 6.2831853f;
  switch (pattern) {
    case Pattern::kStriped:
      return {part.axis * (kTwoPi / kStripePeriod)};
    case Pattern::kDotted: {
      const float k = kTwoPi / kDotSpacing;
      return {{k, 0, 0}, {0, k, 0}, {0, 0, k}};
    }
    case Pattern::kCheckered: {  // a product of square waves of period 2 cells along each axis
      const float k = kTwoPi / (2 * kCheckerCell);
      return {{k, k, k}, {k, k, -k}, {k, -k, k}, {-k, k, k}};
    }
    case Pattern::kSolid:
      break;
  }
  return {};
}

class PoseFit {
 public:
  PoseFit(const Correlator& painted, Pattern pattern, const PartFrame& part)
      : painted_(painted), waves_(Fundamentals(pattern, part)) {}
  // Sum over the wavevectors of |sum_i w_i (a_i - mean) exp(i k . R d_i)|^2.
  double operator()(const Rotation& r) const {
    double power = 0;
    for (const Vec3& k : waves_) {
      const Vec3 kw = r.InverseRotateDir(k);  // k . (R d) = (R^T k) . d
      double re = 0, im = 0;
      for (size_t i = 0; i < painted_.offsets().size(); ++i) {
        const double x = Dot(kw, painted_.offsets()[i]);
        re += painted_.centred()[i] * std::cos(x), im += painted_.centred()[i] * std::sin(x);
      }
      power += re * re + im * im;
    }
    return power;
  }

 private:
  const Correlator& painted_;
  std::vector<Vec3> waves_;
};

constexpr int kPoseDraws = 512;
constexpr double kScaleStep = 1.04, kMaxScale = 2.0;
constexpr int kSearchStarts = 6;
constexpr int kFinalists = 3;

}  // namespace

double TrainedPosePatternScore(Pattern pattern, const PartFrame& part, const PaintedPart& painted) {
  if (pattern == Pattern::kSolid) return 0;
  const Correlator correlate(part, painted);
  if (correlate.empty()) return 0;
  return correlate.BestPhase(pattern, kIdentity, TrainedPoseGrid(pattern));
}

double AnyPosePatternScore(Pattern pattern, const PartFrame& part, const PaintedPart& painted) {
  if (pattern == Pattern::kSolid) return 0;
  const Correlator correlate(part, painted);
  if (correlate.empty()) return 0;
  // Poses by their fit at the fundamentals: the trained one and the draws, the best few climbed
  // locally; then the pattern itself, at every phase of a fine grid, in the best of those.
  const PoseFit fit(correlate, pattern, part);
  std::vector<Rotation> poses = PoseDraws(kPoseDraws);
  poses.insert(poses.begin(), kIdentity);
  std::vector<std::pair<double, Rotation>> scored;
  for (const Rotation& r : poses) scored.push_back({fit(r), r});
  std::partial_sort(scored.begin(), scored.begin() + kSearchStarts, scored.end(),
                    [](const auto& a, const auto& b) { return a.first > b.first; });
  scored.resize(kSearchStarts);
  constexpr double kDegree = 3.141592653589793 / 180;
  for (auto& [score, pose] : scored)
    for (double step : {8.0, 4.0, 2.0, 1.0})
      for (bool moved = true; moved;) {
        moved = false;
        for (int axis = 0; axis < 3; ++axis)
          for (double sign : {-1.0, 1.0}) {
            const Rotation next = pose * AboutAxis(axis, sign * step * kDegree);
            const double v = fit(next);
            if (v > score * (1 + 1e-9)) score = v, pose = next, moved = true;
          }
      }
  std::sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  const std::vector<Vec3> phases = Phases(pattern, pattern == Pattern::kStriped ? 32 : 10);
  // The trained pose on its own grid too, so this never scores below TrainedPosePatternScore.
  double best = correlate.BestPhase(pattern, kIdentity, TrainedPoseGrid(pattern));
  for (int i = 0; i < kFinalists; ++i) best = std::max(best, correlate.BestPhase(pattern, scored[i].second, phases));
  return best;
}

ScaleFit AnyScalePatternFit(Pattern pattern, const PartFrame& part, const PaintedPart& painted) {
  if (pattern == Pattern::kSolid) return {};
  const Correlator correlate(part, painted);
  if (correlate.empty()) return {};
  // Geometric steps of 4% from 1/kMaxScale to kMaxScale times the period (1 is one of them),
  // then the best few climbed in finer steps: a lattice decorrelates within a step's error.
  const std::vector<Vec3> phases = TrainedPoseGrid(pattern);
  const double trained = correlate.BestPhase(pattern, kIdentity, phases);
  std::vector<std::pair<double, double>> scored = {{trained, 0.0}};  // (score, log scale)
  const double step = std::log(kScaleStep);
  for (int k = 1; k * step <= std::log(kMaxScale) + 1e-9; ++k)
    for (double ls : {k * step, -k * step}) scored.push_back({correlate.BestPhase(pattern, kIdentity, phases, float(std::exp(ls))), ls});
  std::partial_sort(scored.begin(), scored.begin() + kFinalists, scored.end(), std::greater<>());
  // The climbed scales at the any-pose score's finer phase grid: the coarse one misses a
  // lattice's phase by up to a twelfth of a cell per axis.
  const std::vector<Vec3> fine = Phases(pattern, pattern == Pattern::kStriped ? 32 : 10);
  ScaleFit best{trained, 1};
  for (int i = 0; i < kFinalists; ++i) {
    auto [score, ls] = scored[i];
    for (double h : {step / 2, step / 4, step / 8})
      for (double next : {ls - h, ls + h})
        if (std::abs(next) <= std::log(kMaxScale) + 1e-9) {
          const double v = correlate.BestPhase(pattern, kIdentity, phases, float(std::exp(next)));
          if (v > score) score = v, ls = next;
        }
    const double v = correlate.BestPhase(pattern, kIdentity, fine, float(std::exp(ls)));
    if (v > best.score) best = {v, std::exp(-ls)};  // scale k reads a period 1/k on the painting
  }
  return best;
}

double AnyScalePatternScore(Pattern pattern, const PartFrame& part, const PaintedPart& painted) {
  return AnyScalePatternFit(pattern, part, painted).score;
}

}  // namespace pb
