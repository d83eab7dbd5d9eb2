/** @file shading.h
 *  @brief The one light the branch renders use, shared by the edit model and the prior's
 *  training renders so both see the same shading. */
#pragma once

#include "common/vec.h"

namespace pb {

/// Kaolin's SH band-0/1 constants with the authors' lights [1,1,1,1,0...]: L = c0 + c1 (nx+ny+nz),
/// for a camera-space unit normal.
inline float ShLight(Vec3 n) {
  constexpr float kShC0 = 0.28209479f;
  constexpr float kShC1 = 0.48860251f;
  return kShC0 + kShC1 * (n.x + n.y + n.z);
}

}  // namespace pb
