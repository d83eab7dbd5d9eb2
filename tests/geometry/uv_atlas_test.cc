#include "renderer/uv_atlas.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <iostream>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "tests/geometry/atlas_test_util.h"

namespace pb {
namespace {

using fixtures::SignedArea;
using fixtures::UvTriangle;

constexpr double kPi = 3.14159265358979323846;
constexpr char kSpotPath[] = PB_SHARED_DIR "/meshes/spot_remeshed_nouv/spot.obj";

// Largest and smallest singular value of the linear map from face f's 3D triangle to its UV
// triangle. An orthographic chart projection at global scale s has singular values s and
// s * cos(angle to the chart normal).
std::pair<double, double> SingularValues(const Mesh& mesh, int f) {
  const Tri& t = mesh.faces[f];
  const Vec3 e1 = mesh.positions[t[1]] - mesh.positions[t[0]];
  const Vec3 e2 = mesh.positions[t[2]] - mesh.positions[t[0]];
  const auto uv = UvTriangle(mesh, f);
  // e1, e2 in an orthonormal frame of the face plane: (|e1|, 0) and (p, q).
  const double l1 = Length(e1);
  const double p = Dot(e2, e1) / l1;
  const double q = Length(Cross(e1, e2)) / l1;
  const double f1x = uv[1].x - uv[0].x, f1y = uv[1].y - uv[0].y;
  const double f2x = uv[2].x - uv[0].x, f2y = uv[2].y - uv[0].y;
  // M = [f1 f2] * inverse([[l1, p], [0, q]]).
  const double a = f1x / l1, c = f1y / l1;
  const double b = (f2x - a * p) / q, d = (f2y - c * p) / q;
  const double s1 = a * a + b * b + c * c + d * d;
  const double det = a * d - b * c;
  const double root = std::sqrt(std::max(0.0, s1 * s1 / 4 - det * det));
  return {std::sqrt(s1 / 2 + root), std::sqrt(std::max(0.0, s1 / 2 - root))};
}

// Every property the atlas promises, checked on its output.
void ExpectValidAtlas(const Mesh& before, const Mesh& mesh, const AtlasOptions& options,
                      const AtlasStats& stats) {
  ASSERT_EQ(mesh.positions.size(), before.positions.size());
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    ASSERT_EQ(mesh.positions[i].x, before.positions[i].x);
    ASSERT_EQ(mesh.positions[i].y, before.positions[i].y);
    ASSERT_EQ(mesh.positions[i].z, before.positions[i].z);
  }
  ASSERT_EQ(mesh.faces, before.faces);
  ASSERT_EQ(mesh.face_uvs.size(), mesh.faces.size());
  for (const Tri& t : mesh.face_uvs)
    for (int k : t) ASSERT_TRUE(k >= 0 && k < int(mesh.uvs.size()));

  // Inside the unit square, with the gutter kept free along the border too.
  const double pad = double(options.gutter_texels) / options.resolution;
  for (const Vec2& uv : mesh.uvs) {
    EXPECT_GE(uv.x, pad - 1e-6);
    EXPECT_LE(uv.x, 1 - pad + 1e-6);
    EXPECT_GE(uv.y, pad - 1e-6);
    EXPECT_LE(uv.y, 1 - pad + 1e-6);
  }
  EXPECT_FALSE(UvTrianglesOverlap(mesh));

  int num_charts = 0;
  const std::vector<int> chart = fixtures::UvCharts(mesh, &num_charts);
  EXPECT_EQ(stats.charts, num_charts);
  // Each chart keeps a gutter on every side, so two charts are at least two gutters apart.
  const double gap = 2 * pad;
  EXPECT_GE(fixtures::MinDistanceBetweenCharts(mesh, chart, 2 * gap), gap * (1 - 1e-4));

