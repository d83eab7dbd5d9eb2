#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "common/image_io.h"
#include "renderer/mesh.h"
#include "tests/geometry/mesh_test_util.h"

namespace pb {
namespace {

using mesh_test::AnalyzeEdges;
using mesh_test::GltfWriter;
using mesh_test::ScratchDir;
using mesh_test::SignedVolume;
using ::testing::AllOf;
using ::testing::Contains;
using ::testing::HasSubstr;

const std::string kMeshes = std::string(PB_SHARED_DIR) + "/meshes/";

void ExpectLoadError(const std::string& spec, absl::StatusCode code,
                     const std::vector<std::string>& pieces, const LoadOptions& options = {}) {
  const absl::StatusOr<Mesh> mesh = LoadMesh(spec, options);
  ASSERT_FALSE(mesh.ok()) << spec << " loaded";
  EXPECT_EQ(mesh.status().code(), code) << mesh.status();
  for (const std::string& piece : pieces)
    EXPECT_THAT(std::string(mesh.status().message()), HasSubstr(piece));
}

void ExpectNear(Vec3 a, Vec3 b, float tol = 1e-5f) {
  EXPECT_NEAR(a.x, b.x, tol);
  EXPECT_NEAR(a.y, b.y, tol);
  EXPECT_NEAR(a.z, b.z, tol);
}

Image Checker() {
  Image img(4, 2, 3);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 4; ++x) {
      img.at(x, y, 0) = x / 3.f;
      img.at(x, y, 1) = y;
      img.at(x, y, 2) = 0.2f;
    }
  return img;
}

std::string PngBytes(const Image& img) {
  const absl::StatusOr<std::vector<unsigned char>> png = EncodePng(img);
  EXPECT_TRUE(png.ok()) << png.status();
  return png.ok() ? std::string(png->begin(), png->end()) : "";
}

// ---------------------------------------------------------------------------------------- OBJ

class ObjTest : public ::testing::Test {
 protected:
  absl::StatusOr<Mesh> Load(const std::string& text, const LoadOptions& options = {}) {
    return LoadMesh(dir_.Write("m.obj", text), options);
  }
  ScratchDir dir_;
};

TEST_F(ObjTest, PolygonsAreFanTriangulated) {
  const absl::StatusOr<Mesh> mesh = Load(
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0.5 0\n"
      "f 1 2 3 4\n"
      "f 2 5 3\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->num_faces(), 3);
  EXPECT_EQ(mesh->faces[0], (Tri{0, 1, 2}));
  EXPECT_EQ(mesh->faces[1], (Tri{0, 2, 3}));
  EXPECT_FLOAT_EQ(FaceArea(*mesh, 0) + FaceArea(*mesh, 1), 1.f);  // the unit quad
  EXPECT_FALSE(mesh->has_uvs());
  EXPECT_TRUE(mesh->face_labels.empty());
  // No vn lines: LoadMesh computes normals, all +z for this planar counter-clockwise mesh.
  ASSERT_EQ(mesh->normals.size(), mesh->positions.size());
  for (const Vec3& n : mesh->normals) ExpectNear(n, {0, 0, 1});
}

TEST_F(ObjTest, PentagonGivesThreeTriangles) {
  const absl::StatusOr<Mesh> mesh =
      Load("v 0 0 0\nv 2 0 0\nv 3 1 0\nv 1 2 0\nv -1 1 0\nf 1 2 3 4 5\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->num_faces(), 3);
}

TEST_F(ObjTest, CornerFormsReadUvsAndNormals) {
  const absl::StatusOr<Mesh> mesh = Load(
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
      "vt 0 0\nvt 1 0\nvt 1 1\nvt 0.25 0.75\n"
      "vn 0 0 1\nvn 0 0 -1\n"
      "f 1/1/1 2/2/1 3/3/1\n"
      "f 1/4/2 3/3/2 4/4/2\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_TRUE(mesh->has_uvs());
  EXPECT_EQ(mesh->face_uvs[1], (Tri{3, 2, 3}));
  EXPECT_FLOAT_EQ(mesh->uvs[3].x, 0.25f);
  EXPECT_FLOAT_EQ(mesh->uvs[3].y, 0.75f);
  // Normals from the file are kept, not recomputed.
  ASSERT_EQ(mesh->normals.size(), 2u);
  EXPECT_EQ(mesh->face_normals[1], (Tri{1, 1, 1}));

  const absl::StatusOr<Mesh> vn_only =
      Load("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n");
  ASSERT_TRUE(vn_only.ok()) << vn_only.status();
  EXPECT_FALSE(vn_only->has_uvs());
  EXPECT_EQ(vn_only->face_normals[0], (Tri{0, 0, 0}));

  const absl::StatusOr<Mesh> vt_only =
      Load("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n");
  ASSERT_TRUE(vt_only.ok()) << vt_only.status();
  EXPECT_EQ(vt_only->face_uvs[0], (Tri{0, 1, 2}));
}

TEST_F(ObjTest, NegativeIndicesAreRelativeToVerticesReadSoFar) {
  const absl::StatusOr<Mesh> mesh = Load(
      "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n"
      "v 5 0 0\nv 6 0 0\nv 5 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf -3/-3 -2/-2 -1/-1\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->num_faces(), 2);
  EXPECT_EQ(mesh->faces[0], (Tri{0, 1, 2}));
  EXPECT_EQ(mesh->faces[1], (Tri{3, 4, 5}));
  // Only the second face has UVs; the first gets a shared (0,0) and a warning.
  ASSERT_TRUE(mesh->has_uvs());
  EXPECT_EQ(mesh->face_uvs[1], (Tri{0, 1, 2}));
  EXPECT_FLOAT_EQ(mesh->uvs[mesh->face_uvs[0][0]].x, 0.f);
  EXPECT_THAT(mesh->warnings, Contains(HasSubstr("no texture coordinates")));
}

TEST_F(ObjTest, CommentsCrlfAndContinuationLines) {
  const absl::StatusOr<Mesh> mesh = Load(
      "# header\r\nv 0 0 0 # trailing comment\r\nv 1 0 0\r\nv 0 \\\r\n 1 0\r\n\r\nf 1 2 3\r\n"
      "s off\r\nbevel on\r\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->positions.size(), 3u);
  ExpectNear(mesh->positions[2], {0, 1, 0});
}

TEST_F(ObjTest, GroupsAndObjectsBecomeLabels) {
  const absl::StatusOr<Mesh> mesh = Load(
      "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
      "o creature\nf 1 3 2\n"
      "g left arm\nf 1 2 4\n"
      "g right\nf 1 4 3\n"
      "g left arm\nf 2 3 4\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->label_names, (std::vector<std::string>{"creature", "left arm", "right"}));
  EXPECT_EQ(mesh->face_labels, (std::vector<int>{0, 1, 2, 1}));
}

TEST_F(ObjTest, MtlTextureIsRelativeToTheMtlFile) {
  dir_.Write("mat/tex/checker.png", PngBytes(Checker()));
  dir_.Write("mat/m.mtl",
             "newmtl paint\nbsdf pbr\nKs 0.00 0.25 0.00\nKd 0.8 0.8 0.8\n"
             "map_Kd -s 1 1 1 tex/checker.png\n");
  const absl::StatusOr<Mesh> mesh =
      Load("mtllib mat/m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl paint\nf 1 2 3\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_TRUE(mesh->warnings.empty()) << mesh->warnings.front();
  ASSERT_TRUE(mesh->base_color.has_value());
  const Image& img = *mesh->base_color;
  EXPECT_EQ(img.width, 4);
  EXPECT_EQ(img.height, 2);
  EXPECT_EQ(img.channels, 3);
  const Image expected = Checker();
  for (size_t i = 0; i < img.data.size(); ++i)
    EXPECT_NEAR(img.data[i], expected.data[i], 1 / 255.f);
}

TEST_F(ObjTest, ForeignAbsoluteTexturePathFallsBackToTheMtlFolder) {
  dir_.Write("checker.png", PngBytes(Checker()));
  dir_.Write("m.mtl", "newmtl paint\nmap_Kd C:\\Users\\artist\\checker.png\n");
  const std::string obj = "mtllib m.mtl\nusemtl paint\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  const absl::StatusOr<Mesh> mesh = Load(obj);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_TRUE(mesh->base_color.has_value());
  EXPECT_EQ(mesh->base_color->width, 4);

  LoadOptions no_textures;
  no_textures.load_textures = false;
  const absl::StatusOr<Mesh> bare = Load(obj, no_textures);
  ASSERT_TRUE(bare.ok()) << bare.status();
  EXPECT_FALSE(bare->base_color.has_value());
}

TEST_F(ObjTest, KdWithoutTextureSetsTheFactor) {
  dir_.Write("m.mtl", "newmtl red\nKd 1 0 0\n");
  const absl::StatusOr<Mesh> mesh =
      Load("mtllib m.mtl\nusemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_FALSE(mesh->base_color.has_value());
  ExpectNear(mesh->base_color_factor, {1, 0, 0});
}

TEST_F(ObjTest, MissingTextureWarnsAndFallsBackToGrey) {
  dir_.Write("m.mtl", "newmtl paint\nmap_Kd missing.png\n");
  const absl::StatusOr<Mesh> mesh =
      Load("mtllib m.mtl\nusemtl paint\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_FALSE(mesh->base_color.has_value());
  EXPECT_THAT(mesh->warnings, Contains(HasSubstr("missing.png")));
  ExpectNear(mesh->base_color_factor, {0.5f, 0.5f, 0.5f});
}

TEST_F(ObjTest, MissingMtlWarns) {
  const absl::StatusOr<Mesh> mesh =
      Load("mtllib nowhere.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_THAT(mesh->warnings, Contains(HasSubstr("nowhere.mtl")));
}

TEST_F(ObjTest, DegenerateFacesAreSkippedAndCounted) {
  const absl::StatusOr<Mesh> mesh = Load(
      "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\n"
      "f 1 2 3\n"
      "f 1 1 2\n"    // repeated index
      "f 1 2 4\n");  // collinear: zero area
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->num_faces(), 1);
  EXPECT_EQ(mesh->degenerate_skipped, 2);

  ExpectLoadError(dir_.Write("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"),
                  absl::StatusCode::kInvalidArgument, {"flat.obj", "degenerate"});
}

TEST_F(ObjTest, LimitsAreEnforced) {
  const std::string quad =
      dir_.Write("quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n");
  LoadOptions options;
  options.max_faces = 1;
  ExpectLoadError(quad, absl::StatusCode::kResourceExhausted, {"quad.obj:5:", "max_faces"},
                  options);
  options = {};
  options.max_file_bytes = 16;
  ExpectLoadError(quad, absl::StatusCode::kResourceExhausted, {"quad.obj", "max_file_bytes"},
                  options);
}

struct BadObj {
  const char* name;
  const char* text;
  const char* where;  // "m.obj:LINE:"
  const char* what;
};

class ObjErrorTest : public ::testing::TestWithParam<BadObj> {};

TEST_P(ObjErrorTest, NamesFileAndLine) {
  ScratchDir dir;
  ExpectLoadError(dir.Write("m.obj", GetParam().text), absl::StatusCode::kInvalidArgument,
                  {GetParam().where, GetParam().what});
}

INSTANTIATE_TEST_SUITE_P(
    Obj, ObjErrorTest,
    ::testing::Values(
        BadObj{"NotANumber", "v 0 0 0\nv 1 x 0\n", "m.obj:2:", "'x'"},
        BadObj{"TruncatedVertex", "v 0 0 0\nv 1 0\n", "m.obj:2:", "3 numbers"},
        BadObj{"NaN", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "m.obj:2:", "non-finite"},
        BadObj{"Infinity", "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n", "m.obj:3:", "non-finite"},
        BadObj{"IndexZero", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "m.obj:4:", "index 0"},
        BadObj{"IndexTooLarge", "v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 9\n", "m.obj:5:", "index 9"},
        BadObj{"RelativeTooFar", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n", "m.obj:4:", "-4"},
        BadObj{"TexcoordTooLarge", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/2\n",
               "m.obj:5:", "texcoord index 2"},
        BadObj{"NormalTooLarge", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//3\n",
               "m.obj:5:", "normal index 3"},
        BadObj{"BadIndexToken", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 a 3\n", "m.obj:4:", "'a'"},
        BadObj{"TwoCornerFace", "v 0 0 0\nv 1 0 0\nf 1 2\n", "m.obj:3:", "at least 3"},
        BadObj{"MixedCorners", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2 3\n",
               "m.obj:5:", "mixes"},
        BadObj{"NoFaces", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "m.obj", "no faces"},
        // Numbers at and past the edges of their types.
        BadObj{"Int64MinIndex", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9223372036854775808\n",
               "m.obj:4:", "relative vertex index -9223372036854775808 reaches before the first"},
        BadObj{"Int64MinTexcoord",
               "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/-9223372036854775808\n",
               "m.obj:5:", "relative texcoord index -9223372036854775808"},
        BadObj{"Int64MinNormal",
               "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//-9223372036854775808\n",
               "m.obj:5:", "relative normal index -9223372036854775808"},
        BadObj{"IndexPastInt64", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n",
               "m.obj:4:", "vertex index 99999999999999999999 is out of range"},
        BadObj{"NegativeIndexPastInt64",
               "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -99999999999999999999\n", "m.obj:4:",
               "vertex index -99999999999999999999 is out of range"},
        BadObj{"IndexPastInt", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 2147483648\n", "m.obj:4:",
               "vertex index 2147483648 is out of range"},
        BadObj{"NegativeIndexPastInt", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -2147483649\n",
               "m.obj:4:", "relative vertex index -2147483649"},
        BadObj{"DoubleSign", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 +-3\n", "m.obj:4:", "'+-3'"},
        BadObj{"CoordinatePastFloat", "v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n", "m.obj:2:",
               "'1e39' in 'v' is out of range for a 32-bit float"},
        BadObj{"CoordinatePastDouble", "v 0 0 0\nv 0 0 -1e999\nv 0 1 0\nf 1 2 3\n",
               "m.obj:2:", "'-1e999' in 'v' is out of range"},
        BadObj{"TexcoordPastFloat", "v 0 0 0\nvt 0 4e38\n", "m.obj:2:", "'4e38' in 'vt'"},
        BadObj{"NormalNan", "v 0 0 0\nvn 0 -nan 1\n", "m.obj:2:", "non-finite value '-nan'"},
        BadObj{"NormalInfinity", "v 0 0 0\nvn infinity 0 1\n", "m.obj:2:",
               "non-finite value 'infinity'"},
        BadObj{"HexIsNotANumber", "v 0x10 0 0\n", "m.obj:1:", "'0x10' is not a number"},
        BadObj{"LineNumberAfterContinuations",
               "v 0 0 0\\\n\nv 1 0 0\nv 0 1 0\nf 1 2 -9223372036854775807\n", "m.obj:5:",
               "-9223372036854775807"}),
    [](const ::testing::TestParamInfo<BadObj>& info) { return std::string(info.param.name); });

// ----------------------------------------------------------------------------------- LoadMesh

TEST(LoadMeshTest, DispatchesOnCaseInsensitiveExtension) {
  ScratchDir dir;
  const absl::StatusOr<Mesh> mesh =
      LoadMesh(dir.Write("UPPER.OBJ", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_THAT(mesh->source, HasSubstr("UPPER.OBJ"));

  ExpectLoadError(dir.Write("m.ply", "ply\n"), absl::StatusCode::kInvalidArgument,
                  {"m.ply", "unknown mesh format", ".obj", "builtin:"});
  ExpectLoadError(dir.path() + "/absent.glb", absl::StatusCode::kNotFound, {"absent.glb"});
  ExpectLoadError(dir.path() + "/absent.obj", absl::StatusCode::kNotFound, {"absent.obj"});
}

TEST(LoadMeshTest, ValuesAtTheEdgesOfTheirTypesLoad) {
  ScratchDir dir;
  // The extremes that do fit: float's largest and smallest, a denormal, INT64_MIN + 1 is still
  // only "too far back", and a leading '+'.
  const absl::StatusOr<Mesh> mesh = LoadMesh(dir.Write(
      "edge.obj",
      "v 0 0 0\nv 3.4028234e38 0 0\nv 0 -3.4028234e38 1e-45\nv +1 +2 +3\nf 1 2 3\nf -4 -3 +4\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->positions[1].x, std::numeric_limits<float>::max());
  EXPECT_EQ(mesh->positions[2].y, -std::numeric_limits<float>::max());
  EXPECT_GT(mesh->positions[2].z, 0.f);
  EXPECT_EQ(mesh->faces[1], (Tri{0, 1, 3}));
}

// ---------------------------------------------------------------------------------------- glTF

GltfWriter Tetrahedron() { return mesh_test::TetrahedronGltf(); }

class GltfTest : public ::testing::Test {
 protected:
  absl::StatusOr<Mesh> LoadJson(const GltfWriter& w, const LoadOptions& options = {}) {
    return LoadMesh(dir_.Write("m.gltf", w.Json()), options);
  }
  absl::StatusOr<Mesh> LoadGlb(const GltfWriter& w, const LoadOptions& options = {}) {
    return LoadMesh(dir_.Write("m.glb", w.Glb()), options);
  }
  ScratchDir dir_;
};

TEST_F(GltfTest, GltfAndGlbGiveTheSameClosedMesh) {
  for (const bool binary : {false, true}) {
    SCOPED_TRACE(binary ? "glb" : "gltf");
    const absl::StatusOr<Mesh> mesh = binary ? LoadGlb(Tetrahedron()) : LoadJson(Tetrahedron());
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->positions.size(), 4u);
    EXPECT_EQ(mesh->num_faces(), 4);
    EXPECT_FALSE(mesh->has_uvs());
    EXPECT_EQ(mesh->normals.size(), 4u);  // computed
    EXPECT_NEAR(SignedVolume(*mesh), 1.0 / 6, 1e-6);
    EXPECT_EQ(AnalyzeEdges(*mesh).not_two_faces, 0);
  }
}

TEST_F(GltfTest, NodeHierarchyTransformsAreApplied) {
  GltfWriter w = Tetrahedron();
  // World = T(10,0,0) * S(2) * T(0,1,0) for node 1; node 2 adds a column-major matrix
  // translating by (0,0,5) on top of a 90 degree turn about z.
  w.nodes = {R"({"children":[1,2],"translation":[10,0,0],"scale":[2,2,2]})",
             R"({"mesh":0,"translation":[0,1,0]})",
             R"({"mesh":0,"matrix":[0,1,0,0, -1,0,0,0, 0,0,1,0, 0,0,5,1]})"};
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->positions.size(), 8u);
  const std::vector<Vec3> local = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int i = 0; i < 4; ++i) {
    const Vec3 p = local[i];
    ExpectNear(mesh->positions[i], Vec3{2 * p.x + 10, 2 * (p.y + 1), 2 * p.z});
    ExpectNear(mesh->positions[4 + i], Vec3{2 * -p.y + 10, 2 * p.x, 2 * (p.z + 5)});
  }
  EXPECT_NEAR(SignedVolume(*mesh), 2 * 8.0 / 6, 1e-4);
}

TEST_F(GltfTest, RotationQuaternionIsApplied) {
  GltfWriter w = Tetrahedron();
  const double s = std::sqrt(0.5);
  w.nodes = {absl::StrCat(R"({"mesh":0,"rotation":[0,0,)", s, ",", s, "]}")};
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ExpectNear(mesh->positions[1], {0, 1, 0});   // x -> y
  ExpectNear(mesh->positions[2], {-1, 0, 0});  // y -> -x
}

// glTF asks for unit quaternions; the loader normalizes any finite nonzero one, at any scale,
// without its squares overflowing to infinity or underflowing to zero.
TEST_F(GltfTest, RotationQuaternionOfAnyScaleIsNormalized) {
  for (const char* s : {"1e-200", "1e-30", "3", "1e30", "1e200", "1.5e308"}) {
    GltfWriter w = Tetrahedron();
    w.nodes = {absl::StrCat(R"({"mesh":0,"rotation":[0,0,)", s, ",", s, "]}")};
    const absl::StatusOr<Mesh> mesh = LoadJson(w);
    ASSERT_TRUE(mesh.ok()) << s << ": " << mesh.status();
    ExpectNear(mesh->positions[1], {0, 1, 0});   // x -> y
    ExpectNear(mesh->positions[2], {-1, 0, 0});  // y -> -x
  }
}

TEST_F(GltfTest, ZeroQuaternionIsRefused) {
  for (const char* q : {"[0,0,0,0]", "[0,-0,0,0]"}) {
    GltfWriter w = Tetrahedron();
    w.nodes = {absl::StrCat(R"({"mesh":0,"rotation":)", q, "}")};
    const absl::StatusOr<Mesh> mesh = LoadJson(w);
    ASSERT_FALSE(mesh.ok()) << q;
    EXPECT_THAT(std::string(mesh.status().message()), HasSubstr("nodes[0].rotation: is a zero quaternion")) << q;
  }
}

// Finite transforms whose float world matrix or vertices overflow are refused naming the node
// (or the primitive), not reported later as degenerate triangles or non-finite positions.
TEST_F(GltfTest, TransformsThatOverflowFloatNameTheNode) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{R"({"mesh":0,"scale":[1e300,1,1]})"}, "nodes[0]: its world transform"},
      {{R"({"mesh":0,"translation":[1e39,0,0]})"}, "nodes[0]: its world transform"},
      {{R"({"mesh":0,"matrix":[1,0,0,0,0,1,0,0,0,0,-1e300,0,0,0,0,1]})"}, "nodes[0]: its world transform"},
      // Each scale fits a float; their product does not.
      {{R"({"children":[1],"scale":[1e20,1,1]})", R"({"mesh":0,"scale":[1e20,1,1]})"}, "nodes[1]: its world transform"},
      // The matrix fits; a vertex under it does not.
      {{R"({"mesh":0,"translation":[3e38,0,0],"scale":[3e38,1,1]})"},
       "meshes[0].primitives[0].attributes.POSITION: vertex 1 overflows single precision"},
  };
  for (const auto& [nodes, message] : cases) {
    GltfWriter w = Tetrahedron();
    w.nodes = nodes;
    const absl::StatusOr<Mesh> mesh = LoadJson(w);
    ASSERT_FALSE(mesh.ok()) << nodes[0];
    EXPECT_THAT(std::string(mesh.status().message()), HasSubstr(message)) << nodes[0];
  }
}

// The normal matrix is taken at unit scale, so large and small uniform scales keep file normals.
TEST_F(GltfTest, NormalsSurviveExtremeScales) {
  for (const char* s : {"1e-15", "1e20", "1e30"}) {
    GltfWriter w = Tetrahedron();
    w.AddVec3({{1, 0, 0}, {1, 0, 0}, {1, 0, 0}, {1, 0, 0}});  // accessor 2
    w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0,"NORMAL":2},"indices":1}]})"};
    w.nodes = {absl::StrCat(R"({"mesh":0,"scale":[)", s, ",", s, ",", s, "]}")};
    const absl::StatusOr<Mesh> mesh = LoadJson(w);
    ASSERT_TRUE(mesh.ok()) << s << ": " << mesh.status();
    ASSERT_EQ(mesh->normals.size(), 1u) << s;
    ExpectNear(mesh->normals[0], {1, 0, 0});
  }
}

// Mirroring is told by the determinant's sign, which must survive scales whose cube leaves float
// range (1e-16: it underflows to 0; 1e13 under a rotation: inf - inf).
TEST_F(GltfTest, MirroringIsSeenAtExtremeScales) {
  const float c = std::sqrt(0.5f);
  const std::vector<std::tuple<std::string, float, Vec3>> cases = {
      {R"({"mesh":0,"scale":[-1e-16,1e-16,1e-16]})", 1e-16f, {-1, 0, 0}},
      {R"({"mesh":0,"rotation":[0,0,0.38268343,0.92387953],"scale":[-1e13,1e13,1e13]})", 1e13f, {-c, -c, 0}},
  };
  for (const auto& [node, scale, normal] : cases) {
    GltfWriter w = Tetrahedron();
    w.AddVec3({{1, 0, 0}, {1, 0, 0}, {1, 0, 0}, {1, 0, 0}});  // accessor 2
    w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0,"NORMAL":2},"indices":1}]})"};
    w.nodes = {node};
    absl::StatusOr<Mesh> mesh = LoadJson(w);
    ASSERT_TRUE(mesh.ok()) << node << ": " << mesh.status();
    ASSERT_EQ(mesh->normals.size(), 1u) << node;
    ExpectNear(mesh->normals[0], normal);
    for (Vec3& p : mesh->positions) p = p * (1 / scale);
    EXPECT_NEAR(SignedVolume(*mesh), 1.0 / 6, 1e-4) << node << ": the winding is flipped with the mirror";
  }
}

TEST_F(GltfTest, MirroringTransformKeepsOutwardWinding) {
  GltfWriter w = Tetrahedron();
  w.nodes = {R"({"mesh":0,"scale":[-1,1,1]})"};
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_NEAR(SignedVolume(*mesh), 1.0 / 6, 1e-6);
}

TEST_F(GltfTest, DefaultSceneIsUsed) {
  GltfWriter w = Tetrahedron();
  w.nodes = {R"({"mesh":0})", R"({"mesh":0,"translation":[5,0,0]})"};
  w.scenes = {R"({"nodes":[0]})", R"({"nodes":[1]})"};
  w.scene = 1;
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->positions.size(), 4u);
  ExpectNear(mesh->positions[0], {5, 0, 0});
}

