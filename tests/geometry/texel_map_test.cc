#include "renderer/texel_map.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "common/rng.h"
#include "renderer/uv_atlas.h"
#include "tests/geometry/atlas_test_util.h"

namespace pb {
namespace {

using fixtures::UvTriangle;

constexpr char kSpotPath[] = PB_SHARED_DIR "/meshes/spot_remeshed_nouv/spot.obj";

Vec2 InterpolateUv(const Mesh& mesh, const TexelMap& map, int i) {
  const auto uv = UvTriangle(mesh, map.face[i]);
  Vec2 q{0, 0};
  for (int k = 0; k < 3; ++k) q = q + uv[k] * map.bary[3 * i + k];
  return q;
}

Vec2 CentreOf(const TexelMap& map, int i) {
  const int R = map.resolution;
  return TexelCenterUv(map.texel[i] / R, map.texel[i] % R, R);
}

// Bookkeeping plus the per-texel promises: inside texels round-trip to their own centre,
// gutter texels map to a point of their face within `gutter` texels, and every point is the
// barycentric interpolation of its face's corners.
void ExpectConsistentMap(const Mesh& mesh, const TexelMap& map, int gutter) {
  const int R = map.resolution;
  ASSERT_EQ(map.lookup.size(), size_t(R) * R);
  const size_t n = map.texel.size();
  ASSERT_EQ(map.face.size(), n);
  ASSERT_EQ(map.bary.size(), 3 * n);
  ASSERT_EQ(map.point.size(), n);
  ASSERT_EQ(map.inside.size(), n);
  int mapped = 0;
  for (int idx : map.lookup) mapped += idx >= 0;
  EXPECT_EQ(mapped, map.size());
  int inside = 0;
  float extent = 0;
  for (const Vec3& p : mesh.positions)
    extent = std::max({extent, std::abs(p.x), std::abs(p.y), std::abs(p.z)});
  for (int i = 0; i < map.size(); ++i) {
    ASSERT_EQ(map.lookup[map.texel[i]], i);
    if (i > 0) {
      ASSERT_GT(map.texel[i], map.texel[i - 1]);
    }
    ASSERT_TRUE(map.face[i] >= 0 && map.face[i] < mesh.num_faces());
    float sum = 0;
    for (int k = 0; k < 3; ++k) {
      EXPECT_GE(map.bary[3 * i + k], 0);
      sum += map.bary[3 * i + k];
    }
    EXPECT_NEAR(sum, 1, 1e-5);
    const Tri& t = mesh.faces[map.face[i]];
    Vec3 p{0, 0, 0};
    for (int k = 0; k < 3; ++k) p += mesh.positions[t[k]] * map.bary[3 * i + k];
    EXPECT_NEAR(map.point[i].x, p.x, 1e-5 * extent);
    EXPECT_NEAR(map.point[i].y, p.y, 1e-5 * extent);
    EXPECT_NEAR(map.point[i].z, p.z, 1e-5 * extent);

    const Vec2 q = InterpolateUv(mesh, map, i), c = CentreOf(map, i);
    if (map.inside[i]) {
      ++inside;
      EXPECT_NEAR(q.x, c.x, 1e-5);
      EXPECT_NEAR(q.y, c.y, 1e-5);
    } else {
      // The centre is within Chebyshev distance `gutter` of the face, so its nearest point is
      // within sqrt(2) * gutter.
      EXPECT_LE(std::hypot(q.x - c.x, q.y - c.y), std::sqrt(2.0) * gutter / R + 1e-6);
    }
  }
  EXPECT_EQ(inside, map.num_inside);
  if (gutter == 0) {
    EXPECT_EQ(map.size(), map.num_inside);
  }
}

// Samples UVs inside random triangles and checks that all four bilinear taps are mapped.
void ExpectBilinearFootprintsMapped(const Mesh& mesh, const TexelMap& map, int samples) {
  const int R = map.resolution;
  Rng rng(7);
  int failures = 0;
  for (int s = 0; s < samples; ++s) {
    const int f = rng.UniformInt(0, mesh.num_faces() - 1);
    double a = rng.Uniform(), b = rng.Uniform();
    if (a + b > 1) a = 1 - a, b = 1 - b;
    const auto uv = UvTriangle(mesh, f);
    const double u = uv[0].x + a * (uv[1].x - uv[0].x) + b * (uv[2].x - uv[0].x);
    const double v = uv[0].y + a * (uv[1].y - uv[0].y) + b * (uv[2].y - uv[0].y);
    const double x = u * R - 0.5, y = (1 - v) * R - 0.5;
    const int c0 = int(std::floor(x)), r0 = int(std::floor(y));
    for (int r = r0; r <= r0 + 1; ++r)
      for (int c = c0; c <= c0 + 1; ++c) {
        const int rc = std::clamp(r, 0, R - 1), cc = std::clamp(c, 0, R - 1);
        if (map.lookup[size_t(rc) * R + cc] < 0 && ++failures < 5)
          ADD_FAILURE() << "tap (" << rc << ", " << cc << ") of uv (" << u << ", " << v
                        << ") in face " << f << " is unmapped";
      }
  }
  EXPECT_EQ(failures, 0);
}

Mesh AtlasedIcosphere(int subdivisions) {
  Mesh mesh = fixtures::Icosphere(subdivisions);
  AtlasOptions options;
  options.resolution = 256;
  BuildUvAtlas(mesh, options);
  return mesh;
}

// One triangle whose positions equal its UVs, so surface points are checkable by hand.
Mesh UvPlane(std::vector<Vec2> uvs, std::vector<Tri> faces) {
  Mesh mesh;
  for (const Vec2& uv : uvs) mesh.positions.push_back({uv.x, uv.y, 0});
  mesh.faces = faces;
  mesh.uvs = std::move(uvs);
  mesh.face_uvs = std::move(faces);
  return mesh;
}

TEST(TexelMap, FullSquareMapsEveryTexelInside) {
  const Mesh mesh = UvPlane({{0, 0}, {1, 0}, {1, 1}, {0, 1}}, {{0, 1, 2}, {0, 2, 3}});
  const int R = 32;
  const TexelMap map = BuildTexelMap(mesh, R, 2);
  ExpectConsistentMap(mesh, map, 2);
  EXPECT_EQ(map.size(), R * R);
  EXPECT_EQ(map.num_inside, R * R);
  for (int i = 0; i < map.size(); ++i) {
    const Vec2 c = CentreOf(map, i);
    EXPECT_NEAR(map.point[i].x, c.x, 1e-6);
    EXPECT_NEAR(map.point[i].y, c.y, 1e-6);
  }
}

TEST(TexelMap, HalfSquareCountsMatchTheLattice) {
  // Lower-left half, hypotenuse pushed out by a quarter texel so no centre is a tie: centre
  // (row r, col c) is inside when c <= r, and its Chebyshev distance to the triangle is
  // (c - r - 1/4) / 2, so gutter 2 adds the bands c - r = 1..4.
  const int N = 64;
  const float far = 1 + 0.25f / N;
  const Mesh mesh = UvPlane({{0, 0}, {far, 0}, {0, far}}, {{0, 1, 2}});
  const TexelMap inside_only = BuildTexelMap(mesh, N, 0);
  ExpectConsistentMap(mesh, inside_only, 0);
  EXPECT_EQ(inside_only.num_inside, N * (N + 1) / 2);
  EXPECT_EQ(inside_only.size(), N * (N + 1) / 2);

  const TexelMap map = BuildTexelMap(mesh, N, 2);
  ExpectConsistentMap(mesh, map, 2);
  EXPECT_EQ(map.num_inside, N * (N + 1) / 2);
  EXPECT_EQ(map.size() - map.num_inside, 4 * N - 10);
  for (int i = 0; i < map.size(); ++i) {
    const int r = map.texel[i] / N, c = map.texel[i] % N;
    EXPECT_EQ(bool(map.inside[i]), c <= r);
    if (map.inside[i]) continue;
    // Nearest point: the foot on the hypotenuse, where vertex (0, 0) has no weight.
    const Vec2 centre = TexelCenterUv(r, c, N);
    const Vec2 foot = centre + Vec2{1, 1} * ((far - centre.x - centre.y) * 0.5f);
    const Vec2 q = InterpolateUv(mesh, map, i);
    EXPECT_NEAR(q.x, foot.x, 1e-6);
    EXPECT_NEAR(q.y, foot.y, 1e-6);
    EXPECT_NEAR(map.bary[3 * i], 0, 1e-6);
  }
}

TEST(TexelMap, AtlasedIcosphereRoundTripsAndCoversBilinearTaps) {
  const Mesh mesh = AtlasedIcosphere(3);
  for (int gutter : {0, 1, 2, 4}) {
    SCOPED_TRACE("gutter " + std::to_string(gutter));
    const TexelMap map = BuildTexelMap(mesh, 256, gutter);
    ExpectConsistentMap(mesh, map, gutter);
    EXPECT_GT(map.num_inside, 0);
    if (gutter >= 1) ExpectBilinearFootprintsMapped(mesh, map, 20000);
  }
}

// Exact L-infinity distance from p to segment ab: the max of two convex piecewise-linear
// functions of the segment parameter, minimal at an endpoint, a kink or a crossing.
double ChebyshevToSegment(Vec2 p, Vec2 a, Vec2 b) {
  const double ex = b.x - a.x, ey = b.y - a.y, dx = a.x - p.x, dy = a.y - p.y;
  std::vector<double> ts = {0, 1};
  if (ex != 0) ts.push_back(-dx / ex);
  if (ey != 0) ts.push_back(-dy / ey);
  if (ex != ey) ts.push_back(-(dx - dy) / (ex - ey));
  if (ex != -ey) ts.push_back(-(dx + dy) / (ex + ey));
  double best = std::numeric_limits<double>::infinity();
  for (double t : ts) {
    if (t < 0 || t > 1) continue;
    best = std::min(best, std::max(std::abs(dx + t * ex), std::abs(dy + t * ey)));
  }
  return best;
}

double EuclidToSegment(Vec2 p, Vec2 a, Vec2 b) {
  const double ex = b.x - a.x, ey = b.y - a.y;
  const double t =
      std::clamp(((p.x - a.x) * ex + (p.y - a.y) * ey) / (ex * ex + ey * ey), 0.0, 1.0);
  return std::hypot(a.x + t * ex - p.x, a.y + t * ey - p.y);
}

// Signed distance of p inside triangle t (positive inside), by edge lines.
double InsideDepth(Vec2 p, const std::array<Vec2, 3>& t) {
  const double sign = fixtures::SignedArea(t) > 0 ? 1 : -1;
  double depth = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    const Vec2 a = t[k], b = t[(k + 1) % 3];
    const double cross = double(b.x - a.x) * (p.y - a.y) - double(b.y - a.y) * (p.x - a.x);
    depth = std::min(depth, sign * cross / std::hypot(b.x - a.x, b.y - a.y));
  }
  return depth;
}

TEST(TexelMap, MatchesBruteForceClassification) {
  const Mesh mesh = AtlasedIcosphere(1);
  const int R = 64, gutter = 2;
  const TexelMap map = BuildTexelMap(mesh, R, gutter);
  ExpectConsistentMap(mesh, map, gutter);
  constexpr double kMargin = 1e-3;  // texels; closer calls are left to either answer
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < R; ++c) {
      const Vec2 p{float(c), float(r)};  // texel space: centres on integers
      double depth = -std::numeric_limits<double>::infinity();
      double cheb = std::numeric_limits<double>::infinity();
      double euclid = std::numeric_limits<double>::infinity();
      for (int f = 0; f < mesh.num_faces(); ++f) {
        auto t = UvTriangle(mesh, f);
        for (Vec2& q : t) q = {q.x * R - 0.5f, (1 - q.y) * R - 0.5f};
        const double d = InsideDepth(p, t);
        depth = std::max(depth, d);
        for (int k = 0; k < 3; ++k) {
          cheb = std::min(cheb, d > 0 ? 0 : ChebyshevToSegment(p, t[k], t[(k + 1) % 3]));
          euclid = std::min(euclid, d > 0 ? 0 : EuclidToSegment(p, t[k], t[(k + 1) % 3]));
        }
      }
      const int idx = map.lookup[r * R + c];
      if (depth > kMargin) {
        ASSERT_GE(idx, 0);
        EXPECT_TRUE(map.inside[idx]) << r << "," << c;
      } else if (depth < -kMargin) {
        if (cheb < gutter - kMargin) {
          ASSERT_GE(idx, 0) << r << "," << c;
          EXPECT_FALSE(map.inside[idx]);
          // Nearest chart point: as far as the nearest triangle, no farther.
          const Vec2 q = InterpolateUv(mesh, map, idx);
          EXPECT_NEAR(std::hypot(q.x * R - 0.5f - p.x, (1 - q.y) * R - 0.5f - p.y), euclid, 1e-3);
        } else if (cheb > gutter + kMargin) {
          EXPECT_LT(idx, 0) << r << "," << c;
        }
      }
    }
}