  // Orthographic projection, one density: the largest singular value is the same global
  // scale on every face, the smallest at least cos(max angle) of it, and no face is flipped.
  const double min_cos = std::cos(options.max_chart_angle_deg * kPi / 180);
  double scale_lo = 1e30, scale_hi = 0, area_3d = 0, area_uv = 0;
  double ratio_lo = 1e30, ratio_hi = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Tri& t = mesh.faces[f];
    const double a3 = 0.5 * Length(Cross(mesh.positions[t[1]] - mesh.positions[t[0]],
                                         mesh.positions[t[2]] - mesh.positions[t[0]]));
    const double auv = SignedArea(UvTriangle(mesh, f));
    area_uv += std::abs(auv);
    if (a3 < 1e-12) continue;
    EXPECT_GT(auv, 0) << "face " << f << " is flipped";
    area_3d += a3;
    ratio_lo = std::min(ratio_lo, auv / a3);
    ratio_hi = std::max(ratio_hi, auv / a3);
    const auto [s_max, s_min] = SingularValues(mesh, f);
    scale_lo = std::min(scale_lo, s_max);
    scale_hi = std::max(scale_hi, s_max);
    EXPECT_GE(s_min / s_max, min_cos - 1e-3) << "face " << f;
  }
  EXPECT_NEAR(scale_lo / scale_hi, 1, 2e-3);
  EXPECT_LE(ratio_hi / ratio_lo, 1 / min_cos * (1 + 1e-3));

  EXPECT_NEAR(stats.utilization, area_uv, 1e-4);
  EXPECT_GT(stats.utilization, 0);
  EXPECT_LT(stats.utilization, 1);
  const double global = area_uv / area_3d;
  EXPECT_NEAR(stats.min_stretch, ratio_lo / global, 1e-3);
  EXPECT_NEAR(stats.max_stretch, ratio_hi / global, 1e-3);
  EXPECT_LE(stats.min_stretch, 1 + 1e-4);
  EXPECT_GE(stats.max_stretch, 1 - 1e-4);
}

AtlasStats BuildAndCheck(Mesh& mesh, const AtlasOptions& options, const std::string& name) {
  const Mesh before = mesh;
  const AtlasStats stats = BuildUvAtlas(mesh, options);
  ExpectValidAtlas(before, mesh, options, stats);
  std::cout << name << ": " << mesh.num_faces() << " faces, " << stats.charts
            << " charts, utilization " << stats.utilization << ", stretch " << stats.min_stretch
            << ".." << stats.max_stretch << "\n";
  ::testing::Test::RecordProperty(name + "_charts", stats.charts);
  ::testing::Test::RecordProperty(name + "_utilization", std::to_string(stats.utilization));
  return stats;
}

TEST(UvAtlas, FlatGridIsOneUndistortedChartFillingTheSquare) {
  Mesh mesh = fixtures::Grid(10);
  AtlasOptions options;
  const AtlasStats stats = BuildAndCheck(mesh, options, "grid");
  EXPECT_EQ(stats.charts, 1);
  EXPECT_NEAR(stats.min_stretch, 1, 1e-4);
  EXPECT_NEAR(stats.max_stretch, 1, 1e-4);
  // A square chart scaled to the square minus the border gutter.
  const double side = 1 - 2.0 * options.gutter_texels / options.resolution;
  EXPECT_NEAR(stats.utilization, side * side, 1e-4);
}

TEST(UvAtlas, CubeSidesAreSeparateChartsBelowFortyFiveDegrees) {
  // No plane is within 40 degrees of two perpendicular sides, and each side is flat.
  Mesh mesh = fixtures::Cube(4);
  AtlasOptions options;
  options.max_chart_angle_deg = 40;
  const AtlasStats stats = BuildAndCheck(mesh, options, "cube");
  EXPECT_EQ(stats.charts, 6);
  EXPECT_NEAR(stats.min_stretch, 1, 1e-4);
  EXPECT_NEAR(stats.max_stretch, 1, 1e-4);
}

TEST(UvAtlas, IcosphereNeedsSeveralCharts) {
  Mesh mesh = fixtures::Icosphere(4);
  const AtlasStats stats = BuildAndCheck(mesh, {}, "icosphere");
  // A 60 degree normal cone covers a quarter of the sphere's directions at most.
  EXPECT_GE(stats.charts, 4);
}

TEST(UvAtlas, Torus) {
  Mesh mesh = fixtures::Torus(64, 24, 1.f, 0.35f);
  BuildAndCheck(mesh, {}, "torus");
}

TEST(UvAtlas, SpiralRampIsSplitWhereItsProjectionOverlapsItself) {
  Mesh mesh = fixtures::SpiralRamp(2.5f, 48, 0.2f);
  const AtlasStats stats = BuildAndCheck(mesh, {}, "spiral");
  // All normals fit one cone, but one plane cannot hold more than one turn.
  EXPECT_GE(stats.charts, 2);
}