TEST_F(GltfTest, NonIndexedTrianglesAreWelded) {
  GltfWriter w;
  const std::vector<Vec3> p = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  const int order[12] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
  std::vector<Vec3> soup;
  for (int i : order) soup.push_back(p[i]);
  w.AddVec3(soup);
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0}}]})"};
  w.nodes = {R"({"mesh":0})"};
  w.scenes = {R"({"nodes":[0]})"};
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->positions.size(), 4u);
  const mesh_test::EdgeReport edges = AnalyzeEdges(*mesh);
  EXPECT_EQ(edges.edges, 6);
  EXPECT_EQ(edges.not_two_faces, 0);
  EXPECT_EQ(edges.same_direction, 0);
}

TEST_F(GltfTest, TriangleStripKeepsOneWinding) {
  GltfWriter w;
  w.AddVec3({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {0, 2, 0}});
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0},"mode":5}]})"};
  w.nodes = {R"({"mesh":0})"};
  w.scenes = {R"({"nodes":[0]})"};
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->num_faces(), 3);
  for (int f = 0; f < 3; ++f) ExpectNear(FaceNormal(*mesh, f), {0, 0, 1});
}

TEST_F(GltfTest, EmbeddedTextureUvsAndFactor) {
  GltfWriter w = Tetrahedron();
  w.AddVec2({{0.25f, 0.125f}, {1, 0}, {0, 1}, {0.5f, 0.5f}});  // accessor 2
  const int view = w.AddBytes(PngBytes(Checker()));
  w.meshes = {
      R"({"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":2},"indices":1,"material":0}]})"};
  w.materials = {
      R"({"pbrMetallicRoughness":{"baseColorFactor":[0.5,1,0.25,1],"baseColorTexture":{"index":0}}})"};
  w.textures = {R"({"source":0})"};
  w.images = {absl::StrCat(R"({"bufferView":)", view, R"(,"mimeType":"image/png"})")};
  const absl::StatusOr<Mesh> mesh = LoadGlb(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_TRUE(mesh->has_uvs());
  // glTF v runs down the image, Mesh v up: v_mesh = 1 - v_gltf.
  const Vec2 uv0 = mesh->uvs[mesh->face_uvs[0][0]];
  EXPECT_FLOAT_EQ(uv0.x, 0.25f);
  EXPECT_FLOAT_EQ(uv0.y, 0.875f);
  ExpectNear(mesh->base_color_factor, {0.5f, 1, 0.25f});
  ASSERT_TRUE(mesh->base_color.has_value());
  EXPECT_EQ(mesh->base_color->width, 4);
  EXPECT_EQ(mesh->base_color->height, 2);
  EXPECT_NEAR(mesh->base_color->at(3, 1, 0), 1.f, 1 / 255.f);
  EXPECT_NEAR(mesh->base_color->at(3, 1, 1), 1.f, 1 / 255.f);
  EXPECT_NEAR(mesh->base_color->at(0, 0, 1), 0.f, 1 / 255.f);

  LoadOptions no_textures;
  no_textures.load_textures = false;
  const absl::StatusOr<Mesh> bare = LoadGlb(w, no_textures);
  ASSERT_TRUE(bare.ok()) << bare.status();
  EXPECT_FALSE(bare->base_color.has_value());
}

TEST_F(GltfTest, ExternalTextureAndMissingTexture) {
  dir_.Write("tex/c.png", PngBytes(Checker()));
  GltfWriter w = Tetrahedron();
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0},"indices":1,"material":0}]})"};
  w.materials = {R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}})"};
  w.textures = {R"({"source":0})"};
  w.images = {R"({"uri":"tex/c.png"})"};
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_TRUE(mesh->base_color.has_value());
  EXPECT_EQ(mesh->base_color->width, 4);

  w.images = {R"({"uri":"tex/gone.png"})"};
  const absl::StatusOr<Mesh> missing = LoadJson(w);
  ASSERT_TRUE(missing.ok()) << missing.status();
  EXPECT_FALSE(missing->base_color.has_value());
  EXPECT_THAT(missing->warnings, Contains(HasSubstr("gone.png")));
  ExpectNear(missing->base_color_factor, {0.5f, 0.5f, 0.5f});
}

