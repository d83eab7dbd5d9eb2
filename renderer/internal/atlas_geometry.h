/** @file atlas_geometry.h
 *  @brief Internal: double-precision 2D helpers shared by the atlas chart builder and packer. */
#pragma once

#include <algorithm>
#include <array>

namespace pb {
namespace atlas {

// Chart geometry runs in double so that projection, rotation and packing add no visible
// rounding; only the final UVs are stored as float.
struct D2 {
  double x = 0, y = 0;
};

inline D2 Sub(D2 a, D2 b) { return {a.x - b.x, a.y - b.y}; }
inline double Cross(D2 a, D2 b) { return a.x * b.y - a.y * b.x; }
inline double Dot(D2 a, D2 b) { return a.x * b.x + a.y * b.y; }

using Tri2 = std::array<D2, 3>;

struct Box {
  double x0, y0, x1, y1;
};

inline Box BoundsOf(const Tri2& t) {
  return {std::min({t[0].x, t[1].x, t[2].x}), std::min({t[0].y, t[1].y, t[2].y}),
          std::max({t[0].x, t[1].x, t[2].x}), std::max({t[0].y, t[1].y, t[2].y})};
}

inline bool BoxesMeet(const Box& a, const Box& b) {
  return a.x0 <= b.x1 && b.x0 <= a.x1 && a.y0 <= b.y1 && b.y0 <= a.y1;
}

inline double SignedArea(const Tri2& t) { return 0.5 * Cross(Sub(t[1], t[0]), Sub(t[2], t[0])); }

}  // namespace atlas
}  // namespace pb
