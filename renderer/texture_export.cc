#include "renderer/texture_export.h"

#include <filesystem>

#include "absl/strings/str_cat.h"
#include "common/atomic_file.h"
#include "common/image_io.h"
#include "renderer/glb_writer.h"

namespace pb {
namespace {

float Thresholded(float p, float threshold) { return p > threshold ? p : 0.f; }

}  // namespace

void DilateIntoUnused(Image& image, const Image& coverage, int passes) {
  const int W = image.width, H = image.height, C = image.channels;
  std::vector<uint8_t> filled(size_t(W) * H);
  for (size_t i = 0; i < filled.size(); ++i) filled[i] = coverage.data[i] > 0;
  std::vector<uint8_t> next = filled;
  for (int pass = 0; pass < passes; ++pass) {
    bool changed = false;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        if (filled[size_t(y) * W + x]) continue;
        float sum[4] = {0, 0, 0, 0};
        int n = 0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int nx = x + dx, ny = y + dy;
            if (nx < 0 || ny < 0 || nx >= W || ny >= H || !filled[size_t(ny) * W + nx]) continue;
            for (int c = 0; c < C; ++c) sum[c] += image.at(nx, ny, c);
            ++n;
          }
        if (n == 0) continue;
        for (int c = 0; c < C; ++c) image.at(x, y, c) = sum[c] / n;
        next[size_t(y) * W + x] = 1;
        changed = true;
      }
    filled = next;
    if (!changed) break;
  }
}

Image CompositeOverBase(const TextureMaps& maps, float threshold) {
  Image out(maps.resolution, maps.resolution, 3);
  for (int i = 0; i < maps.resolution * maps.resolution; ++i) {
    const float p = Thresholded(maps.localization.data[i], threshold);
    for (int c = 0; c < 3; ++c)
      out.data[i * 3 + c] = p * maps.texture.data[i * 3 + c] + (1 - p) * maps.base.data[i * 3 + c];
  }
  return out;
}

absl::Status ExportTextureMaps(const std::string& dir, const TextureMaps& maps, const Mesh& atlased_mesh,
                               const Similarity& normalization, const ExportOptions& options) {
  const int R = maps.resolution;
  if (R <= 0 || maps.localization.width != R || maps.texture.width != R || maps.coverage.width != R)
    return absl::InvalidArgumentError("ExportTextureMaps: maps are empty or of mixed resolutions");
  RETURN_IF_ERROR(EnsureWritableDir(dir));
  const auto path = [&](const char* name) { return (std::filesystem::path(dir) / name).string(); };

  Image loc = maps.localization, tex = maps.texture, bg = maps.background;
  for (Image* img : {&loc, &tex, &bg}) DilateIntoUnused(*img, maps.coverage, options.dilate_texels);
  RETURN_IF_ERROR(WriteExr(path("localization.exr"), maps.localization));
  RETURN_IF_ERROR(WritePng(path("localization.png"), loc));

  Image rgba(R, R, 4);
  for (int i = 0; i < R * R; ++i) {
    for (int c = 0; c < 3; ++c) rgba.data[i * 4 + c] = tex.data[i * 3 + c];
    rgba.data[i * 4 + 3] = Thresholded(loc.data[i], options.threshold);
  }
  RETURN_IF_ERROR(WritePng(path("texture.png"), rgba));
  RETURN_IF_ERROR(WritePng(path("background.png"), bg));

  if (options.write_glb) {
    TextureMaps dilated = maps;
    dilated.localization = loc;
    dilated.texture = tex;
    DilateIntoUnused(dilated.base, maps.coverage, options.dilate_texels);
    GlbOptions glb;
    glb.scale = normalization.scale;
    glb.translate = normalization.translate;
    RETURN_IF_ERROR(WriteGlb(path("result.glb"), atlased_mesh, CompositeOverBase(dilated, options.threshold), glb));
  }
  return absl::OkStatus();
}

}  // namespace pb
