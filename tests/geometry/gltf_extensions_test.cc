// glTF as users bring it: Draco- and meshopt-compressed, quantized, with texture transforms,
// and with extensions the loader does not read. The compressed files are made from
// builtin:creature with the libraries' own encoders and must load as the plain file does.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <meshoptimizer.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "common/image_io.h"
#include "renderer/internal/gltf_compression.h"
#include "renderer/mesh.h"
#include "tests/geometry/gltf_compression_test_util.h"
#include "tests/geometry/mesh_test_util.h"

namespace pb {
namespace {

using mesh_test::CreatureStreams;
using mesh_test::ExpectSameSurface;
using mesh_test::GltfWriter;
using mesh_test::ScratchDir;
using mesh_test::VertexStreams;
using ::testing::Contains;
using ::testing::HasSubstr;
using ::testing::Not;

void Replace(std::string& s, const std::string& from, const std::string& to) {
  const std::string before = s;
  s = absl::StrReplaceAll(s, {{from, to}});
  ASSERT_NE(s, before) << "'" << from << "' not found";
}

// The Draco extension follows the primitive's own attributes: its names come last.
void ReplaceLast(std::string& s, const std::string& from, const std::string& to) {
  const size_t at = s.rfind(from);
  ASSERT_NE(at, std::string::npos) << "'" << from << "' not found";
  s.replace(at, from.size(), to);
}

class GltfExtensionsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    streams_ = CreatureStreams();
    ASSERT_FALSE(streams_.indices.empty());
    absl::StatusOr<Mesh> plain = LoadMesh(dir_.Write("plain.glb", mesh_test::PlainGltf(streams_).Glb()));
    ASSERT_TRUE(plain.ok()) << plain.status();
    plain_ = *std::move(plain);
    Vec3 lo, hi;
    mesh_test::LabelBounds(plain_, -1, &lo, &hi);
    extent_ = std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z});
  }

  // Loads `w` as a .glb and as a .gltf; both must give the plain mesh's surface.
  void ExpectLoadsAsPlain(const GltfWriter& w, float position_tol, float uv_tol, float normal_tol,
                          const LoadOptions& options = {}) {
    for (const bool binary : {true, false}) {
      SCOPED_TRACE(binary ? "glb" : "gltf");
      const std::string path = dir_.Write(binary ? "c.glb" : "c.gltf", binary ? w.Glb() : w.Json());
      const absl::StatusOr<Mesh> mesh = LoadMesh(path, options);
      ASSERT_TRUE(mesh.ok()) << mesh.status();
      EXPECT_TRUE(mesh->warnings.empty()) << mesh->warnings.front();
      ExpectSameSurface(plain_, *mesh, position_tol, uv_tol, normal_tol);
    }
  }

  void ExpectValid(const GltfWriter& w) {
    int errors = 0;
    const std::string report = mesh_test::ValidateGltf(dir_.Write("v.glb", w.Glb()), &errors);
    EXPECT_EQ(errors, 0) << report;
  }

  ScratchDir dir_;
  VertexStreams streams_;
  Mesh plain_;
  float extent_ = 0;
};

// ------------------------------------------------------------------------------------ Draco

TEST_F(GltfExtensionsTest, DracoLoadsAsThePlainMesh) {
  const GltfWriter w = mesh_test::DracoGltf(streams_, 14, 12, 12);
  ExpectValid(w);
  // Quantization moves a value by at most half a step of the attribute's range.
  ExpectLoadsAsPlain(w, extent_ / (1 << 13), 1.f / (1 << 11), 0.01f);
}

TEST_F(GltfExtensionsTest, DracoWithoutItsIndexAccessorStillLoads) {
  GltfWriter w = mesh_test::DracoGltf(streams_, 14, 12, 12);
  Replace(w.meshes[0], R"("indices":3,)", "");
  ExpectLoadsAsPlain(w, extent_ / (1 << 13), 1.f / (1 << 11), 0.01f);
}

// A compressed file broken by `edit`: the load fails with `code` and these words.
struct BadFile {
  const char* name;
  std::function<void(GltfWriter&)> edit;
  absl::StatusCode code;
  std::vector<std::string> words;
};

