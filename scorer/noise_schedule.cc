#include "scorer/noise_schedule.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace pb {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Largest timestep count MakeSchedule accepts; DeepFloyd IF uses 1000.
constexpr int kMaxTimesteps = 100000;

// Cumulative product of (1 - beta_t), accumulated in double.
std::vector<double> CumprodOfAlphas(const std::vector<double>& betas) {
  std::vector<double> cumprod(betas.size());
  double product = 1.0;
  for (size_t i = 0; i < betas.size(); ++i) {
    product *= 1.0 - betas[i];
    cumprod[i] = product;
  }
  return cumprod;
}

// alpha_bar of squaredcos_cap_v2 at normalized time u in [0, 1].
double CosineAlphaBar(double u) {
  const double c = std::cos((u + 0.008) / 1.008 * kPi / 2);
  return c * c;
}

}  // namespace

double NoiseSchedule::SqrtAlpha(int t) const { return std::sqrt(alphas_cumprod[t]); }

double NoiseSchedule::SqrtSigma(int t) const { return std::sqrt(1.0 - alphas_cumprod[t]); }

NoiseSchedule CosineSchedule(int num_timesteps) {
  std::vector<double> betas(std::max(num_timesteps, 0));
  for (int i = 0; i < num_timesteps; ++i) {
    const double ratio =
        CosineAlphaBar(double(i + 1) / num_timesteps) / CosineAlphaBar(double(i) / num_timesteps);
    betas[i] = std::min(1.0 - ratio, 0.999);
  }
  return NoiseSchedule{"cosine", CumprodOfAlphas(betas)};
}

NoiseSchedule LinearSchedule(int num_timesteps, double beta_start, double beta_end) {
  std::vector<double> betas(std::max(num_timesteps, 0));
  for (int i = 0; i < num_timesteps; ++i) {
    // linspace: both ends included; a single step takes beta_start.
    const double u = num_timesteps > 1 ? double(i) / (num_timesteps - 1) : 0.0;
    betas[i] = beta_start + (beta_end - beta_start) * u;
  }
  return NoiseSchedule{"linear", CumprodOfAlphas(betas)};
}

absl::StatusOr<NoiseSchedule> MakeSchedule(const std::string& name, int num_timesteps) {
  if (num_timesteps < 1 || num_timesteps > kMaxTimesteps) {
    return absl::InvalidArgumentError(absl::StrCat("schedule: num_timesteps must be in [1, ",
                                                   kMaxTimesteps, "], got ", num_timesteps));
  }
  if (name == "cosine" || name == "squaredcos_cap_v2") return CosineSchedule(num_timesteps);
  if (name == "linear") return LinearSchedule(num_timesteps);
  return absl::InvalidArgumentError(absl::StrCat("schedule: unknown noise schedule '", name,
                                                 "' (valid: cosine, squaredcos_cap_v2, linear)"));
}

void AddNoise(const NoiseSchedule& schedule, int t, const float* x, const float* eps, float* z,
              size_t n) {
  const double a = schedule.SqrtAlpha(t);
  const double b = schedule.SqrtSigma(t);
  for (size_t i = 0; i < n; ++i) z[i] = float(a * x[i] + b * eps[i]);
}

}  // namespace pb
