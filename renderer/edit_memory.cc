// EstimateEditBytes and FieldParameterCount (edit_model.h), apart from the model because they
// need no torch: configs are checked against memory budgets where no model is built
// (coordinator/edit_config.cc).
#include <algorithm>
#include <cstdint>

#include "renderer/edit_model.h"
#include "renderer/hash_grid_layout.h"

namespace pb {
namespace {

int64_t MlpParameters(int64_t in, int64_t width, int depth, int outputs) {
  return in * width + width + depth * (width * width + width) + width * outputs + outputs;
}

// Floats autograd keeps per point of a chunk: the encoding and each layer's output (Fourier
// fields also keep LayerNorm's input).
int64_t ActivationsPerPoint(const FieldConfig& f) {
  if (f.encoding == FieldEncoding::kHashGrid) {
    const HashGridConfig& h = f.hashgrid;
    return int64_t(h.levels) * h.features_per_level + int64_t(h.width) * (h.depth + 2);
  }
  return 2 * int64_t(f.fourier_features) + int64_t(f.width) * (f.depth + 2);
}

// Bytes of autograd state per activation float of the fields, for the points of one chunk.
// Measured unchunked, peak RSS on builtin:sphere with 2 threads: 7 to 12 bytes, over Fourier
// fields of width 64 and 256 at 128 and 256 px. More threads keep more buffers; 16 errs on the
// side of refusing, so an admitted edit is not killed halfway. Chunked, builtin:sphere at the
// paper's 4 views of 256 px, one thread (peak RSS against this estimate + 512 MiB of process):
// Fourier surface 945 against 1637 MiB, hash grid surface 802 against 1788, texel 987 against 1940.
constexpr int64_t kBytesPerActivation = 16;
// Bytes per field point outside the chunk: its position, light and pixel index, each branch's
// colour and colour gradient, and the rasterizer's vectors.
constexpr int64_t kBytesPerPoint = 160;
// Bytes per pixel of every rendered view: the G-buffers, then for each branch the image, its
// downsampled stages, their copies for the scorers and the gradients that come back.
constexpr int64_t kBytesPerFramePixel = 400;
// Renders of fewer views still cost this many: the edit loop's progress snapshots render three.
constexpr int kMinRenderViews = 3;

}  // namespace

int64_t FieldParameterCount(const FieldConfig& f, int outputs) {
  if (f.encoding == FieldEncoding::kHashGrid) {
    const HashGridConfig& h = f.hashgrid;
    const HashGridLayout layout = MakeHashGridLayout(h.levels, h.log2_table_size, h.features_per_level,
                                                     h.base_resolution, h.finest_resolution);
    return layout.entries() * h.features_per_level +
           MlpParameters(int64_t(h.levels) * h.features_per_level, h.width, h.depth, outputs);
  }
  return MlpParameters(3 + 2 * int64_t(f.fourier_features), f.width, f.depth, outputs);
}

int64_t ChunkPoints(const ModelConfig& model) {
  if (model.chunk_points > 0) return model.chunk_points;
  const bool background = model.background_branch && !model.background_from_texture;
  const int64_t per_point = ActivationsPerPoint(model.localization) + ActivationsPerPoint(model.texture) +
                            (background ? ActivationsPerPoint(model.background) : 0);
  constexpr int64_t kChunkActivationFloats = int64_t(64) << 20;
  return std::max<int64_t>(1024, kChunkActivationFloats / std::max<int64_t>(per_point, 1) / 1024 * 1024);
}

int64_t EstimateEditBytes(const ModelConfig& model, int views) {
  const bool background = model.background_branch && !model.background_from_texture;
  const int64_t parameters = FieldParameterCount(model.localization, 2) + FieldParameterCount(model.texture, 3) +
                             (background ? FieldParameterCount(model.background, 3) : 0);
  const int64_t side = int64_t(model.stage_resolutions.back()) * model.supersample;
  const int64_t frame_pixels = std::max(views, kMinRenderViews) * side * side;
  const int64_t texels = model.sampling == SamplingMode::kTexel
                             ? int64_t(model.texture_resolution) * model.texture_resolution
                             : 0;
  // The points the fields see: every pixel at most (an object that fills the frame), or in texel
  // mode the texels those pixels read.
  const int64_t points = model.sampling == SamplingMode::kTexel ? std::min(4 * frame_pixels, texels) : frame_pixels;
  const int64_t chunk = std::min<int64_t>(points, ChunkPoints(model));
  const int64_t per_point = ActivationsPerPoint(model.localization) + ActivationsPerPoint(model.texture) +
                            (background ? ActivationsPerPoint(model.background) : 0) + kNumBranches * 3;
  // Parameters, gradients, two Adam moments and the gradient a chunk's backward returns.
  return parameters * 4 * 5 + chunk * per_point * kBytesPerActivation + points * kBytesPerPoint +
         frame_pixels * kBytesPerFramePixel + texels * 32;
}

}  // namespace pb
