#include "renderer/preview.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/image_io.h"
#include "renderer/rasterizer.h"

namespace pb {
namespace {

constexpr float kGray = 0.71f;  // the authors' secondary colour
constexpr float kAmbient = 0.35f;
constexpr float kHeadlight = 0.65f;
constexpr int kSheetGap = 4;
constexpr int kSheetColumns = 4;
constexpr int kPreviewSupersample = 2;
constexpr int kMaxSupersample = 8;
constexpr int kMaxViews = 64;
constexpr int kMaxTile = 4096;

// RGB of one texel; 1- and 2-channel images are gray (plus alpha, ignored).
Vec3 Texel(const Image& image, int x, int y) {
  if (image.channels >= 3) return {image.at(x, y, 0), image.at(x, y, 1), image.at(x, y, 2)};
  const float g = image.at(x, y, 0);
  return {g, g, g};
}

// Bilinear lookup with OBJ UVs (v = 0 at the bottom row), clamped to the border like the
// authors' texture_mapping.
Vec3 SampleBilinear(const Image& image, Vec2 uv) {
  const auto unit = [](float t) { return std::isfinite(t) ? std::clamp(t, 0.f, 1.f) : 0.f; };
  const float u = unit(uv.x), v = unit(uv.y);
  const float fx = u * float(image.width) - 0.5f, fy = (1.f - v) * float(image.height) - 0.5f;
  const int x0 = int(std::floor(fx)), y0 = int(std::floor(fy));
  const float ax = fx - float(x0), ay = fy - float(y0);
  const auto clamp_x = [&](int x) { return std::clamp(x, 0, image.width - 1); };
  const auto clamp_y = [&](int y) { return std::clamp(y, 0, image.height - 1); };
  const Vec3 top = Texel(image, clamp_x(x0), clamp_y(y0)) * (1 - ax) +
                   Texel(image, clamp_x(x0 + 1), clamp_y(y0)) * ax;
  const Vec3 bottom = Texel(image, clamp_x(x0), clamp_y(y0 + 1)) * (1 - ax) +
                      Texel(image, clamp_x(x0 + 1), clamp_y(y0 + 1)) * ax;
  return top * (1 - ay) + bottom * ay;
}

// Whether face f has three usable UV indices.
bool FaceHasUvs(const Mesh& mesh, int f) {
  if (mesh.face_uvs.size() != mesh.faces.size()) return false;
  for (int i : mesh.face_uvs[f]) {
    if (i < 0 || i >= int(mesh.uvs.size())) return false;
  }
  return true;
}

// Averages factor x factor blocks of an RGB image.
Image BoxDownsample(const Image& image, int factor) {
  Image out(image.width / factor, image.height / factor, image.channels);
  const float weight = 1.f / float(factor * factor);
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x)
      for (int c = 0; c < image.channels; ++c) {
        float sum = 0;
        for (int dy = 0; dy < factor; ++dy)
          for (int dx = 0; dx < factor; ++dx) sum += image.at(x * factor + dx, y * factor + dy, c);
        out.at(x, y, c) = sum * weight;
      }
  return out;
}

// Channel c of a `channels`-channel sheet pixel taken from `tile`: gray spreads over RGB
// and a missing alpha is opaque.
float SheetValue(const Image& tile, int x, int y, int c, int channels) {
  if (channels >= 3 && tile.channels < 3) {
    if (c < 3) return tile.at(x, y, 0);
    return tile.channels == 2 ? tile.at(x, y, 1) : 1.f;
  }
  return c < tile.channels ? tile.at(x, y, c) : 1.f;
}

}  // namespace

