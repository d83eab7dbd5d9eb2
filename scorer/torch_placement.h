/** @file torch_placement.h
 *  @brief What the learned backends (`torchscript`, `tiny`) share about LibTorch: where a stage
 *  runs (params `device` and `dtype`, refused at stage creation when this build cannot honour
 *  them) and how a super-resolution stage is given its low-resolution image (the z_s order).
 *  Internal to the scorer's torch libraries. */
#pragma once

#include <c10/core/Device.h>
#include <c10/core/ScalarType.h>
#include <torch/types.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/status.h"
#include "scorer/cascade_stage.h"

namespace pb {

/// Where a learned stage's modules and tensors live.
struct TorchPlacement {
  c10::Device device = c10::Device(c10::kCPU);
  c10::ScalarType dtype = c10::kFloat;  // of the weights and the UNet's inputs
  std::string Describe() const;         // "device=cpu dtype=fp32"
};

/// True when this process's LibTorch was built with CUDA (Debian's libtorch is not).
bool LibTorchHasCuda();

/// params `device` (cpu | cuda:N; default cpu) and `dtype` (fp32 | fp16; default fp32 on the
/// CPU, `cuda_default` on a GPU). Refused with FAILED_PRECONDITION: cuda:N on a LibTorch without
/// CUDA (the message says how to get the CUDA image) or without device N, and fp16 on the CPU
/// (CPU LibTorch 1.13 has no float16 convolution, GroupNorm or matmul kernels).
/// `backend` names the stage type in messages.
absl::StatusOr<TorchPlacement> ReadTorchPlacement(const std::map<std::string, std::string>& params,
                                                  const std::string& backend,
                                                  c10::ScalarType cuda_default);

/// How stage 2's low-resolution image x_low = 2 lower - 1 becomes z_s at resolution R.
enum class ZsOrder {
  /// DeepFloyd IF's (diffusers' IF super-resolution pipeline, and the authors' CSD): upsample
  /// x_low to R (bilinear, align_corners=True), then add fresh noise of R x R at s:
  /// z_s = sqrt(abar_s) up(x_low) + sqrt(1 - abar_s) eps_s, eps_s = FillNormal(seed, kNoiseS, 3 R R).
  kUpsampleThenNoise,
  /// The tiny prior's (what it was trained with): noise at the low resolution,
  /// eps_s = FillNormal(seed, kNoiseS, 3 r r), then upsample (bilinear, align_corners=False).
  kNoiseThenUpsample,
};

/// "upsample_then_noise" or "noise_then_upsample"; anything else is an error naming both.
absl::StatusOr<ZsOrder> ParseZsOrder(const std::string& text);
const char* ZsOrderName(ZsOrder order);

/// z_s [n, 3, R, R] (float32, CPU) for the views of `requests` in order, as `order` says; R is
/// info.resolution, the low images info.lower_resolution. s and seeds are the requests' own.
torch::Tensor MakeZs(const StageInfo& info, ZsOrder order,
                     const std::vector<const ScoreRequest*>& requests);

/// The same as floats, for tests: z_s of one request, [B,3,R,R] row-major.
std::vector<float> ZsOfRequest(const StageInfo& info, ZsOrder order, const ScoreRequest& request);

}  // namespace pb