std::string NameOf(const ::testing::TestParamInfo<BadFile>& info) { return info.param.name; }

// Loads `bytes` as `path`: the load fails as `bad` says, naming `field` in the file.
void ExpectRefused(const std::string& path, const std::string& bytes, const BadFile& bad,
                   const std::string& field) {
  ScratchDir dir;
  const absl::StatusOr<Mesh> mesh = LoadMesh(dir.Write(path, bytes));
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), bad.code) << mesh.status();
  const std::string message(mesh.status().message());
  EXPECT_THAT(message, HasSubstr(path + ": " + field));
  for (const std::string& word : bad.words) EXPECT_THAT(message, HasSubstr(word));
}

class DracoErrorTest : public ::testing::TestWithParam<BadFile> {};

TEST_P(DracoErrorTest, NamesTheField) {
  GltfWriter w = mesh_test::DracoGltf(CreatureStreams(), 11, 8, 10);
  GetParam().edit(w);
  ExpectRefused("d.glb", w.Glb(), GetParam(), "meshes[0].primitives[0]");
}

INSTANTIATE_TEST_SUITE_P(
    Draco, DracoErrorTest,
    ::testing::Values(
        BadFile{"ViewOutOfRange",
                 [](GltfWriter& w) { Replace(w.meshes[0], R"("bufferView":0)", R"("bufferView":7)"); },
                 absl::StatusCode::kInvalidArgument,
                 {"extensions.KHR_draco_mesh_compression.bufferView", "bufferView 7"}},
        BadFile{"NotDraco",
                 [](GltfWriter& w) {
                   // The view now covers the (non-Draco) bytes of a PNG-sized junk block.
                   const int junk = w.AddBytes(std::string(64, 'x'));
                   Replace(w.meshes[0], R"("bufferView":0)", absl::StrCat(R"("bufferView":)", junk));
                 },
                 absl::StatusCode::kInvalidArgument, {"KHR_draco_mesh_compression", "Draco"}},
        BadFile{"UnknownAttributeId",
                 [](GltfWriter& w) { ReplaceLast(w.meshes[0], R"("POSITION":)", R"("POSITION":9,"x":)"); },
                 absl::StatusCode::kInvalidArgument,
                 {"attributes.POSITION", "Draco id 9"}},
        BadFile{"NegativeAttributeId",
                 [](GltfWriter& w) { ReplaceLast(w.meshes[0], R"("POSITION":)", R"("POSITION":-1,"x":)"); },
                 absl::StatusCode::kInvalidArgument,
                 {"extensions.KHR_draco_mesh_compression.attributes.POSITION", "non-negative"}},
        BadFile{"NotTriangles",
                 [](GltfWriter& w) { Replace(w.meshes[0], R"("mode":4)", R"("mode":5)"); },
                 absl::StatusCode::kInvalidArgument, {".mode", "TRIANGLES"}},
        BadFile{"MoreTrianglesThanTheLimit",
                 [](GltfWriter& w) {
                   Replace(w.accessors[3], R"("count":)", R"("count":9000000000,"x":)");
                 },
                 absl::StatusCode::kResourceExhausted, {".indices", "max_faces"}}),
    NameOf);

// ---------------------------------------------------------------------------------- meshopt

TEST_F(GltfExtensionsTest, MeshoptLoadsAsThePlainMesh) {
  const GltfWriter triangles = mesh_test::MeshoptGltf(streams_, {});
  ExpectValid(triangles);
  // Lossless without filters (the index codec may rotate a triangle's corners).
  ExpectLoadsAsPlain(triangles, 1e-6f, 0, 1e-6f);

  mesh_test::MeshoptOptions sequence;
  sequence.index_sequence = true;
  ExpectLoadsAsPlain(mesh_test::MeshoptGltf(streams_, sequence), 1e-6f, 0, 1e-6f);
}

TEST_F(GltfExtensionsTest, MeshoptFiltersDecode) {
  mesh_test::MeshoptOptions filtered;
  filtered.octahedral_normals = true;  // 8-bit: within about 1/127 per component
  filtered.exponential_uvs = true;     // 20-bit mantissa
  const GltfWriter w = mesh_test::MeshoptGltf(streams_, filtered);
  ExpectValid(w);
  ExpectLoadsAsPlain(w, 1e-6f, 1e-5f, 0.03f);
}

