/** @file uv_atlas.h
 *  @brief Automatic UV atlas for meshes without (or with overlapping) UVs. */
#pragma once

#include "renderer/mesh.h"

namespace pb {

struct AtlasOptions {
  int resolution = 1024;      // texture size the gutter is measured in
  int gutter_texels = 4;      // empty border around every chart, in texels at `resolution`
  float max_chart_angle_deg = 60.f;  // faces deviating more from the chart normal start a new chart
};

struct AtlasStats {
  int charts = 0;
  float utilization = 0;   // sum of UV triangle areas / unit square
  float max_stretch = 0;   // max over faces of (uv area / 3d area) / global ratio
  float min_stretch = 0;
};

/// Replaces mesh.uvs / mesh.face_uvs by a fresh non-overlapping atlas in [0,1]^2.
AtlasStats BuildUvAtlas(Mesh& mesh, const AtlasOptions& options = {});

/// True when any two UV triangles overlap with positive area (shared edges do not count).
bool UvTrianglesOverlap(const Mesh& mesh);

}  // namespace pb
