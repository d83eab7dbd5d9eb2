#include "scorer/torch_placement.h"

#include <ATen/Context.h>
#include <ATen/detail/CUDAHooksInterface.h>
#include <torch/torch.h>

#include <algorithm>
#include <exception>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/rng.h"

namespace pb {
namespace {

constexpr char kNoCudaHelp[] =
    "this paintbrush is linked against a LibTorch built without CUDA (Debian's libtorch is "
    "CPU-only), so it cannot place a model on a GPU. Build the CUDA scorer image instead: "
    "`docker build --target runtime-cuda -t paintbrush:0.1.0-cuda .`, which compiles the scorer "
    "against PyTorch's own CUDA LibTorch (docs/kubernetes.md, \"The GPU image\"); or run with "
    "device=cpu";

std::string DtypeName(c10::ScalarType dtype) { return dtype == c10::kHalf ? "fp16" : "fp32"; }

}  // namespace

std::string TorchPlacement::Describe() const {
  return absl::StrCat("device=", device.str(), " dtype=", DtypeName(dtype));
}

bool LibTorchHasCuda() {
  // Without the ATen_cuda library the hooks are the default interface, whose versionCUDART throws.
  try {
    return at::detail::getCUDAHooks().versionCUDART() > 0;
  } catch (const std::exception&) {
    return false;
  }
}

absl::StatusOr<TorchPlacement> ReadTorchPlacement(const std::map<std::string, std::string>& params,
                                                  const std::string& backend,
                                                  c10::ScalarType cuda_default) {
  TorchPlacement placement;
  std::string device_text = "cpu";
  if (const auto it = params.find("device"); it != params.end()) device_text = it->second;
  if (device_text != "cpu") {
    int index = -1;
    const bool cuda = device_text.rfind("cuda:", 0) == 0 &&
                      absl::SimpleAtoi(device_text.substr(5), &index) && index >= 0 &&
                      index < 64 && device_text.substr(5) == std::to_string(index);
    if (!cuda) {
      return absl::InvalidArgumentError(absl::StrCat(
          "params.device: expected cpu or cuda:N (N a GPU index, e.g. cuda:0), got '",
          device_text, "' for stage type '", backend, "'"));
    }
    if (!LibTorchHasCuda()) {
      return absl::FailedPreconditionError(
          absl::StrCat("params.device=", device_text, ": ", kNoCudaHelp));
    }
    const int count = int(torch::cuda::device_count());
    if (index >= count) {
      return absl::FailedPreconditionError(absl::StrCat(
          "params.device=", device_text, ": this LibTorch has CUDA but sees ", count,
          " GPU(s) (check the pod's nvidia.com/gpu limit and NVIDIA_VISIBLE_DEVICES)"));
    }
    placement.device = c10::Device(c10::kCUDA, c10::DeviceIndex(index));
  }
  placement.dtype = placement.device.is_cuda() ? cuda_default : c10::kFloat;
  if (const auto it = params.find("dtype"); it != params.end()) {
    if (it->second == "fp32") {
      placement.dtype = c10::kFloat;
    } else if (it->second == "fp16") {
      placement.dtype = c10::kHalf;
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("params.dtype: expected fp32 or fp16, got '", it->second, "'"));
    }
  }
  if (placement.dtype == c10::kHalf && !placement.device.is_cuda()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "params.dtype=fp16 needs device=cuda:N: CPU LibTorch 1.13 has no float16 kernels for "
        "convolution, GroupNorm or matmul (\"slow_conv2d_cpu\" not implemented for 'Half'); on "
        "the CPU stage type '",
        backend, "' runs in fp32 (float16 weights are widened on load), the default"));
  }
  return placement;
}

absl::StatusOr<ZsOrder> ParseZsOrder(const std::string& text) {
  if (text == "upsample_then_noise") return ZsOrder::kUpsampleThenNoise;
  if (text == "noise_then_upsample") return ZsOrder::kNoiseThenUpsample;
  return absl::InvalidArgumentError(absl::StrCat(
      "z_s_order must be \"upsample_then_noise\" (DeepFloyd IF's) or \"noise_then_upsample\", got '",
      text, "'"));
}

const char* ZsOrderName(ZsOrder order) {
  return order == ZsOrder::kUpsampleThenNoise ? "upsample_then_noise" : "noise_then_upsample";
}

torch::Tensor MakeZs(const StageInfo& info, ZsOrder order,
                     const std::vector<const ScoreRequest*>& requests) {
  c10::InferenceMode inference;
  const int64_t res = info.resolution, low = info.lower_resolution;
  const size_t plane = size_t(3 * res * res), low_plane = size_t(3 * low * low);
  int64_t n = 0;
  for (const ScoreRequest* request : requests) n += request->images.batch;
  if (order == ZsOrder::kNoiseThenUpsample) {
    torch::Tensor z_s = torch::empty({n, 3, low, low}, torch::kFloat);
    std::vector<float> x(low_plane), eps(low_plane);
    int64_t v = 0;
    for (const ScoreRequest* request : requests) {
      for (int b = 0; b < request->images.batch; ++b, ++v) {
        NoiseView(info.schedule, request->lower_images.image(b), request->s[b],
                  request->noise_seeds[b], kNoiseS, low_plane, x.data(), eps.data(),
                  z_s.data_ptr<float>() + v * low_plane);
      }
    }
    return at::upsample_bilinear2d(z_s, {res, res}, /*align_corners=*/false);
  }
  // x_low = 2 lower - 1, upsampled first (diffusers' F.interpolate(..., "bilinear",
  // align_corners=True)), then noised at R x R with noise drawn at R x R.
  torch::Tensor x_low = torch::empty({n, 3, low, low}, torch::kFloat);
  int64_t v = 0;
  float* x = x_low.data_ptr<float>();
  for (const ScoreRequest* request : requests) {
    for (int b = 0; b < request->images.batch; ++b, ++v) {
      const float* image = request->lower_images.image(b);
      for (size_t i = 0; i < low_plane; ++i) x[v * low_plane + i] = 2.f * image[i] - 1.f;
    }
  }
  const torch::Tensor up =
      at::upsample_bilinear2d(x_low, {res, res}, /*align_corners=*/true).contiguous();
  torch::Tensor z_s = torch::empty({n, 3, res, res}, torch::kFloat);
  std::vector<float> eps(plane);
  v = 0;
  for (const ScoreRequest* request : requests) {
    for (int b = 0; b < request->images.batch; ++b, ++v) {
      FillNormal(request->noise_seeds[b], kNoiseS, eps.data(), plane);
      AddNoise(info.schedule, request->s[b], up.data_ptr<float>() + v * plane, eps.data(),
               z_s.data_ptr<float>() + v * plane, plane);
    }
  }
  return z_s;
}

std::vector<float> ZsOfRequest(const StageInfo& info, ZsOrder order, const ScoreRequest& request) {
  const torch::Tensor z_s = MakeZs(info, order, {&request}).contiguous();
  return std::vector<float>(z_s.data_ptr<float>(), z_s.data_ptr<float>() + z_s.numel());
}

}  // namespace pb