TEST(MeshoptStreamTest, EveryFilterRoundTrips) {
  // Unit quaternions through QUATERNION (no mesh attribute uses it), and the other filters on
  // the same data, against what went in.
  std::vector<float> quats;
  for (int i = 0; i < 50; ++i) {
    const float a = 0.1f * i, b = 0.07f * i;
    const float q[4] = {std::sin(a) * std::cos(b), std::sin(a) * std::sin(b), std::cos(a) * 0.6f,
                        std::cos(a) * 0.8f};
    quats.insert(quats.end(), q, q + 4);
  }
  const size_t n = quats.size() / 4;
  struct Case {
    MeshoptFilter filter;
    size_t stride;
    float tol;
  };
  for (const Case& c : {Case{MeshoptFilter::kQuaternion, 8, 2e-3f},
                        Case{MeshoptFilter::kOctahedral, 8, 2e-3f},
                        Case{MeshoptFilter::kExponential, 16, 1e-5f}}) {
    SCOPED_TRACE(int(c.filter));
    std::vector<unsigned char> packed(n * c.stride);
    if (c.filter == MeshoptFilter::kQuaternion)
      meshopt_encodeFilterQuat(packed.data(), n, c.stride, 16, quats.data());
    else if (c.filter == MeshoptFilter::kOctahedral)
      meshopt_encodeFilterOct(packed.data(), n, c.stride, 16, quats.data());
    else
      meshopt_encodeFilterExp(packed.data(), n, c.stride, 22, quats.data());
    std::vector<unsigned char> encoded(meshopt_encodeVertexBufferBound(n, c.stride));
    encoded.resize(meshopt_encodeVertexBuffer(encoded.data(), encoded.size(), packed.data(), n,
                                              c.stride));
    MeshoptStream stream;
    stream.count = n;
    stream.byte_stride = c.stride;
    stream.filter = c.filter;
    const absl::StatusOr<std::vector<unsigned char>> decoded =
        DecodeMeshoptStream(stream, encoded.data(), encoded.size());
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    ASSERT_EQ(decoded->size(), n * c.stride);
    for (size_t i = 0; i < n; ++i) {
      float v[4];
      const unsigned char* p = decoded->data() + i * c.stride;
      if (c.filter == MeshoptFilter::kExponential) {
        std::memcpy(v, p, 16);
      } else {
        int16_t s[4];
        std::memcpy(s, p, 8);
        for (int k = 0; k < 4; ++k) v[k] = s[k] / 32767.f;
      }
      const float* q = &quats[4 * i];
      // A quaternion and its negation are the same rotation; the octahedral filter keeps
      // only the direction of (x, y, z).
      const int components = c.filter == MeshoptFilter::kOctahedral ? 3 : 4;
      float scale = 1;
      if (c.filter == MeshoptFilter::kOctahedral)
        scale = 1 / std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
      const float sign = c.filter == MeshoptFilter::kQuaternion && v[3] * q[3] < 0 ? -1.f : 1.f;
      for (int k = 0; k < components; ++k) EXPECT_NEAR(sign * v[k], q[k] * scale, c.tol) << i;
    }
  }
}

TEST(MeshoptStreamTest, RefusesWhatTheLibraryWouldAssertOn) {
  const unsigned char bytes[16] = {};
  const auto refused = [&](MeshoptStream s, const std::string& words) {
    const absl::StatusOr<std::vector<unsigned char>> out = DecodeMeshoptStream(s, bytes, 16);
    ASSERT_FALSE(out.ok()) << words;
    EXPECT_THAT(std::string(out.status().message()), HasSubstr(words));
  };
  MeshoptStream s;
  s.count = 4;
  s.byte_stride = 6;
  refused(s, "byteStride 6");
  s.byte_stride = 260;
  refused(s, "byteStride 260");
  s.byte_stride = 12;
  s.filter = MeshoptFilter::kOctahedral;
  refused(s, "OCTAHEDRAL");
  s.filter = MeshoptFilter::kQuaternion;
  refused(s, "QUATERNION");
  s = {};
  s.mode = MeshoptMode::kTriangles;
  s.count = 4;
  s.byte_stride = 4;
  refused(s, "multiple of 3");
  s.count = 3;
  s.byte_stride = 8;
  refused(s, "must be 2 or 4");
  s.byte_stride = 2;
  s.filter = MeshoptFilter::kExponential;
  refused(s, "filter must be NONE");
  s = {};
  s.count = 4;
  s.byte_stride = 4;
  refused(s, "does not decode");  // 16 zero bytes are no vertex stream
}