TEST(TexelMap, SpotAtlasAtFullResolution) {
  auto loaded = LoadMesh(kSpotPath);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  Mesh mesh = *std::move(loaded);
  BuildUvAtlas(mesh);
  const TexelMap map = BuildTexelMap(mesh, 1024, 2);
  ExpectConsistentMap(mesh, map, 2);
  ExpectBilinearFootprintsMapped(mesh, map, 50000);
  // Inside texels cover the UV area up to lattice error.
  double area = 0;
  for (int f = 0; f < mesh.num_faces(); ++f)
    area += std::abs(fixtures::SignedArea(UvTriangle(mesh, f)));
  EXPECT_NEAR(map.num_inside / (1024.0 * 1024.0), area, 0.02 * area);
}

TEST(TexelMap, OverlappingUvsClaimEachTexelOnce) {
  Mesh mesh = UvPlane({{0.1f, 0.1f}, {0.9f, 0.2f}, {0.3f, 0.8f}}, {{0, 1, 2}});
  const TexelMap single = BuildTexelMap(mesh, 64, 1);
  mesh.positions.push_back({5, 5, 5});
  mesh.faces.push_back({3, 1, 2});
  mesh.face_uvs.push_back({0, 1, 2});
  const TexelMap both = BuildTexelMap(mesh, 64, 1);
  ExpectConsistentMap(mesh, both, 1);
  EXPECT_EQ(both.num_inside, single.num_inside);
  EXPECT_EQ(both.texel, single.texel);
  const TexelMap again = BuildTexelMap(mesh, 64, 1);
  EXPECT_EQ(again.face, both.face);
  EXPECT_EQ(again.bary, both.bary);
}