TEST_F(GltfTest, NormalsAreReadAndRotated) {
  GltfWriter w = Tetrahedron();
  w.AddVec3({{1, 0, 0}, {1, 0, 0}, {1, 0, 0}, {1, 0, 0}});  // accessor 2
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0,"NORMAL":2},"indices":1}]})"};
  const double s = std::sqrt(0.5);
  w.nodes = {absl::StrCat(R"({"mesh":0,"scale":[3,1,1],"rotation":[0,0,)", s, ",", s, "]}")};
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->normals.size(), 1u);  // four equal normals, welded
  ExpectNear(mesh->normals[0], {0, 1, 0});
}

TEST_F(GltfTest, DegenerateTrianglesAreSkipped) {
  GltfWriter w;
  w.AddVec3({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 0, 0}});
  w.AddIndices({0, 1, 2, 0, 0, 1, 0, 1, 3});
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0},"indices":1}]})"};
  w.nodes = {R"({"mesh":0})"};
  w.scenes = {R"({"nodes":[0]})"};
  const absl::StatusOr<Mesh> mesh = LoadJson(w);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->num_faces(), 1);
  EXPECT_EQ(mesh->degenerate_skipped, 2);
}

TEST_F(GltfTest, TruncatedFilesAreRejected) {
  const std::string json = Tetrahedron().Json();
  ExpectLoadError(dir_.Write("cut.gltf", json.substr(0, json.size() / 2)),
                  absl::StatusCode::kInvalidArgument, {"cut.gltf"});
  const std::string glb = Tetrahedron().Glb();
  ExpectLoadError(dir_.Write("cut.glb", glb.substr(0, glb.size() - 40)),
                  absl::StatusCode::kInvalidArgument, {"cut.glb"});
  ExpectLoadError(dir_.Write("tiny.glb", "glTF"), absl::StatusCode::kInvalidArgument, {"tiny.glb"});
}

