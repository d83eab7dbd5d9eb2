#include "renderer/texel_map.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <system_error>
#include <thread>
#include <vector>

namespace pb {
namespace {

// Beyond this the lookup table alone would take gigabytes; callers get an empty map.
constexpr int kMaxResolution = 16384;
// Texel centres this close outside a triangle (in texels) still count as inside, so that a
// centre on a shared edge is claimed by at least one of the two triangles.
constexpr double kInsideEps = 1e-6;
constexpr double kSqrt2 = 1.4142135623730951;
// Triangles with a corner farther out than this (in texels) are ignored.
constexpr double kFarTexels = 1e7;
// Fewer rows than this per thread are not worth a thread.
constexpr int kMinRowsPerThread = 128;

// A UV triangle in texel coordinates: x = column, y = row, texel centres on integers.
struct TexelTriangle {
  int face = 0;
  std::array<double, 3> x, y;
  // Edge k runs from vertex k to k+1; d_k(p) = nx*px + ny*py + c is the signed distance to its
  // line, positive inside, and height[k] the distance of the opposite vertex from it.
  std::array<double, 3> nx, ny, c, height;
  double x0, y0, x1, y1;  // bounding box
};

// What one triangle offers one texel. `key` orders offers: the inside depth (>= -kInsideEps)
// for centres inside, -1 - distance for centres outside, so inside always wins, then the most
// inside / the nearest. `in_gutter` says whether this triangle alone makes the texel mapped.
struct Offer {
  double key = 0;
  bool in_gutter = false;
  std::array<double, 3> bary{};
};

bool MakeTexelTriangle(const Mesh& mesh, int f, int resolution, TexelTriangle* out) {
  const Tri& ti = mesh.faces[f];
  const Tri& tu = mesh.face_uvs[f];
  const int nv = int(mesh.positions.size()), nuv = int(mesh.uvs.size());
  for (int k = 0; k < 3; ++k)
    if (ti[k] < 0 || ti[k] >= nv || tu[k] < 0 || tu[k] >= nuv) return false;
  TexelTriangle& t = *out;
  t.face = f;
  for (int k = 0; k < 3; ++k) {
    const Vec2 uv = mesh.uvs[tu[k]];
    // Inverse of TexelCenterUv: centre of (row, col) lands on (col, row).
    t.x[k] = double(uv.x) * resolution - 0.5;
    t.y[k] = (1 - double(uv.y)) * resolution - 0.5;
    // Also refuses NaN; UVs this far out cannot be meant for this texture.
    if (!(std::abs(t.x[k]) < kFarTexels && std::abs(t.y[k]) < kFarTexels)) return false;
  }
  const double twice_area =
      (t.x[1] - t.x[0]) * (t.y[2] - t.y[0]) - (t.y[1] - t.y[0]) * (t.x[2] - t.x[0]);
  // Triangles thinner than this hold no texel centre; their edges belong to neighbours.
  if (!(std::abs(twice_area) > 1e-12)) return false;
  const double sign = twice_area > 0 ? 1 : -1;
  for (int k = 0; k < 3; ++k) {
    const int j = (k + 1) % 3;
    const double ex = t.x[j] - t.x[k], ey = t.y[j] - t.y[k];
    const double len = std::sqrt(ex * ex + ey * ey);
    t.nx[k] = -sign * ey / len;
    t.ny[k] = sign * ex / len;
    t.c[k] = -(t.nx[k] * t.x[k] + t.ny[k] * t.y[k]);
    t.height[k] = std::abs(twice_area) / len;
  }
  t.x0 = std::min({t.x[0], t.x[1], t.x[2]});
  t.x1 = std::max({t.x[0], t.x[1], t.x[2]});
  t.y0 = std::min({t.y[0], t.y[1], t.y[2]});
  t.y1 = std::max({t.y[0], t.y[1], t.y[2]});
  return true;
}

// The offer of triangle t to the texel centred at (px, py), if any. A texel outside every
// triangle is mapped when its centre is within Chebyshev distance `gutter` of one (the square
// of half-size `gutter` around it meets the triangle, by separating axes), and then maps to the
// closest point of all triangles; those all lie within Euclidean sqrt(2) * gutter.
bool Evaluate(const TexelTriangle& t, double px, double py, int gutter, Offer* offer) {
  std::array<double, 3> d;
  for (int k = 0; k < 3; ++k) d[k] = t.nx[k] * px + t.ny[k] * py + t.c[k];
  const double depth = std::min({d[0], d[1], d[2]});
  if (depth >= -kInsideEps) {
    double sum = 0;
    for (int k = 0; k < 3; ++k) {
      // The vertex opposite edge k is k + 2.
      offer->bary[(k + 2) % 3] = std::max(0.0, d[k] / t.height[k]);
      sum += offer->bary[(k + 2) % 3];
    }
    for (double& b : offer->bary) b /= sum;
    offer->key = depth;
    offer->in_gutter = true;
    return true;
  }
  if (gutter <= 0) return false;
  const double g = gutter;
  if (depth < -kSqrt2 * g) return false;
  // Outside, so the closest point lies on one of the edges.
  double best = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    const int j = (k + 1) % 3;
    const double ex = t.x[j] - t.x[k], ey = t.y[j] - t.y[k];
    const double s =
        std::clamp(((px - t.x[k]) * ex + (py - t.y[k]) * ey) / (ex * ex + ey * ey), 0.0, 1.0);
    const double qx = t.x[k] + s * ex - px, qy = t.y[k] + s * ey - py;
    const double dist2 = qx * qx + qy * qy;
    if (dist2 < best) {
      best = dist2;
      offer->bary = {0, 0, 0};
      offer->bary[k] = 1 - s;
      offer->bary[j] = s;
    }
  }
  const double dist = std::sqrt(best);
  if (dist > kSqrt2 * g) return false;
  offer->key = -1 - dist;
  offer->in_gutter = px >= t.x0 - g && px <= t.x1 + g && py >= t.y0 - g && py <= t.y1 + g;
  for (int k = 0; k < 3 && offer->in_gutter; ++k) {
    const double reach = g * (std::abs(t.nx[k]) + std::abs(t.ny[k]));
    offer->in_gutter = d[k] + reach >= 0 && d[k] - reach <= t.height[k];
  }
  return true;
}

// Best offer per texel so far; ties go to the lower triangle index, so the result does not
// depend on the order (or thread) in which triangles are visited.
struct Claim {
  float key = -std::numeric_limits<float>::infinity();
  int tri = -1;
  bool mapped = false;  // some triangle has the centre inside or within the gutter
};

// Claims one triangle's offers for rows [row_begin, row_end). The gutter pass skips texels
// some triangle already holds, which are most of them.
void ClaimTriangle(const TexelTriangle& t, int tri, int resolution, int gutter, int row_begin,
                   int row_end, std::vector<Claim>* claims) {
  const double reach = kSqrt2 * gutter + 1e-9;
  auto clamp = [](double v, int lo, int hi) { return int(std::clamp(v, double(lo), double(hi))); };
  const int r0 = clamp(std::ceil(t.y0 - reach), row_begin, row_end);
  const int r1 = clamp(std::floor(t.y1 + reach), row_begin - 1, row_end - 1);
  const int c0 = clamp(std::ceil(t.x0 - reach), 0, resolution);
  const int c1 = clamp(std::floor(t.x1 + reach), -1, resolution - 1);
  Offer offer;
  for (int r = r0; r <= r1; ++r)
    for (int c = c0; c <= c1; ++c) {
      Claim& claim = (*claims)[size_t(r) * resolution + c];
      if (gutter > 0 && claim.key >= -kInsideEps) continue;
      if (!Evaluate(t, c, r, gutter, &offer)) continue;
      claim.mapped = claim.mapped || offer.in_gutter;
      const float key = float(offer.key);
      if (key > claim.key || (key == claim.key && tri < claim.tri)) {
        claim.key = key;
        claim.tri = tri;
      }
    }
}

// Inside texels first, then gutter offers where no triangle holds the centre.
void ClaimRows(const std::vector<TexelTriangle>& tris, int resolution, int gutter, int row_begin,
               int row_end, std::vector<Claim>* claims) {
  for (int i = 0; i < int(tris.size()); ++i)
    ClaimTriangle(tris[i], i, resolution, 0, row_begin, row_end, claims);
  if (gutter <= 0) return;
  for (int i = 0; i < int(tris.size()); ++i)
    ClaimTriangle(tris[i], i, resolution, gutter, row_begin, row_end, claims);
}

// Rows are split into bands, one per thread; each band's claims are written by one thread only.
void ClaimAll(const std::vector<TexelTriangle>& tris, int resolution, int gutter,
              std::vector<Claim>* claims) {
  const int hardware = int(std::max(1u, std::thread::hardware_concurrency()));
  const int bands = std::clamp(resolution / kMinRowsPerThread, 1, std::min(hardware, 8));
  std::vector<std::thread> threads;
  int next_row = 0;
  for (int b = 0; b < bands; ++b) {
    const int begin = next_row, end = int(int64_t(resolution) * (b + 1) / bands);
    next_row = end;
    if (b + 1 == bands) {
      ClaimRows(tris, resolution, gutter, begin, end, claims);
      break;
    }
    try {
      threads.emplace_back(ClaimRows, std::cref(tris), resolution, gutter, begin, end, claims);
    } catch (const std::system_error&) {
      ClaimRows(tris, resolution, gutter, begin, end, claims);
    }
  }
  for (std::thread& t : threads) t.join();
}

}  // namespace

