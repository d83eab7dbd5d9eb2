/** @file vec.h
 *  @brief Small fixed-size vector and matrix types for geometry code (no torch). */
#pragma once

#include <algorithm>
#include <array>
#include <cmath>

namespace pb {

struct Vec2 {
  float x = 0, y = 0;
  Vec2 operator+(Vec2 o) const { return {x + o.x, y + o.y}; }
  Vec2 operator-(Vec2 o) const { return {x - o.x, y - o.y}; }
  Vec2 operator*(float s) const { return {x * s, y * s}; }
};

struct Vec3 {
  float x = 0, y = 0, z = 0;
  Vec3 operator+(Vec3 o) const { return {x + o.x, y + o.y, z + o.z}; }
  Vec3 operator-(Vec3 o) const { return {x - o.x, y - o.y, z - o.z}; }
  Vec3 operator*(float s) const { return {x * s, y * s, z * s}; }
  Vec3 operator/(float s) const { return {x / s, y / s, z / s}; }
  Vec3& operator+=(Vec3 o) { x += o.x; y += o.y; z += o.z; return *this; }
  float operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
};

inline float Dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 Cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline float Length(Vec3 a) { return std::sqrt(Dot(a, a)); }
inline Vec3 Normalize(Vec3 a) {
  const float n = Length(a);
  return n > 0 ? a / n : Vec3{0, 0, 0};
}
inline float Cross2(Vec2 a, Vec2 b) { return a.x * b.y - a.y * b.x; }
inline bool IsFinite(Vec3 a) { return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z); }

/// Row-major 4x4 matrix; points are column vectors (p' = M p).
struct Mat4 {
  std::array<float, 16> m{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  float& operator()(int r, int c) { return m[r * 4 + c]; }
  float operator()(int r, int c) const { return m[r * 4 + c]; }
  Mat4 operator*(const Mat4& o) const {
    Mat4 out;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) {
        float s = 0;
        for (int k = 0; k < 4; ++k) s += (*this)(r, k) * o(k, c);
        out(r, c) = s;
      }
    return out;
  }
  Vec3 TransformPoint(Vec3 p) const {
    const float w = m[12] * p.x + m[13] * p.y + m[14] * p.z + m[15];
    Vec3 q{m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3], m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
           m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11]};
    return (w != 0 && w != 1) ? q / w : q;
  }
  Vec3 TransformDir(Vec3 d) const {
    return {m[0] * d.x + m[1] * d.y + m[2] * d.z, m[4] * d.x + m[5] * d.y + m[6] * d.z,
            m[8] * d.x + m[9] * d.y + m[10] * d.z};
  }
  /// The transposed 3x3 part applied to d: for a rotation, its inverse.
  Vec3 InverseRotateDir(Vec3 d) const {
    return {m[0] * d.x + m[4] * d.y + m[8] * d.z, m[1] * d.x + m[5] * d.y + m[9] * d.z,
            m[2] * d.x + m[6] * d.y + m[10] * d.z};
  }
};

/// The rotation of quaternion (x, y, z, w), glTF's order; normalized here, so it must not be 0.
/// Scaled by its largest component first, so no finite quaternion's squares overflow or vanish.
inline Mat4 QuaternionRotation(double x, double y, double z, double w) {
  const double big = std::max({std::abs(x), std::abs(y), std::abs(z), std::abs(w)});
  x /= big, y /= big, z /= big, w /= big;
  const double len = std::sqrt(x * x + y * y + z * z + w * w);
  x /= len, y /= len, z /= len, w /= len;
  Mat4 m;
  m(0, 0) = float(1 - 2 * (y * y + z * z));
  m(0, 1) = float(2 * (x * y - z * w));
  m(0, 2) = float(2 * (x * z + y * w));
  m(1, 0) = float(2 * (x * y + z * w));
  m(1, 1) = float(1 - 2 * (x * x + z * z));
  m(1, 2) = float(2 * (y * z - x * w));
  m(2, 0) = float(2 * (x * z - y * w));
  m(2, 1) = float(2 * (y * z + x * w));
  m(2, 2) = float(1 - 2 * (x * x + y * y));
  return m;
}

}  // namespace pb