TEST_F(GltfTest, LimitsAreEnforced) {
  LoadOptions options;
  options.max_faces = 3;
  const std::string path = dir_.Write("m.glb", Tetrahedron().Glb());
  ExpectLoadError(path, absl::StatusCode::kResourceExhausted,
                  {"m.glb", "meshes[0].primitives[0]", "max_faces"}, options);
  options = {};
  options.max_file_bytes = 100;
  ExpectLoadError(path, absl::StatusCode::kResourceExhausted, {"m.glb", "max_file_bytes"}, options);
}

struct BadGltf {
  const char* name;
  std::function<void(GltfWriter&)> edit;
  const char* field;
};

class GltfErrorTest : public ::testing::TestWithParam<BadGltf> {};

TEST_P(GltfErrorTest, NamesFileAndField) {
  GltfWriter w = Tetrahedron();
  GetParam().edit(w);
  ScratchDir dir;
  for (const bool binary : {false, true}) {
    SCOPED_TRACE(binary ? "glb" : "gltf");
    const std::string name = binary ? "bad.glb" : "bad.gltf";
    ExpectLoadError(dir.Write(name, binary ? w.Glb() : w.Json()),
                    absl::StatusCode::kInvalidArgument, {name, GetParam().field});
  }
}

void Replace(std::string& s, const std::string& from, const std::string& to) {
  s = absl::StrReplaceAll(s, {{from, to}});
}

