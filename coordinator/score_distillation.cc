#include "coordinator/score_distillation.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/rng.h"

namespace pb {

DistillationSettings DistillationSettings::At(int step, int total_steps) const {
  DistillationSettings d = *this;
  if (anneal_after < 1 && double(step) >= anneal_after * total_steps)
    d.t_max = std::max(t_min, std::min(t_max, anneal_t_max));
  return d;
}

TimestepDraw DrawTimesteps(const DistillationSettings& settings, uint64_t seed, int step, int stage, int branch,
                           int views) {
  // A stream of its own per (step, stage, branch), so ablations that skip a branch or a stage
  // leave every other draw unchanged.
  Rng rng(NoiseKey(seed, step, stage, 0x7100u + branch));
  TimestepDraw d;
  for (int v = 0; v < views; ++v) {
    d.t.push_back(rng.UniformInt(settings.t_min, settings.t_max));
    d.s.push_back(rng.UniformInt(settings.s_min, settings.s_max));
    d.noise_seeds.push_back(NoiseKey(seed, step, stage, uint64_t(branch) * 65536 + v));
  }
  return d;
}

absl::StatusOr<StageGradient> ImageGradient(const ImageBatch& residual, const std::vector<int>& t,
                                            const NoiseSchedule& schedule, double lambda,
                                            const DistillationSettings& settings) {
  if (residual.batch <= 0 || int(t.size()) != residual.batch)
    return absl::InvalidArgumentError(
        absl::StrCat("residual batch ", residual.batch, " does not match ", t.size(), " timesteps"));
  if (residual.data.size() != size_t(residual.batch) * residual.image_size())
    return absl::InvalidArgumentError("residual: data size does not match its shape");
  if (!std::isfinite(lambda) || lambda < 0) return absl::InvalidArgumentError("lambda must be finite and >= 0");
  StageGradient out;
  out.gradient = ImageBatch(residual.batch, residual.channels, residual.height, residual.width);
  const double inv_b = 1.0 / residual.batch;
  double sq = 0;
  for (int b = 0; b < residual.batch; ++b) {
    if (t[b] < 0 || t[b] >= schedule.num_timesteps())
      return absl::InvalidArgumentError(absl::StrCat("t[", b, "] = ", t[b], " is outside the schedule"));
    const double w =
        settings.weighting == TimestepWeighting::kUniform ? 1.0 : schedule.Weight(t[b]);
    const float* r = residual.image(b);
    float* g = out.gradient.image(b);
    for (size_t i = 0; i < residual.image_size(); ++i) {
      double v = w * r[i];
      if (!std::isfinite(v)) {
        if (!settings.nan_to_num) return absl::InvalidArgumentError("residual contains NaN or infinity");
        v = 0;  // torch.nan_to_num maps +-inf to the float range; zero is the safe choice for a gradient
      }
      if (settings.grad_clip > 0) v = std::clamp(v, -settings.grad_clip, settings.grad_clip);
      sq += v * v;
      // x = 2 img - 1, so d/d img = 2 d/dx.
      g[i] = float(2.0 * lambda * v * inv_b);
    }
  }
  out.loss = lambda * 0.5 * sq * inv_b;
  return out;
}

}  // namespace pb