class MeshoptErrorTest : public ::testing::TestWithParam<BadFile> {};

TEST_P(MeshoptErrorTest, NamesTheBufferView) {
  GltfWriter w = mesh_test::MeshoptGltf(CreatureStreams(), {});
  GetParam().edit(w);
  const std::string field = "bufferViews[0].extensions.EXT_meshopt_compression";
  {
    SCOPED_TRACE("glb");
    ExpectRefused("m.glb", w.Glb(), GetParam(), field);
  }
  SCOPED_TRACE("gltf");
  ExpectRefused("m.gltf", w.Json(), GetParam(), field);
}

INSTANTIATE_TEST_SUITE_P(
    Meshopt, MeshoptErrorTest,
    ::testing::Values(
        BadFile{"UnknownMode",
                   [](GltfWriter& w) { Replace(w.buffer_views[0], R"("ATTRIBUTES")", R"("FANS")"); },
                   absl::StatusCode::kInvalidArgument, {".mode", "ATTRIBUTES"}},
        BadFile{"UnknownFilter",
                   [](GltfWriter& w) { Replace(w.buffer_views[0], R"("NONE")", R"("ZIP")"); },
                   absl::StatusCode::kInvalidArgument, {".filter", "OCTAHEDRAL"}},
        BadFile{"OddStride",
                   [](GltfWriter& w) {
                     Replace(w.buffer_views[0], R"("byteStride":12,"count")", R"("byteStride":6,"count")");
                   },
                   absl::StatusCode::kInvalidArgument, {"byteStride 6"}},
        BadFile{"SourceOutOfRange",
                   [](GltfWriter& w) {
                     Replace(w.buffer_views[0], R"({"buffer":0,"byteOffset":0,)",
                             R"({"buffer":0,"byteOffset":99999999,)");
                   },
                   absl::StatusCode::kInvalidArgument, {"offset 99999999", "exceeds buffers[0]"}},
        BadFile{"SourceBufferMissing",
                   [](GltfWriter& w) {
                     Replace(w.buffer_views[0], R"({"buffer":0,"byteOffset":0,)",
                             R"({"buffer":5,"byteOffset":0,)");
                   },
                   absl::StatusCode::kInvalidArgument, {".buffer: 5 is out of range"}},
        BadFile{"CorruptStream",
                   [](GltfWriter& w) {
                     // Start 4 bytes into the positions' stream: no stream header there.
                     Replace(w.buffer_views[0], R"({"buffer":0,"byteOffset":0,)",
                             R"({"buffer":0,"byteOffset":4,)");
                   },
                   absl::StatusCode::kInvalidArgument, {"does not decode"}},
        BadFile{"HugeCount",
                   [](GltfWriter& w) {
                     Replace(w.buffer_views[0], R"("count":)", R"("count":100000000000,"x":)");
                   },
                   absl::StatusCode::kResourceExhausted, {"max_file_bytes"}}),
    NameOf);

// ----------------------------------------------------------------------------- quantization

TEST_F(GltfExtensionsTest, QuantizedAttributesDequantizeThroughTheNode) {
  for (const bool normalized : {true, false}) {
    SCOPED_TRACE(normalized ? "normalized SHORT positions" : "SHORT positions");
    const GltfWriter w = mesh_test::QuantizedGltf(streams_, normalized);
    ExpectValid(w);
    // Positions: half a 16-bit step of the extent; normals: 8 bits; UVs: 16 bits.
    ExpectLoadsAsPlain(w, extent_ / 32000.f, 2.f / 65535, 0.02f);
  }
}

// ------------------------------------------------------------------------ texture transform