INSTANTIATE_TEST_SUITE_P(
    Gltf, GltfErrorTest,
    ::testing::Values(
        BadGltf{"AccessorCountTooLarge",
                [](GltfWriter& w) { Replace(w.accessors[1], "\"count\":12", "\"count\":600"); },
                "accessors[1].count"},
        BadGltf{"IndexOutOfRange",
                [](GltfWriter& w) {
                  w.AddIndices({0, 1, 7});
                  Replace(w.meshes[0], "\"indices\":1", "\"indices\":2");
                },
                "meshes[0].primitives[0].indices"},
        BadGltf{"IndexCountNotMultipleOfThree",
                [](GltfWriter& w) {
                  w.AddIndices({0, 1, 2, 3});
                  Replace(w.meshes[0], "\"indices\":1", "\"indices\":2");
                },
                "meshes[0].primitives[0].indices"},
        BadGltf{"NanPosition",
                [](GltfWriter& w) {
                  const float nan = std::numeric_limits<float>::quiet_NaN();
                  w.AddVec3({{0, 0, 0}, {1, 0, 0}, {0, nan, 0}, {0, 0, 1}});
                  Replace(w.meshes[0], "\"POSITION\":0", "\"POSITION\":2");
                },
                "meshes[0].primitives[0].attributes.POSITION"},
        BadGltf{"InfinitePosition",
                [](GltfWriter& w) {
                  const float inf = std::numeric_limits<float>::infinity();
                  w.AddVec3({{0, 0, 0}, {inf, 0, 0}, {0, 1, 0}, {0, 0, 1}});
                  Replace(w.meshes[0], "\"POSITION\":0", "\"POSITION\":2");
                },
                "not finite"},
        BadGltf{"MissingPosition",
                [](GltfWriter& w) { Replace(w.meshes[0], "\"POSITION\":0", "\"NORMAL\":0"); },
                "meshes[0].primitives[0].attributes.POSITION"},
        BadGltf{"PositionWrongType",
                [](GltfWriter& w) { Replace(w.meshes[0], "\"POSITION\":0", "\"POSITION\":1"); },
                "accessors[1].type"},
        BadGltf{"AccessorIndexOutOfRange",
                [](GltfWriter& w) { Replace(w.meshes[0], "\"POSITION\":0", "\"POSITION\":9"); },
                "meshes[0].primitives[0].attributes.POSITION"},
        BadGltf{"IndexAccessorWithoutView",
                [](GltfWriter& w) { Replace(w.accessors[1], R"("bufferView":1,)", ""); },
                "meshes[0].primitives[0].indices: accessors[1] has no bufferView"},
        BadGltf{"BufferViewPastBuffer",
                [](GltfWriter& w) {
                  Replace(w.buffer_views[1], "\"byteOffset\":48", "\"byteOffset\":4800");
                },
                "bufferViews[1]"},
        BadGltf{"NodeMeshOutOfRange", [](GltfWriter& w) { w.nodes[0] = R"({"mesh":5})"; },
                "nodes[0].mesh"},
        BadGltf{"SceneNodeOutOfRange", [](GltfWriter& w) { w.scenes[0] = R"({"nodes":[0,3]})"; },
                "scenes[0].nodes[1]"},
        BadGltf{"NodeCycle",
                [](GltfWriter& w) {
                  w.nodes = {R"({"children":[1]})", R"({"mesh":0,"children":[0]})"};
                },
                "nodes[1].children[0]"},
        BadGltf{"BadMatrix", [](GltfWriter& w) { w.nodes[0] = R"({"mesh":0,"matrix":[1,0,0]})"; },
                "nodes[0].matrix"},
        BadGltf{"OnlyPoints",
                [](GltfWriter& w) {
                  Replace(w.meshes[0], "\"indices\":1", "\"indices\":1,\"mode\":0");
                },
                "no triangles"},
        BadGltf{"MaterialOutOfRange",
                [](GltfWriter& w) {
                  Replace(w.meshes[0], "\"indices\":1", "\"indices\":1,\"material\":2");
                },
                "meshes[0].primitives[0].material"},
        BadGltf{"TextureOutOfRange",
                [](GltfWriter& w) {
                  Replace(w.meshes[0], "\"indices\":1", "\"indices\":1,\"material\":0");
                  w.materials = {R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":4}}})"};
                },
                "materials[0].pbrMetallicRoughness.baseColorTexture.index"}),
    [](const ::testing::TestParamInfo<BadGltf>& info) { return std::string(info.param.name); });

