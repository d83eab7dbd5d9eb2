/** @file glb_writer.h
 *  @brief Exports a UV-mapped mesh with its base colour texture as one binary glTF (.glb). */
#pragma once

#include <string>

#include "common/image.h"
#include "common/status.h"
#include "common/vec.h"
#include "renderer/mesh.h"

namespace pb {

struct GlbOptions {
  /// Positions are written as (p - translate) / scale, e.g. to undo NormalizeMesh and export
  /// in the mesh's original frame. `scale` must be positive.
  float scale = 1;
  Vec3 translate{0, 0, 0};
  std::string generator = "paintbrush";
};

/// Serializes `mesh` (which must have UVs) textured with `base_color` (1..4 channels, stored
/// as an embedded PNG) into GLB bytes. Uses mesh.normals when present, otherwise smooth
/// area-weighted normals.
absl::StatusOr<std::string> EncodeGlb(const Mesh& mesh, const Image& base_color,
                                      const GlbOptions& options = {});

/// EncodeGlb written atomically to `path`: on any error no file (and no temporary) is left.
absl::Status WriteGlb(const std::string& path, const Mesh& mesh, const Image& base_color,
                      const GlbOptions& options = {});

}  // namespace pb