void ExpectChartsWithinParts(const Mesh& mesh) {
  ASSERT_EQ(mesh.face_labels.size(), mesh.faces.size());
  int num_charts = 0;
  const std::vector<int> chart = fixtures::UvCharts(mesh, &num_charts);
  std::map<int, int> label_of_chart;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const auto it = label_of_chart.emplace(chart[f], mesh.face_labels[f]).first;
    EXPECT_EQ(it->second, mesh.face_labels[f]) << "chart " << chart[f] << " spans two parts";
  }
}

TEST(UvAtlas, MultiPartChartsNeverSpanParts) {
  Mesh mesh = fixtures::MultiPart();
  const AtlasStats stats = BuildAndCheck(mesh, {}, "multipart");
  ExpectChartsWithinParts(mesh);
  EXPECT_GE(stats.charts, 4);
}

TEST(UvAtlas, BuiltinCreature) {
  auto loaded = LoadMesh("builtin:creature");
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  Mesh mesh = *std::move(loaded);
  BuildAndCheck(mesh, {}, "creature");
  ExpectChartsWithinParts(mesh);  // the parts are separate closed meshes
}

TEST(UvAtlas, WideGutterAtLowResolution) {
  Mesh mesh = fixtures::Torus(32, 12, 1.f, 0.4f);
  AtlasOptions options;
  options.resolution = 256;
  options.gutter_texels = 8;
  BuildAndCheck(mesh, options, "torus_wide_gutter");
}

TEST(UvAtlas, SpotRemeshedWithoutUvs) {
  auto loaded = LoadMesh(kSpotPath);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  Mesh mesh = *std::move(loaded);
  ASSERT_EQ(mesh.num_faces(), 23062);
  const AtlasStats stats = BuildAndCheck(mesh, {}, "spot");
  // Loose floor against packing regressions: the gutters and rectangles cost about half.
  EXPECT_GT(stats.utilization, 0.3);
}

TEST(UvAtlas, ReplacesOverlappingUvs) {
  Mesh mesh = fixtures::Icosphere(2);
  mesh.uvs = {{0.1f, 0.1f}, {0.9f, 0.1f}, {0.5f, 0.9f}};
  mesh.face_uvs.assign(mesh.faces.size(), Tri{0, 1, 2});
  ASSERT_TRUE(UvTrianglesOverlap(mesh));
  BuildAndCheck(mesh, {}, "reatlas");
}

TEST(UvAtlas, TriangleSoupIsWeldedByPosition) {
  const Mesh grid = fixtures::Grid(6);
  Mesh soup;
  for (const Tri& f : grid.faces) {
    const int base = int(soup.positions.size());
    for (int k : f) soup.positions.push_back(grid.positions[k]);
    soup.faces.push_back({base, base + 1, base + 2});
  }
  const AtlasStats stats = BuildAndCheck(soup, {}, "soup");
  EXPECT_EQ(stats.charts, 1);
}

TEST(UvAtlas, DegenerateFaceJoinsAChart) {
  Mesh mesh = fixtures::Grid(4);
  mesh.faces.push_back({0, 1, 1});  // repeated index, zero area, shares edge 0-1
  const AtlasStats stats = BuildUvAtlas(mesh);
  EXPECT_EQ(stats.charts, 1);
  EXPECT_FALSE(UvTrianglesOverlap(mesh));
  int num_charts = 0;
  fixtures::UvCharts(mesh, &num_charts);
  EXPECT_EQ(num_charts, 1);
}

TEST(UvAtlas, EmptyAndInvalidMeshesDoNotCrash) {
  Mesh empty;
  const AtlasStats none = BuildUvAtlas(empty);
  EXPECT_EQ(none.charts, 0);
  EXPECT_TRUE(empty.face_uvs.empty());

  Mesh bad = fixtures::Grid(2);
  bad.faces.push_back({0, 1, 99});  // index out of range
  bad.positions[8].x = std::nanf("");
  const AtlasStats stats = BuildUvAtlas(bad);
  ASSERT_EQ(bad.face_uvs.size(), bad.faces.size());
  for (const Tri& t : bad.face_uvs)
    for (int k : t) ASSERT_TRUE(k >= 0 && k < int(bad.uvs.size()));
  for (const Vec2& uv : bad.uvs) {
    EXPECT_TRUE(uv.x >= 0 && uv.x <= 1 && uv.y >= 0 && uv.y <= 1);
  }
  EXPECT_GE(stats.charts, 1);
  EXPECT_FALSE(UvTrianglesOverlap(bad));
}

// --- UvTrianglesOverlap on hand-made configurations ---

