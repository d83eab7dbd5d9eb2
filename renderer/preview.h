/** @file preview.h
 *  @brief Quick shaded renders of a mesh and turntable contact sheets, for humans to look at. */
#pragma once

#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "renderer/camera.h"
#include "renderer/mesh.h"

namespace pb {

/// Renders `mesh` as an RGB image with a white background and a headlight
/// (0.35 + 0.65 |n . view|). The albedo is `texture` if given, else mesh.base_color, else gray
/// 0.71, sampled bilinearly at the pixel's UV (clamped to [0, 1]) and times base_color_factor;
/// a mesh without UVs is gray. `supersample` (1 to 8) renders that many times larger and
/// box-filters.
Image RenderShaded(const Mesh& mesh, const Camera& camera, int resolution,
                   const Image* texture = nullptr, int supersample = 1);

/// Lays `tiles` out row by row, `columns` per row (fewer if there are fewer tiles), with a 4-pixel
/// gap of `gap_value` between them. Cells take the largest tile size and the most channels
/// (1-channel tiles are spread to gray, a missing alpha is 1).
Image ContactSheet(const std::vector<Image>& tiles, int columns, float gap_value = 1.f);

/// Writes a PNG of `views` TurntableCameras renders (`tile` pixels each, 2x supersampled), four
/// per row. The cameras sit at radius 1.5 looking at (0, 0.25, 0), so pass a mesh already
/// normalized with NormalizeMesh (the default options) for it to fill the frames.
absl::Status WriteTurntablePreview(const Mesh& mesh, const std::string& png_path, int views = 8,
                                   int tile = 256, float elevation = 30);

/// Before and after: a row of `views` turntable renders of `before` over the same views of
/// `after` (both normalized as for WriteTurntablePreview).
absl::Status WriteBeforeAfterPreview(const Mesh& before, const Mesh& after, const std::string& png_path,
                                     int views = 4, int tile = 256, float elevation = 30);

}  // namespace pb
