/** @file noise_schedule.h
 *  @brief DDPM noise schedules (cosine `squaredcos_cap_v2` as DeepFloyd IF, and linear). */
#pragma once

#include <string>
#include <vector>

#include "common/status.h"

namespace pb {

struct NoiseSchedule {
  std::string name;                    // "cosine" or "linear"
  std::vector<double> alphas_cumprod;  // abar_t for t = 0 .. T-1

  int num_timesteps() const { return int(alphas_cumprod.size()); }
  /// The authors' SDS/CSD weight w(t) = 1 - abar_t.
  double Weight(int t) const { return 1.0 - alphas_cumprod[t]; }
  double SqrtAlpha(int t) const;   // sqrt(abar_t)
  double SqrtSigma(int t) const;   // sqrt(1 - abar_t)
};

/// diffusers' squaredcos_cap_v2: betas from alpha_bar(t) = cos^2((t + 0.008)/1.008 * pi/2), max 0.999.
NoiseSchedule CosineSchedule(int num_timesteps = 1000);
/// Linear betas in [beta_start, beta_end] (DDPM defaults).
NoiseSchedule LinearSchedule(int num_timesteps = 1000, double beta_start = 1e-4, double beta_end = 0.02);
absl::StatusOr<NoiseSchedule> MakeSchedule(const std::string& name, int num_timesteps = 1000);

/// z = sqrt(abar_t) x + sqrt(1 - abar_t) eps, elementwise over n values.
void AddNoise(const NoiseSchedule& schedule, int t, const float* x, const float* eps, float* z, size_t n);

}  // namespace pb