Image RenderShaded(const Mesh& mesh, const Camera& camera, int resolution, const Image* texture,
                   int supersample) {
  if (resolution <= 0) return Image();
  const int factor = std::clamp(supersample, 1, kMaxSupersample);
  const int size = resolution * factor;
  const RasterBuffers raster = Rasterize(mesh, camera, size, size);
  const Image* albedo = texture != nullptr && !texture->empty() ? texture : nullptr;
  if (albedo == nullptr && mesh.base_color && !mesh.base_color->empty()) albedo = &*mesh.base_color;
  const Mat4 view = camera.View();

  Image image(size, size, 3, 1.f);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const size_t i = size_t(y) * size + x;
      const int f = raster.face[i];
      if (f < 0) continue;
      Vec3 color{kGray, kGray, kGray};
      if (albedo != nullptr && FaceHasUvs(mesh, f)) {
        const Tri& t = mesh.face_uvs[f];
        const float* b = &raster.bary[3 * i];
        const Vec2 uv = mesh.uvs[t[0]] * b[0] + mesh.uvs[t[1]] * b[1] + mesh.uvs[t[2]] * b[2];
        color = SampleBilinear(*albedo, uv);
      }
      const Vec3 to_eye = Normalize(view.TransformPoint(raster.point[i]) * -1.f);
      const float light = kAmbient + kHeadlight * std::fabs(Dot(raster.normal[i], to_eye));
      const Vec3 factor_rgb = mesh.base_color_factor;
      const Vec3 rgb{color.x * factor_rgb.x, color.y * factor_rgb.y, color.z * factor_rgb.z};
      for (int c = 0; c < 3; ++c) image.at(x, y, c) = std::clamp(rgb[c] * light, 0.f, 1.f);
    }
  }
  return factor == 1 ? image : BoxDownsample(image, factor);
}

Image ContactSheet(const std::vector<Image>& tiles, int columns, float gap_value) {
  if (tiles.empty()) return Image();
  const int count = int(tiles.size());
  columns = columns <= 0 ? count : std::min(columns, count);
  const int rows = (count + columns - 1) / columns;
  int cell_w = 0, cell_h = 0, channels = 1;
  for (const Image& tile : tiles) {
    cell_w = std::max(cell_w, tile.width);
    cell_h = std::max(cell_h, tile.height);
    channels = std::max(channels, tile.channels);
  }
  Image sheet(columns * cell_w + (columns - 1) * kSheetGap, rows * cell_h + (rows - 1) * kSheetGap,
              channels, gap_value);
  for (int n = 0; n < count; ++n) {
    const Image& tile = tiles[n];
    if (tile.empty()) continue;
    const int ox = (n % columns) * (cell_w + kSheetGap), oy = (n / columns) * (cell_h + kSheetGap);
    for (int y = 0; y < tile.height; ++y)
      for (int x = 0; x < tile.width; ++x)
        for (int c = 0; c < channels; ++c)
          sheet.at(ox + x, oy + y, c) = SheetValue(tile, x, y, c, channels);
  }
  return sheet;
}

absl::Status WriteTurntablePreview(const Mesh& mesh, const std::string& png_path, int views,
                                   int tile, float elevation) {
  if (views <= 0 || views > kMaxViews) {
    return absl::InvalidArgumentError(
        absl::StrCat("preview views must be in [1, ", kMaxViews, "], got ", views));
  }
  if (tile <= 0 || tile > kMaxTile) {
    return absl::InvalidArgumentError(
        absl::StrCat("preview tile must be in [1, ", kMaxTile, "] pixels, got ", tile));
  }
  if (mesh.faces.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot preview ", mesh.source.empty() ? "mesh" : mesh.source, ": no faces"));
  }
  std::vector<Image> renders;
  renders.reserve(views);
  for (const Camera& camera : TurntableCameras(views, elevation)) {
    renders.push_back(RenderShaded(mesh, camera, tile, nullptr, kPreviewSupersample));
  }
  return WritePng(png_path, ContactSheet(renders, kSheetColumns));
}

absl::Status WriteBeforeAfterPreview(const Mesh& before, const Mesh& after, const std::string& png_path, int views,
                                     int tile, float elevation) {
  if (views <= 0 || views > kMaxViews || tile <= 0 || tile > kMaxTile)
    return absl::InvalidArgumentError(absl::StrCat("preview views must be in [1, ", kMaxViews, "] and tile in [1, ",
                                                   kMaxTile, "]"));
  for (const Mesh* m : {&before, &after})
    if (m->faces.empty())
      return absl::InvalidArgumentError(absl::StrCat("cannot preview ", m->source.empty() ? "mesh" : m->source, ": no faces"));
  std::vector<Image> renders;
  for (const Mesh* m : {&before, &after})
    for (const Camera& camera : TurntableCameras(views, elevation))
      renders.push_back(RenderShaded(*m, camera, tile, nullptr, kPreviewSupersample));
  return WritePng(png_path, ContactSheet(renders, views));
}

}  // namespace pb
