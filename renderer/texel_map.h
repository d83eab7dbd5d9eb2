/** @file texel_map.h
 *  @brief The paper's psi^-1: texture texels -> (face, barycentrics, 3D surface point). */
#pragma once

#include <vector>

#include "renderer/mesh.h"

namespace pb {

/// For a resolution R texture (row 0 = top = v near 1), every texel whose centre lies in a UV
/// triangle ("inside") or within `gutter` texels (Chebyshev distance) of one ("gutter") maps
/// to a surface point. A bad resolution (<= 0 or > 16384) gives an empty map.
/// Gutter texels map to the nearest chart point, so bilinear lookups at any UV inside a chart
/// only ever read mapped texels.
struct TexelMap {
  int resolution = 0;
  std::vector<int> texel;    // linear index row * R + col, one per mapped texel
  std::vector<int> face;     // face per mapped texel
  std::vector<float> bary;   // 3 per mapped texel (clamped to the triangle for gutter texels)
  std::vector<Vec3> point;   // surface point per mapped texel
  std::vector<uint8_t> inside;  // 1 = centre inside a UV triangle, 0 = gutter
  std::vector<int> lookup;   // R*R: index into the arrays above, or -1 when unmapped
  int num_inside = 0;

  int size() const { return int(texel.size()); }
};

/// Requires mesh.has_uvs().
TexelMap BuildTexelMap(const Mesh& mesh, int resolution, int gutter = 2);

/// UV of the centre of texel (row, col) at resolution R.
inline Vec2 TexelCenterUv(int row, int col, int R) {
  return {(col + 0.5f) / R, 1.f - (row + 0.5f) / R};
}

}  // namespace pb
