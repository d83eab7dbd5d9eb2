/** @file score_distillation.h
 *  @brief SDS (stage 1) and CSD (stage > 1) as the coordinator applies them: timestep and noise
 *  draws per (seed, step, stage, branch, view), and residual -> weighted image gradient. */
#pragma once

#include <cstdint>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "scorer/noise_schedule.h"

namespace pb {

/// lambda_i(step) = start + (end - start) * step / total_steps (the authors ramp lambda_2 0 -> 0.8).
struct LambdaRamp {
  double start = 1, end = 1;
  double At(int step, int total_steps) const {
    return total_steps > 0 ? start + (end - start) * double(step) / total_steps : start;
  }
};

enum class TimestepWeighting { kOneMinusAlphaBar, kUniform };

struct DistillationSettings {
  int t_min = 20, t_max = 980;  // inclusive, of T = 1000
  int s_min = 20, s_max = 980;
  TimestepWeighting weighting = TimestepWeighting::kOneMinusAlphaBar;
  bool nan_to_num = true;
  double grad_clip = 0;  // clamp w(t) * residual to +-grad_clip; 0 = off (the authors' default)
  /// The authors' anneal_t: from step anneal_after * steps on, t's upper bound is at most
  /// anneal_t_max (their [20, 500] after half the run). 1 = never (their default).
  double anneal_after = 1;
  int anneal_t_max = 500;
  /// The settings in force at `step` of `total_steps` (t_max lowered once annealing is on).
  DistillationSettings At(int step, int total_steps) const;
};

/// Per-view timesteps of one (step, stage, branch): t and s uniform integers in their ranges.
struct TimestepDraw {
  std::vector<int> t, s;
  std::vector<uint64_t> noise_seeds;
};
TimestepDraw DrawTimesteps(const DistillationSettings& settings, uint64_t seed, int step, int stage, int branch,
                           int views);

struct StageGradient {
  ImageBatch gradient;  // d loss / d image, for the [0,1] render (chain rule through x = 2 img - 1)
  double loss = 0;      // lambda * 0.5 * sum(g^2) / B with g = w(t) * residual: the authors' surrogate
};

/// g = w(t) (eps_pred - eps), nan_to_num, optional clip; d loss / d x = lambda * g / B.
absl::StatusOr<StageGradient> ImageGradient(const ImageBatch& residual, const std::vector<int>& t,
                                            const NoiseSchedule& schedule, double lambda,
                                            const DistillationSettings& settings);

}  // namespace pb