// A unit quad with garbage TEXCOORD_0 and the real UVs in TEXCOORD_1, textured.
GltfWriter TexturedQuad(const std::string& texture_info) {
  GltfWriter w;
  w.AddVec3({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}});
  w.AddIndices({0, 1, 2, 0, 2, 3});
  w.AddVec2({{9, 9}, {9, 9}, {9, 9}, {9, 9}});
  w.AddVec2({{0, 0}, {1, 0}, {1, 1}, {0, 1}});
  Image img(2, 2, 3);
  const std::vector<unsigned char> png = *EncodePng(img);
  const int view = w.AddBytes(std::string(png.begin(), png.end()));
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":2,"TEXCOORD_1":3},)"
              R"("indices":1,"material":0}]})"};
  w.materials = {absl::StrCat(R"({"pbrMetallicRoughness":{"baseColorTexture":)", texture_info, "}}")};
  w.textures = {R"({"source":0})"};
  w.images = {absl::StrCat(R"({"bufferView":)", view, R"(,"mimeType":"image/png"})")};
  w.nodes = {R"({"mesh":0})"};
  w.scenes = {R"({"nodes":[0]})"};
  w.extensions_used = {"KHR_texture_transform"};
  return w;
}

// The mesh's UV (v up) at the corner that sits on `position`.
Vec2 UvAt(const Mesh& mesh, Vec3 position) {
  for (int f = 0; f < mesh.num_faces(); ++f)
    for (int k = 0; k < 3; ++k)
      if (Length(mesh.positions[mesh.faces[f][k]] - position) < 1e-6f)
        return mesh.uvs[mesh.face_uvs[f][k]];
  ADD_FAILURE() << "no corner at the position";
  return {};
}

TEST(TextureTransformTest, IsBakedIntoTheUvsOfItsTexCoord) {
  ScratchDir dir;
  // Rotating by a quarter turn takes glTF UV (1, 0) to (0, -1) (u' = u cos + v sin,
  // v' = v cos - u sin, as the extension's implementations do); scale acts first, offset last.
  const GltfWriter w = TexturedQuad(
      R"({"index":0,"extensions":{"KHR_texture_transform":)"
      R"({"offset":[0.25,0.5],"rotation":1.5707963267948966,"scale":[2,3],"texCoord":1}}})");
  for (const bool binary : {true, false}) {
    SCOPED_TRACE(binary ? "glb" : "gltf");
    const absl::StatusOr<Mesh> mesh =
        LoadMesh(dir.Write(binary ? "q.glb" : "q.gltf", binary ? w.Glb() : w.Json()));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    ASSERT_TRUE(mesh->has_uvs());
    EXPECT_TRUE(mesh->base_color.has_value());
    EXPECT_THAT(mesh->warnings, Not(Contains(HasSubstr("KHR_texture_transform"))));
    // glTF (u, v) -> scaled (2u, 3v) -> rotated (3v, -2u) -> offset (3v + .25, -2u + .5);
    // the mesh stores v up: 1 - v'.
    const auto expect_uv = [&](Vec3 corner, float u, float v) {
      const Vec2 uv = UvAt(*mesh, corner);
      EXPECT_NEAR(uv.x, 3 * v + 0.25f, 1e-5f);
      EXPECT_NEAR(uv.y, 1 - (-2 * u + 0.5f), 1e-5f);
    };
    expect_uv({0, 0, 0}, 0, 0);
    expect_uv({1, 0, 0}, 1, 0);
    expect_uv({1, 1, 0}, 1, 1);
    expect_uv({0, 1, 0}, 0, 1);
  }
}

TEST(TextureTransformTest, TexCoordOfTheTextureInfoSelectsTheSet) {
  ScratchDir dir;
  const absl::StatusOr<Mesh> mesh =
      LoadMesh(dir.Write("q.glb", TexturedQuad(R"({"index":0,"texCoord":1})").Glb()));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  const Vec2 uv = UvAt(*mesh, {1, 0, 0});
  EXPECT_NEAR(uv.x, 1, 1e-6f);
  EXPECT_NEAR(uv.y, 1, 1e-6f);  // glTF v = 0 is the top row
}