// --------------------------------------------------------------------------------- real meshes

TEST(RealMeshTest, Spot) {
  const absl::StatusOr<Mesh> mesh = LoadMesh(kMeshes + "spot/spot_triangulated.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->positions.size(), 2930u);
  EXPECT_EQ(mesh->num_faces(), 5856);
  EXPECT_EQ(mesh->uvs.size(), 3225u);
  EXPECT_TRUE(mesh->has_uvs());
  EXPECT_FALSE(mesh->base_color.has_value());  // no mtllib: the texture is paired by name only
  EXPECT_EQ(mesh->normals.size(), mesh->positions.size());
  EXPECT_EQ(mesh->degenerate_skipped, 0);
  EXPECT_EQ(AnalyzeEdges(*mesh).not_two_faces, 0);  // closed, per the README
}

TEST(RealMeshTest, BobWithMtlTexture) {
  const absl::StatusOr<Mesh> mesh = LoadMesh(kMeshes + "bob/bob_tri.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->positions.size(), 5344u);
  EXPECT_EQ(mesh->num_faces(), 10688);
  EXPECT_EQ(mesh->uvs.size(), 5647u);
  EXPECT_EQ(mesh->normals.size(), 5344u);  // from the file's vn lines
  ASSERT_TRUE(mesh->base_color.has_value());
  EXPECT_EQ(mesh->base_color->width, 2048);
  EXPECT_EQ(mesh->base_color->height, 2048);
  // "bsdf pbr" and "Ks" are skipped without complaint.
  EXPECT_TRUE(mesh->warnings.empty()) << mesh->warnings.front();
  const mesh_test::EdgeReport edges = AnalyzeEdges(*mesh);
  EXPECT_EQ(int(mesh->positions.size()) - edges.edges + mesh->num_faces(), 0);  // genus 1
}

TEST(RealMeshTest, SpotRemeshedHasNoUvs) {
  const absl::StatusOr<Mesh> mesh = LoadMesh(kMeshes + "spot_remeshed_nouv/spot.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->positions.size(), 11533u);
  EXPECT_EQ(mesh->num_faces(), 23062);
  EXPECT_FALSE(mesh->has_uvs());
  EXPECT_TRUE(mesh->uvs.empty());
}

TEST(RealMeshTest, FoxGlb) {
  const absl::StatusOr<Mesh> mesh = LoadMesh(kMeshes + "fox/Fox.glb");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->num_faces(), 576);
  // The README's Python count: 290 unique positions, a closed surface with Euler 2.
  EXPECT_EQ(mesh->positions.size(), 290u);
  const mesh_test::EdgeReport edges = AnalyzeEdges(*mesh);
  EXPECT_EQ(edges.not_two_faces, 0);
  EXPECT_EQ(int(mesh->positions.size()) - edges.edges + mesh->num_faces(), 2);
  ASSERT_TRUE(mesh->has_uvs());
  for (const Vec2& uv : mesh->uvs) {  // README: inside [0.02, 0.98], so also after v -> 1 - v
    EXPECT_GE(uv.x, 0.f);
    EXPECT_LE(uv.x, 1.f);
    EXPECT_GE(uv.y, 0.f);
    EXPECT_LE(uv.y, 1.f);
  }
  ASSERT_TRUE(mesh->base_color.has_value());
  EXPECT_EQ(mesh->base_color->width, 1024);
  EXPECT_EQ(mesh->base_color->height, 1024);
  EXPECT_EQ(mesh->normals.size(), mesh->positions.size());  // computed: the file has none
  Vec3 lo, hi;
  mesh_test::LabelBounds(*mesh, -1, &lo, &hi);
  ExpectNear(lo, {-12.6f, -0.12f, -88.1f}, 0.1f);  // README bind-pose box
  ExpectNear(hi, {12.6f, 78.9f, 66.6f}, 0.1f);
  EXPECT_GT(SignedVolume(*mesh), 0);  // outward winding
}

// ------------------------------------------------------------------ normals, areas, validation

TEST(ComputeNormalsTest, AreaWeighted) {
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {2, 0, 0}, {0, 2, 0}, {0, 0, 1}, {0, 1, 0}};
  mesh.faces = {{0, 1, 2}, {0, 3, 4}};  // area 2 facing +z, area 0.5 facing -x
  ComputeNormals(mesh);
  ASSERT_EQ(mesh.normals.size(), 5u);
  EXPECT_EQ(mesh.face_normals, mesh.faces);
  ExpectNear(mesh.normals[0], Vec3{-1, 0, 4} / std::sqrt(17.f));
  ExpectNear(mesh.normals[1], {0, 0, 1});
  ExpectNear(mesh.normals[3], {-1, 0, 0});
}

TEST(ComputeNormalsTest, SphereNormalsPointOutwards) {
  absl::StatusOr<Mesh> mesh = LoadMesh("builtin:sphere?subdiv=3");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ComputeNormals(*mesh);
  for (size_t i = 0; i < mesh->positions.size(); ++i)
    EXPECT_GT(Dot(mesh->normals[i], mesh->positions[i]), 0.999f);
}

TEST(FaceGeometryTest, AreaAndNormal) {
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {3, 0, 0}, {0, 0, -4}};
  mesh.faces = {{0, 1, 2}};
  EXPECT_FLOAT_EQ(FaceArea(mesh, 0), 6.f);
  ExpectNear(FaceNormal(mesh, 0), {0, 1, 0});
  // Out-of-range faces are answered, not crashed on.
  EXPECT_EQ(FaceArea(mesh, 5), 0.f);
  ExpectNear(FaceNormal(mesh, -1), {0, 0, 0});
}