Mesh TwoTriangles(std::array<Vec2, 3> a, std::array<Vec2, 3> b) {
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.faces = {{0, 1, 2}, {3, 4, 5}};
  mesh.uvs = {a[0], a[1], a[2], b[0], b[1], b[2]};
  mesh.face_uvs = {{0, 1, 2}, {3, 4, 5}};
  return mesh;
}

TEST(UvTrianglesOverlap, SharedEdgeOrVertexDoesNotCount) {
  EXPECT_FALSE(
      UvTrianglesOverlap(TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{1, 0}, {1, 1}, {0, 1}}})));
  EXPECT_FALSE(
      UvTrianglesOverlap(TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{1, 0}, {2, 0}, {2, 1}}})));
  // Touching along part of an edge (a T-junction) is no overlap either.
  EXPECT_FALSE(UvTrianglesOverlap(
      TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{0.5f, 0}, {0.7f, -1}, {0.9f, 0}}})));
}

TEST(UvTrianglesOverlap, DetectsCrossingContainmentAndFolds) {
  // Edges cross.
  EXPECT_TRUE(UvTrianglesOverlap(
      TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{0.2f, 0.2f}, {1, 1}, {-1, 1}}})));
  // One inside the other: no edges cross at all.
  EXPECT_TRUE(UvTrianglesOverlap(
      TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{0.1f, 0.1f}, {0.3f, 0.1f}, {0.1f, 0.3f}}})));
  // Identical triangles, and the same one with opposite winding.
  EXPECT_TRUE(
      UvTrianglesOverlap(TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{0, 0}, {1, 0}, {0, 1}}})));
  EXPECT_TRUE(
      UvTrianglesOverlap(TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{0, 0}, {0, 1}, {1, 0}}})));
  // A neighbour folded back over the shared edge.
  EXPECT_TRUE(UvTrianglesOverlap(
      TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{1, 0}, {0.2f, 0.2f}, {0, 1}}})));
  // A shallow penetration, well above float noise.
  EXPECT_TRUE(UvTrianglesOverlap(
      TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{0.999f, 0}, {2, 0}, {2, 1}}})));
}

TEST(UvTrianglesOverlap, ZeroAreaTrianglesNeverOverlap) {
  EXPECT_FALSE(UvTrianglesOverlap(
      TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{-1, 0.2f}, {2, 0.2f}, {0.5f, 0.2f}}})));
  EXPECT_FALSE(UvTrianglesOverlap(
      TwoTriangles({{{0, 0}, {1, 0}, {0, 1}}}, {{{0.2f, 0.2f}, {0.2f, 0.2f}, {0.2f, 0.2f}}})));
}

TEST(UvTrianglesOverlap, MeshWithoutUvsHasNoOverlap) {
  EXPECT_FALSE(UvTrianglesOverlap(fixtures::Grid(3)));
}

TEST(UvTrianglesOverlap, FindsOverlapPlantedInALargeAtlas) {
  auto loaded = LoadMesh(kSpotPath);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  Mesh mesh = *std::move(loaded);
  BuildUvAtlas(mesh);
  ASSERT_FALSE(UvTrianglesOverlap(mesh));

  // Move one UV vertex of a face a little past the opposite edge: the face folds over its
  // neighbour across that edge (one that shares the edge's UVs, i.e. in the same chart).
  auto has = [](const Tri& t, int k) { return t[0] == k || t[1] == k || t[2] == k; };
  auto edge_is_interior = [&](int f) {
    for (int g = 0; g < mesh.num_faces(); ++g)
      if (g != f && has(mesh.face_uvs[g], mesh.face_uvs[f][1]) &&
          has(mesh.face_uvs[g], mesh.face_uvs[f][2]))
        return true;
    return false;
  };
  int f = mesh.num_faces() - 1;
  while (!edge_is_interior(f)) --f;
  const Tri t = mesh.face_uvs[f];
  Mesh folded = mesh;
  const Vec2 a = mesh.uvs[t[0]], b = mesh.uvs[t[1]], c = mesh.uvs[t[2]];
  const Vec2 mid = (b + c) * 0.5f;
  folded.uvs.push_back(mid + (mid - a) * 0.3f);
  folded.face_uvs[f][0] = int(folded.uvs.size()) - 1;
  EXPECT_TRUE(UvTrianglesOverlap(folded));

  // Or give two faces far apart the same UV triangle.
  Mesh duplicated = mesh;
  duplicated.face_uvs[0] = duplicated.face_uvs[f];
  EXPECT_TRUE(UvTrianglesOverlap(duplicated));
}

}  // namespace
}  // namespace pb