TEST(TextureTransformTest, UndoesGltfpackStyleIntegerUvs) {
  // UVs stored as unnormalized UNSIGNED_SHORT, scaled back into [0, 1] by the transform.
  ScratchDir dir;
  GltfWriter w = TexturedQuad(R"({"index":0,"extensions":{"KHR_texture_transform":)"
                              R"({"scale":[0.001,0.002]}}})");
  const std::vector<uint16_t> q = {0, 0, 1000, 0, 1000, 500, 0, 500};
  w.AddAccessor(mesh_test::BytesOf(q), 5123, "VEC2", 4);  // accessor 4
  Replace(w.meshes[0], R"("TEXCOORD_0":2)", R"("TEXCOORD_0":4)");
  w.extensions_used.push_back("KHR_mesh_quantization");
  w.extensions_required = {"KHR_mesh_quantization"};
  const absl::StatusOr<Mesh> mesh = LoadMesh(dir.Write("q.glb", w.Glb()));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  const Vec2 uv = UvAt(*mesh, {1, 1, 0});
  EXPECT_NEAR(uv.x, 1, 1e-6f);
  EXPECT_NEAR(uv.y, 0, 1e-6f);
}

TEST(TextureTransformTest, BadValuesNameTheProperty) {
  ScratchDir dir;
  const std::string field =
      "materials[0].pbrMetallicRoughness.baseColorTexture.extensions.KHR_texture_transform";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"scale":[1]})", field + ".scale: must be 2 finite numbers"},
      {R"({"offset":[0,"x"]})", field + ".offset[1]: must be a finite number"},
      {R"({"rotation":"quarter"})", field + ".rotation: must be a finite number"},
      {R"({"rotation":1e999})", "JSON: [json.exception.out_of_range.406] number overflow parsing '1e999'"},
      {R"({"texCoord":-2})", field + ".texCoord: must be a non-negative integer"},
      {R"({"scale":[1e38,1e38],"offset":[3e38,0],"texCoord":1})",
       "meshes[0].primitives[0].attributes.TEXCOORD_1: element 1 is not finite"},
  };
  for (const auto& [ext, words] : cases) {
    SCOPED_TRACE(ext);
    const GltfWriter w =
        TexturedQuad(absl::StrCat(R"({"index":0,"extensions":{"KHR_texture_transform":)", ext, "}}"));
    const absl::StatusOr<Mesh> mesh = LoadMesh(dir.Write("q.gltf", w.Json()));
    ASSERT_FALSE(mesh.ok());
    EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(mesh.status().message()), HasSubstr("q.gltf: " + words));
  }
}

// ---------------------------------------------------------------- extensions not supported

TEST(GltfExtensionListTest, UnsupportedRequiredExtensionIsNamed) {
  ScratchDir dir;
  GltfWriter w = TexturedQuad(R"({"index":0})");
  w.extensions_used = {"KHR_texture_basisu", "KHR_mesh_quantization"};
  w.extensions_required = {"KHR_mesh_quantization", "KHR_texture_basisu"};
  const absl::StatusOr<Mesh> mesh = LoadMesh(dir.Write("b.glb", w.Glb()));
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument);
  const std::string message(mesh.status().message());
  EXPECT_THAT(message, HasSubstr("b.glb: extensionsRequired: \"KHR_texture_basisu\" is not supported"));
  for (const char* supported : {"KHR_draco_mesh_compression", "EXT_meshopt_compression",
                                "KHR_mesh_quantization", "KHR_texture_transform"})
    EXPECT_THAT(message, HasSubstr(supported));
}

TEST(GltfExtensionListTest, UnsupportedUsedExtensionIsAWarning) {
  ScratchDir dir;
  GltfWriter w = TexturedQuad(R"({"index":0})");
  w.extensions_used = {"KHR_materials_unlit", "KHR_texture_transform"};
  const absl::StatusOr<Mesh> mesh = LoadMesh(dir.Write("u.glb", w.Glb()));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_THAT(mesh->warnings,
              Contains(HasSubstr("u.glb: extensionsUsed: \"KHR_materials_unlit\" is not supported; ignored")));
  EXPECT_THAT(mesh->warnings, Not(Contains(HasSubstr("KHR_texture_transform\" is not"))));
}

}  // namespace
}  // namespace pb
