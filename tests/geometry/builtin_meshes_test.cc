#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "renderer/mesh.h"
#include "tests/geometry/mesh_test_util.h"

namespace pb {
namespace {

using mesh_test::AnalyzeEdges;
using mesh_test::EdgeReport;
using mesh_test::LabelBounds;
using mesh_test::SignedVolume;
using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;

const std::vector<std::string> kParts = {
    "body", "head", "leg_front_left", "leg_front_right", "leg_back_left", "leg_back_right", "tail"};
enum Part { kBody, kHead, kFrontLeft, kFrontRight, kBackLeft, kBackRight, kTail };

Mesh MustLoad(const std::string& spec) {
  absl::StatusOr<Mesh> mesh = LoadMesh(spec);
  EXPECT_TRUE(mesh.ok()) << mesh.status();
  return mesh.ok() ? *std::move(mesh) : Mesh();
}

void ExpectClosed(const Mesh& mesh) {
  const EdgeReport edges = AnalyzeEdges(mesh);
  EXPECT_GT(edges.edges, 0);
  EXPECT_EQ(edges.not_two_faces, 0);
  EXPECT_EQ(edges.same_direction, 0);
  EXPECT_EQ(edges.mixed_labels, 0);
}

int Euler(const Mesh& mesh) {
  return int(mesh.positions.size()) - AnalyzeEdges(mesh).edges + mesh.num_faces();
}

Vec3 Centre(const Mesh& mesh, int label) {
  Vec3 lo, hi;
  LabelBounds(mesh, label, &lo, &hi);
  return (lo + hi) * 0.5f;
}

Vec3 Extent(const Mesh& mesh, int label) {
  Vec3 lo, hi;
  LabelBounds(mesh, label, &lo, &hi);
  return hi - lo;
}

TEST(BuiltinSphereTest, ClosedUnitSphere) {
  for (int subdiv : {0, 2, 4}) {
    SCOPED_TRACE(subdiv);
    const Mesh mesh = MustLoad(absl::StrCat("builtin:sphere?subdiv=", subdiv));
    EXPECT_EQ(mesh.num_faces(), 20 << (2 * subdiv));
    ExpectClosed(mesh);
    EXPECT_EQ(Euler(mesh), 2);
    for (const Vec3& p : mesh.positions) EXPECT_NEAR(Length(p), 1.f, 1e-5f);
    EXPECT_GT(SignedVolume(mesh), 0);
    EXPECT_FALSE(mesh.has_uvs());
  }
  // An inscribed polyhedron: a little under the ball's volume, closer with more subdivision.
  const double volume = SignedVolume(MustLoad("builtin:sphere?subdiv=4"));
  EXPECT_LT(volume, 4 * kPi / 3);
  EXPECT_GT(volume, 0.99 * 4 * kPi / 3);
  EXPECT_EQ(MustLoad("builtin:sphere").source, "builtin:sphere");
}

TEST(BuiltinCubeTest, ClosedCubeOfVolumeEight) {
  const Mesh cube = MustLoad("builtin:cube");
  EXPECT_EQ(cube.num_faces(), 12);
  EXPECT_EQ(cube.positions.size(), 8u);
  ExpectClosed(cube);
  EXPECT_NEAR(SignedVolume(cube), 8, 1e-5);

  const Mesh fine = MustLoad("builtin:cube?subdiv=3");
  EXPECT_EQ(fine.num_faces(), 6 * 9 * 2);
  ExpectClosed(fine);
  EXPECT_EQ(Euler(fine), 2);
  EXPECT_NEAR(SignedVolume(fine), 8, 1e-4);
  for (int f = 0; f < fine.num_faces(); ++f) {
    // Every face lies on a side of [-1, 1]^3 and faces outwards.
    const Vec3 n = FaceNormal(fine, f);
    const Vec3 c = (fine.positions[fine.faces[f][0]] + fine.positions[fine.faces[f][1]] +
                    fine.positions[fine.faces[f][2]]) /
                   3;
    EXPECT_NEAR(Dot(n, c), 1.f, 1e-5f);
  }
}

TEST(BuiltinCreatureTest, SevenClosedLabelledParts) {
  const Mesh mesh = MustLoad("builtin:creature?seed=7");
  EXPECT_EQ(mesh.label_names, kParts);
  ASSERT_EQ(mesh.face_labels.size(), mesh.faces.size());
  EXPECT_GE(mesh.num_faces(), 2000);
  EXPECT_LE(mesh.num_faces(), 6000);
  ExpectClosed(mesh);  // includes: both faces of every edge carry the same part label
  for (int part = 0; part < int(kParts.size()); ++part) {
    SCOPED_TRACE(kParts[part]);
    EXPECT_GT(std::count(mesh.face_labels.begin(), mesh.face_labels.end(), part), 0);
    EXPECT_GT(SignedVolume(mesh, part), 0);  // outward winding
  }
  EXPECT_FALSE(mesh.has_uvs());
}

TEST(BuiltinCreatureTest, StandsOnItsLegsFacingPlusZ) {
  for (int seed : {0, 7, 42, 1234}) {
    SCOPED_TRACE(seed);
    const Mesh mesh = MustLoad(absl::StrCat("builtin:creature?seed=", seed));
    Vec3 lo, hi, body_lo, body_hi;
    LabelBounds(mesh, -1, &lo, &hi);
    LabelBounds(mesh, kBody, &body_lo, &body_hi);
    for (int leg : {kFrontLeft, kFrontRight, kBackLeft, kBackRight}) {
      Vec3 leg_lo, leg_hi;
      LabelBounds(mesh, leg, &leg_lo, &leg_hi);
      EXPECT_NEAR(leg_lo.y, lo.y, 0.02f * (hi.y - lo.y));  // the feet are the lowest points
      EXPECT_LT(leg_lo.y, body_lo.y);
      EXPECT_GT(Extent(mesh, leg).y, Extent(mesh, leg).x);  // legs are upright
    }
    const Vec3 body = Centre(mesh, kBody);
    EXPECT_GT(Centre(mesh, kHead).z, body.z);
    EXPECT_GT(Centre(mesh, kHead).y, body.y);
    EXPECT_LT(Centre(mesh, kTail).z, body.z);
    EXPECT_GT(Centre(mesh, kFrontLeft).z, body.z);
    EXPECT_LT(Centre(mesh, kBackLeft).z, body.z);
    // Facing +z with +y up, the creature's left is +x.
    EXPECT_GT(Centre(mesh, kFrontLeft).x, 0);
    EXPECT_LT(Centre(mesh, kFrontRight).x, 0);
    EXPECT_GT(Centre(mesh, kBackLeft).x, 0);
    EXPECT_LT(Centre(mesh, kBackRight).x, 0);
    EXPECT_GT(Extent(mesh, kBody).z, Extent(mesh, kBody).x);  // long along the head direction
  }
}

TEST(BuiltinCreatureTest, SeedDeterminesProportions) {
  const Mesh a = MustLoad("builtin:creature?seed=7");
  const Mesh b = MustLoad("builtin:creature?seed=7");
  ASSERT_EQ(a.positions.size(), b.positions.size());
  for (size_t i = 0; i < a.positions.size(); ++i) {
    EXPECT_EQ(a.positions[i].x, b.positions[i].x);
    EXPECT_EQ(a.positions[i].y, b.positions[i].y);
    EXPECT_EQ(a.positions[i].z, b.positions[i].z);
  }
  EXPECT_EQ(a.faces, b.faces);
  EXPECT_EQ(a.face_labels, b.face_labels);

  // Different seeds change the measured proportions (not just noise).
  const auto proportions = [](const Mesh& m) {
    return std::vector<float>{Extent(m, kBody).z, Extent(m, kBody).x, Extent(m, kHead).x,
                              Extent(m, kFrontLeft).y, Extent(m, kTail).z};
  };
  const std::vector<float> pa = proportions(a);
  for (int seed : {8, 9, 100}) {
    const std::vector<float> pb =
        proportions(MustLoad(absl::StrCat("builtin:creature?seed=", seed)));
    int changed = 0;
    for (size_t i = 0; i < pa.size(); ++i) changed += std::fabs(pa[i] - pb[i]) > 0.01f * pa[i];
    EXPECT_GE(changed, 3) << "seed " << seed;
  }
}

TEST(BuiltinCreatureTest, NormalizationPutsMeanAtOffsetAndRadiusAtScale) {
  Mesh mesh = MustLoad("builtin:creature?seed=3");
  const NormalizeOptions options;
  NormalizeMesh(mesh, options);
  double mx = 0, my = 0, mz = 0;
  float radius = 0;
  for (const Vec3& p : mesh.positions) {
    mx += p.x;
    my += p.y;
    mz += p.z;
    radius = std::max(radius, Length(p - options.offset));
  }
  const double n = double(mesh.positions.size());
  EXPECT_NEAR(mx / n, options.offset.x, 1e-5);
  EXPECT_NEAR(my / n, options.offset.y, 1e-5);
  EXPECT_NEAR(mz / n, options.offset.z, 1e-5);
  EXPECT_NEAR(radius, options.scale, 1e-5f);
}

TEST(BuiltinMeshTest, BadSpecsListTheValidChoices) {
  const auto expect_error = [](const std::string& spec, const std::vector<std::string>& pieces) {
    const absl::StatusOr<Mesh> mesh = LoadMesh(spec);
    ASSERT_FALSE(mesh.ok()) << spec;
    EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument) << spec;
    for (const std::string& piece : pieces)
      EXPECT_THAT(std::string(mesh.status().message()), HasSubstr(piece)) << spec;
  };
  expect_error("builtin:teapot", {"teapot", "sphere", "cube", "creature"});
  expect_error("builtin:", {"sphere", "cube", "creature"});
  expect_error("builtin:sphere?radius=2", {"radius", "subdiv"});
  expect_error("builtin:creature?subdiv=2", {"subdiv", "seed"});
  expect_error("builtin:sphere?subdiv=x", {"subdiv", "'x'"});
  expect_error("builtin:sphere?subdiv=99", {"subdiv", "[0, 7]"});
  expect_error("builtin:cube?subdiv=0", {"subdiv"});
  expect_error("builtin:creature?seed=-1", {"seed"});
  expect_error("builtin:cube?subdiv", {"key=value"});
  expect_error("builtin:cube?subdiv=2&subdiv=3", {"twice"});
}

TEST(BuiltinMeshTest, FaceLimitApplies) {
  LoadOptions options;
  options.max_faces = 100;
  const absl::StatusOr<Mesh> mesh = LoadMesh("builtin:sphere?subdiv=3", options);
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(mesh.status().message()), HasSubstr("max_faces"));
}

}  // namespace
}  // namespace pb
