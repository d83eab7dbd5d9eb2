// Fixtures shared by the scorer tests: requests and an independent reference residual.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "scorer/cascade_stage.h"

namespace pb {

/// A valid request for `batch` views: images filled by a smooth pattern in [0,1] (or `fill`
/// when it is >= 0), t = 500 + 7b, s = 300 + 5b, seeds 1000 + b.
ScoreRequest MakeTestRequest(int stage, int batch, int resolution, int lower_resolution,
                             const std::string& prompt, float fill = -1.f);

/// The ideal Gaussian denoiser's residual from its simplified closed form,
/// (a b (x - mu) - abar sigma^2 eps) / (abar sigma^2 + 1 - abar), x = 2 image - 1,
/// mu = 2 target - 1, eps redrawn from (seed, kNoiseT); n values, CHW.
std::vector<double> ClosedFormResidual(const NoiseSchedule& schedule, int t, double sigma,
                                       const float* image, const float* target, uint64_t seed,
                                       size_t n);

}  // namespace pb
