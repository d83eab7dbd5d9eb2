// Cascade sampling (DDIM) of the tiny prior.
#include "prior/prior_sampler.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <optional>

#include "absl/strings/str_cat.h"
#include "scorer/tiny_prior.h"
#include "scorer/tiny_unet.h"

namespace pb {

namespace {

ImageBatch ToBatch(const torch::Tensor& x) {
  const torch::Tensor img = ((x + 1) / 2).contiguous();
  ImageBatch b(int(img.size(0)), 3, int(img.size(2)), int(img.size(3)));
  std::copy_n(img.data_ptr<float>(), b.data.size(), b.data.data());
  return b;
}

// Both stages through DDIM; stage 1 is skipped when `given_low` ([count,3,r1,r1] in [0,1]) is set.
absl::StatusOr<std::vector<ImageBatch>> SampleCascade(const std::string& folder, const std::string& prompt, int count,
                                                      const PriorSampleOptions& o, const ImageBatch* given_low) {
  if (count < 1 || count > 256) return absl::InvalidArgumentError("sample count must be in [1, 256]");
  if (o.steps < 1 || o.steps > 1000) return absl::InvalidArgumentError("sample steps must be in [1, 1000]");
  ASSIGN_OR_RETURN(const TinyPriorConfig prior, ReadTinyPriorConfig(folder));
  if (o.augment_level < 0 || o.augment_level >= prior.augment_max)
    return absl::InvalidArgumentError(
        absl::StrCat("augment level must be in [0, ", prior.augment_max, "), the range stage 2 was trained on"));
  const int r1 = prior.stages[0].resolution, r2 = prior.stages[1].resolution;
  if (given_low && (given_low->channels != 3 || given_low->height != r1 || given_low->width != r1))
    return absl::InvalidArgumentError(absl::StrCat("low-resolution images must be 3x", r1, "x", r1, " (stage 1's), got ",
                                                   given_low->channels, "x", given_low->height, "x", given_low->width));
  if (o.threads > 0) at::set_num_threads(o.threads);
  std::optional<TinyStageNet> base;
  if (!given_low) {
    ASSIGN_OR_RETURN(base, LoadTinyStage(folder, prior, 1));
  }
  ASSIGN_OR_RETURN(TinyStageNet sr, LoadTinyStage(folder, prior, 2));
  c10::InferenceMode inference;
  torch::manual_seed(o.seed);
  const double g = o.guidance_scale >= 0 ? o.guidance_scale : prior.guidance_scale;
  const torch::Tensor abar = AlphasCumprod(prior).to(torch::kFloat);
  const std::vector<int64_t> ids = TokenizePrompt(prior, prompt);
  const torch::Tensor cond = torch::tensor(ids, torch::kInt64).unsqueeze(0).expand({count, -1});
  const torch::Tensor uncond = torch::zeros_like(cond);
  const torch::Tensor tokens = torch::cat({cond, uncond});

  // DDIM (eta = 0) with classifier-free guidance and x0 clipped to [-1, 1].
  auto ddim = [&](TinyStageNet& net, int res, const torch::Tensor& z_s, int s) {
    torch::Tensor z = torch::randn({count, 3, res, res});
    const int T = prior.num_timesteps;
    for (int i = 0; i < o.steps; ++i) {
      const int t = int((T - 1) * int64_t(o.steps - i) / o.steps);
      const int t_prev = int((T - 1) * int64_t(o.steps - i - 1) / o.steps);
      const float a = abar[t].item<float>(), a_prev = i + 1 < o.steps ? abar[t_prev].item<float>() : 1.f;
      const torch::Tensor tt = torch::full({2 * count}, t, torch::kInt64);
      torch::Tensor eps2 = z_s.defined()
                               ? net(torch::cat({z, z}), tt, tokens, torch::cat({z_s, z_s}),
                                     torch::full({2 * count}, s, torch::kInt64))
                               : net(torch::cat({z, z}), tt, tokens);
      const auto halves = eps2.chunk(2, 0);
      // The authors' eps_c + g (eps_c - eps_u), in the form of tiny_stage.cc.
      const torch::Tensor eps = halves[1] + (g + 1) * (halves[0] - halves[1]);
      const torch::Tensor x0 = ((z - std::sqrt(1 - a) * eps) / std::sqrt(a)).clamp(-1, 1);
      const torch::Tensor eps_x0 = (z - std::sqrt(a) * x0) / std::sqrt(1 - a);
      z = std::sqrt(a_prev) * x0 + std::sqrt(1 - a_prev) * eps_x0;
    }
    return z.clamp(-1, 1);
  };
  const torch::Tensor low =
      given_low ? torch::from_blob(const_cast<float*>(given_low->data.data()), {count, 3, r1, r1}) * 2 - 1
                : ddim(*base, r1, {}, 0);
  const float as = abar[o.augment_level].item<float>();
  // prior.json's z_s_order; in IF's the net's own upsampling of the 64^2 z_s changes nothing.
  const torch::Tensor base_image = prior.z_s_order == "upsample_then_noise"
                                       ? torch::upsample_bilinear2d(low, {r2, r2}, /*align_corners=*/true)
                                       : low;
  const torch::Tensor z_s = std::sqrt(as) * base_image + std::sqrt(1 - as) * torch::randn_like(base_image);
  const torch::Tensor high = ddim(sr, r2, z_s, o.augment_level);
  return std::vector<ImageBatch>{ToBatch(low), ToBatch(high)};
}

}  // namespace

absl::StatusOr<std::vector<ImageBatch>> SampleTinyPrior(const std::string& folder, const std::string& prompt,
                                                        int count, const PriorSampleOptions& options) {
  return SampleCascade(folder, prompt, count, options, nullptr);
}

absl::StatusOr<ImageBatch> SampleTinyStage2(const std::string& folder, const std::string& prompt,
                                            const ImageBatch& low, const PriorSampleOptions& options) {
  ASSIGN_OR_RETURN(std::vector<ImageBatch> images, SampleCascade(folder, prompt, low.batch, options, &low));
  return std::move(images[1]);
}

}  // namespace pb