TexelMap BuildTexelMap(const Mesh& mesh, int resolution, int gutter) {
  TexelMap map;
  if (resolution <= 0 || resolution > kMaxResolution) return map;
  map.resolution = resolution;
  const size_t texels = size_t(resolution) * resolution;
  map.lookup.assign(texels, -1);
  if (!mesh.has_uvs()) return map;
  gutter = std::clamp(gutter, 0, resolution);  // bounds the work per triangle

  std::vector<TexelTriangle> tris;
  const int n = std::min(mesh.num_faces(), int(mesh.face_uvs.size()));
  tris.reserve(n);
  TexelTriangle t;
  for (int f = 0; f < n; ++f)
    if (MakeTexelTriangle(mesh, f, resolution, &t)) tris.push_back(t);

  std::vector<Claim> claims(texels);
  ClaimAll(tris, resolution, gutter, &claims);

  // Row-major compaction; the winning offer is recomputed, which is cheaper than storing it.
  size_t mapped = 0;
  for (const Claim& claim : claims) mapped += claim.mapped;
  map.texel.reserve(mapped);
  map.face.reserve(mapped);
  map.bary.reserve(3 * mapped);
  map.point.reserve(mapped);
  map.inside.reserve(mapped);
  Offer offer;
  for (size_t idx = 0; idx < texels; ++idx) {
    const Claim& claim = claims[idx];
    if (!claim.mapped) continue;
    const TexelTriangle& tri = tris[claim.tri];
    const int row = int(idx / resolution), col = int(idx % resolution);
    Evaluate(tri, col, row, gutter, &offer);
    const Tri& v = mesh.faces[tri.face];
    Vec3 p{0, 0, 0};
    for (int k = 0; k < 3; ++k) p += mesh.positions[v[k]] * float(offer.bary[k]);
    map.lookup[idx] = map.size();
    map.texel.push_back(int(idx));
    map.face.push_back(tri.face);
    for (double b : offer.bary) map.bary.push_back(float(b));
    map.point.push_back(p);
    const bool inside = offer.key >= -kInsideEps;
    map.inside.push_back(inside ? 1 : 0);
    map.num_inside += inside ? 1 : 0;
  }
  return map;
}

}  // namespace pb