Mesh Triangle() {
  Mesh mesh;
  mesh.source = "tri";
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.faces = {{0, 1, 2}};
  return mesh;
}

TEST(ValidateMeshTest, AcceptsAGoodMeshAndNamesTheBadField) {
  EXPECT_TRUE(ValidateMesh(Triangle()).ok());
  const auto expect_bad = [](const Mesh& mesh, const std::string& field) {
    const absl::Status status = ValidateMesh(mesh);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_THAT(std::string(status.message()), AllOf(HasSubstr("tri"), HasSubstr(field)));
  };
  Mesh m = Triangle();
  m.faces.clear();
  expect_bad(m, "no faces");
  m = Triangle();
  m.faces[0][2] = 3;
  expect_bad(m, "faces[0][2]");
  m = Triangle();
  m.faces[0][0] = -1;
  expect_bad(m, "faces[0][0]");
  m = Triangle();
  m.positions[1].y = std::numeric_limits<float>::quiet_NaN();
  expect_bad(m, "positions[1]");
  m = Triangle();
  m.uvs = {{0, 0}};
  m.face_uvs = {{0, 0, 1}};
  expect_bad(m, "face_uvs[0][2]");
  m = Triangle();
  m.face_uvs = {{0, 0, 0}, {0, 0, 0}};
  m.uvs = {{0, 0}};
  expect_bad(m, "face_uvs");
  m = Triangle();
  m.face_labels = {1};
  m.label_names = {"only"};
  expect_bad(m, "face_labels[0]");
  m = Triangle();
  m.base_color = Image(2, 2, 3);
  m.base_color->data.pop_back();
  expect_bad(m, "base_color");
}