TEST(TexelMap, BadInputsGiveEmptyMaps) {
  EXPECT_EQ(BuildTexelMap(fixtures::Grid(2), 0).resolution, 0);
  EXPECT_EQ(BuildTexelMap(fixtures::Grid(2), -5).size(), 0);

  const TexelMap no_uvs = BuildTexelMap(fixtures::Grid(2), 16);
  EXPECT_EQ(no_uvs.size(), 0);
  EXPECT_EQ(no_uvs.lookup, std::vector<int>(256, -1));

  Mesh broken = UvPlane({{0, 0}, {1, 0}, {0, 1}}, {{0, 1, 2}});
  broken.face_uvs[0] = {0, 1, 7};
  EXPECT_EQ(BuildTexelMap(broken, 16).size(), 0);

  // Absurd UVs and gutters are ignored or bounded rather than overflowing.
  Mesh far = UvPlane({{0, 0}, {1e30f, 0}, {0, std::nanf("")}}, {{0, 1, 2}});
  EXPECT_EQ(BuildTexelMap(far, 16, 1 << 30).size(), 0);
  const Mesh half = UvPlane({{0, 0}, {1, 0}, {0, 1}}, {{0, 1, 2}});
  EXPECT_EQ(BuildTexelMap(half, 16, 1 << 30).size(), 16 * 16);
}

}  // namespace
}  // namespace pb
