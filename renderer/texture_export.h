/** @file texture_export.h
 *  @brief An edit's texture-space results and the files a user gets from them. */
#pragma once

#include <string>

#include "common/image.h"
#include "common/status.h"
#include "renderer/mesh.h"

namespace pb {

/// Texture-space results at one resolution (row 0 = top = v near 1), on the edit's atlas.
struct TextureMaps {
  int resolution = 0;
  Image localization;  // 1 channel, probability
  Image texture;       // 3 channels
  Image background;    // 3 channels
  Image base;          // 3 channels, the mesh's own texture resampled into the atlas (or gray)
  Image coverage;      // 1 channel: 1 inside a chart, 0.5 gutter, 0 unused
};

struct ExportOptions {
  /// As the authors' inference: probabilities above it keep their soft value, the rest become 0.
  /// Applies to texture.png's alpha and the composite in result.glb; localization.exr stays raw.
  float threshold = 0.5f;
  int dilate_texels = 8;  // seam dilation into unused texels, so filtered lookups do not bleed
  bool write_glb = true;
};

/// Writes localization.exr, localization.png, texture.png (RGBA, alpha = localization),
/// background.png and result.glb (the edit composited over the mesh's own texture, in the
/// mesh's original frame via `normalization`) into `dir`. Each file is written atomically.
absl::Status ExportTextureMaps(const std::string& dir, const TextureMaps& maps, const Mesh& atlased_mesh,
                               const Similarity& normalization, const ExportOptions& options = {});

/// Fills texels with coverage 0 from their mapped neighbours, `passes` rings deep.
void DilateIntoUnused(Image& image, const Image& coverage, int passes);

/// The final albedo: p' * texture + (1 - p') * base, with p' the thresholded localization.
Image CompositeOverBase(const TextureMaps& maps, float threshold);

}  // namespace pb
