#include "tests/scorer/scorer_test_util.h"

#include <cmath>

#include "common/rng.h"

namespace pb {
namespace {

void FillPattern(ImageBatch& images, float fill) {
  for (size_t i = 0; i < images.data.size(); ++i) {
    images.data[i] = fill >= 0.f ? fill : 0.5f + 0.45f * float(std::sin(0.37 * double(i)));
  }
}

}  // namespace

ScoreRequest MakeTestRequest(int stage, int batch, int resolution, int lower_resolution,
                             const std::string& prompt, float fill) {
  ScoreRequest request;
  request.stage = stage;
  request.images = ImageBatch(batch, 3, resolution, resolution);
  FillPattern(request.images, fill);
  if (stage > 1) {
    request.lower_images = ImageBatch(batch, 3, lower_resolution, lower_resolution);
    FillPattern(request.lower_images, fill);
  }
  request.prompt = prompt;
  for (int b = 0; b < batch; ++b) {
    request.t.push_back(500 + 7 * b);
    if (stage > 1) request.s.push_back(300 + 5 * b);
    request.noise_seeds.push_back(1000 + b);
  }
  return request;
}

std::vector<double> ClosedFormResidual(const NoiseSchedule& schedule, int t, double sigma,
                                       const float* image, const float* target, uint64_t seed,
                                       size_t n) {
  std::vector<float> eps(n);
  FillNormal(seed, kNoiseT, eps.data(), n);
  const double abar = schedule.alphas_cumprod[t];
  const double ab = std::sqrt(abar * (1.0 - abar));
  const double d = abar * sigma * sigma + 1.0 - abar;
  std::vector<double> residual(n);
  for (size_t i = 0; i < n; ++i) {
    const double x = 2.0 * image[i] - 1.0, mu = 2.0 * target[i] - 1.0;
    residual[i] = (ab * (x - mu) - abar * sigma * sigma * eps[i]) / d;
  }
  return residual;
}

}  // namespace pb