// ----------------------------------------------------------------------------- normalization

TEST(NormalizeMeshTest, UsesTheVertexMeanNotTheBoxCentre) {
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {4, 0, 0}};  // mean x = 1, box centre 2
  const std::vector<Vec3> original = mesh.positions;
  const Similarity sim = NormalizeMesh(mesh);
  EXPECT_FLOAT_EQ(sim.scale, 0.6f / 3);  // farthest vertex is 3 from the mean
  ExpectNear(mesh.positions[0], {-0.2f, 0.25f, 0});
  ExpectNear(mesh.positions[3], {0.6f, 0.25f, 0});
  for (size_t i = 0; i < original.size(); ++i) {
    ExpectNear(sim.Apply(original[i]), mesh.positions[i]);
    ExpectNear(sim.Invert(mesh.positions[i]), original[i]);
  }
}

TEST(NormalizeMeshTest, MeanAtOffsetAndMaxRadiusAtScale) {
  absl::StatusOr<Mesh> mesh = LoadMesh(kMeshes + "spot_remeshed_nouv/spot.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  NormalizeOptions options;
  options.scale = 0.8f;
  options.offset = {1, -2, 3};
  NormalizeMesh(*mesh, options);
  Vec3 mean;
  float max_radius = 0;
  for (const Vec3& p : mesh->positions) mean += p / float(mesh->positions.size());
  for (const Vec3& p : mesh->positions)
    max_radius = std::max(max_radius, Length(p - options.offset));
  ExpectNear(mean, options.offset, 1e-4f);
  EXPECT_NEAR(max_radius, 0.8f, 1e-5f);
}

TEST(NormalizeMeshTest, DisabledIsIdentity) {
  Mesh mesh = Triangle();
  NormalizeOptions options;
  options.enabled = false;
  const Similarity sim = NormalizeMesh(mesh, options);
  EXPECT_EQ(sim.scale, 1.f);
  ExpectNear(sim.translate, {0, 0, 0});
  ExpectNear(mesh.positions[1], {1, 0, 0});
}

}  // namespace
}  // namespace pb
