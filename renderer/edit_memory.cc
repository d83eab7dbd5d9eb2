// EstimateEditBytes (edit_model.h), apart from the model because it needs no torch: configs are
// checked against memory budgets where no model is built (coordinator/edit_config.cc).
#include <algorithm>
#include <cstdint>

#include "renderer/edit_model.h"

namespace pb {
namespace {

int64_t FieldParameters(const FieldConfig& field, int outputs) {
  const int64_t w = field.width;
  return 2 * int64_t(field.fourier_features) * w + w + field.depth * (w * w + w) + w * outputs +
         outputs;
}

// Bytes of autograd state per rendered pixel and per activation float of the fields. Measured
// peak RSS on builtin:sphere with 2 threads: 7 to 12 bytes, over Fourier fields of width 64 and
// 256 at 128 and 256 px (paper fields, 1 view of 256 px: 11.4 GB). More threads keep more
// buffers; 16 errs on the side of refusing, so an admitted edit is not killed halfway.
constexpr int64_t kBytesPerActivation = 16;
// Renders of fewer views still cost this many: the edit loop's progress snapshots render three.
constexpr int kMinRenderViews = 3;

}  // namespace

int64_t EstimateEditBytes(const ModelConfig& model, int views) {
  const bool background = model.background_branch && !model.background_from_texture;
  const int64_t parameters = FieldParameters(model.localization, 1) +
                             FieldParameters(model.texture, 3) +
                             (background ? FieldParameters(model.background, 3) : 0);
  const int64_t side = int64_t(model.stage_resolutions.back()) * model.supersample;
  const int64_t pixels = std::max(views, kMinRenderViews) * side * side;
  auto activations = [](const FieldConfig& f) {
    return 2 * int64_t(f.fourier_features) + int64_t(f.width) * (f.depth + 2);
  };
  const int64_t per_pixel = activations(model.localization) + activations(model.texture) +
                            (background ? activations(model.background) : 0) + kNumBranches * 3;
  const int64_t texels = model.sampling == SamplingMode::kTexel
                             ? int64_t(model.texture_resolution) * model.texture_resolution
                             : 0;
  return parameters * 4 * 4 + pixels * per_pixel * kBytesPerActivation + texels * 32;
}

}  // namespace pb
