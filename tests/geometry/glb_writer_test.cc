#include "renderer/glb_writer.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "common/atomic_file.h"
#include "common/image_io.h"
#include "tests/support/run_command.h"

namespace pb {
namespace {

namespace fs = std::filesystem;

// A cube of half-size `h` around `centre`: 8 shared positions and 6 sides with 4 UVs of their
// own each (tiles of a 3x2 grid), so every edge is a UV seam. With `flat_normals` each side
// also gets its own normal index.
Mesh TexturedCube(Vec3 centre, float h, bool flat_normals) {
  Mesh mesh;
  for (int i = 0; i < 8; ++i)
    mesh.positions.push_back(centre + Vec3{i & 1 ? h : -h, i & 2 ? h : -h, i & 4 ? h : -h});
  auto position_index = [](Vec3 d) { return (d.x > 0) | (d.y > 0) << 1 | (d.z > 0) << 2; };
  const Vec3 axes[3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int side = 0; side < 6; ++side) {
    const int a = side / 2;
    const float s = side % 2 ? 1.f : -1.f;
    const Vec3 n = axes[a] * s;
    Vec3 u = axes[(a + 1) % 3], v = axes[(a + 2) % 3];
    if (s < 0) std::swap(u, v);  // keeps u x v = n, so corners run counter-clockwise outside
    const Vec3 corners[4] = {n - u - v, n + u - v, n + u + v, n - u + v};
    const float u0 = (side % 3 + 0.1f) / 3, u1 = (side % 3 + 0.9f) / 3;
    const float v0 = (side / 3 + 0.1f) / 2, v1 = (side / 3 + 0.9f) / 2;
    const Vec2 tile[4] = {{u0, v0}, {u1, v0}, {u1, v1}, {u0, v1}};
    const int base = int(mesh.uvs.size());
    int p[4];
    for (int k = 0; k < 4; ++k) {
      p[k] = position_index(corners[k]);
      mesh.uvs.push_back(tile[k]);
    }
    mesh.faces.push_back({p[0], p[1], p[2]});
    mesh.faces.push_back({p[0], p[2], p[3]});
    mesh.face_uvs.push_back({base, base + 1, base + 2});
    mesh.face_uvs.push_back({base, base + 2, base + 3});
    if (flat_normals) {
      mesh.normals.push_back(n);
      mesh.face_normals.push_back({side, side, side});
      mesh.face_normals.push_back({side, side, side});
    }
  }
  return mesh;
}

// A flat (w+1) x (h+1) vertex grid in z = 0 with UVs equal to the grid coordinates.
Mesh Grid(int w, int h) {
  Mesh mesh;
  for (int y = 0; y <= h; ++y)
    for (int x = 0; x <= w; ++x) {
      mesh.positions.push_back({float(x), float(y), 0});
      mesh.uvs.push_back({float(x) / w, float(y) / h});
    }
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int i = y * (w + 1) + x;
      mesh.faces.push_back({i, i + 1, i + w + 2});
      mesh.faces.push_back({i, i + w + 2, i + w + 1});
    }
  mesh.face_uvs = mesh.faces;
  return mesh;
}

// Every value on the 8-bit grid, so the PNG stores it exactly.
Image Texture(int w, int h, int c) {
  Image image(w, h, c);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < c; ++k) image.at(x, y, k) = ((x * 37 + y * 101 + k * 53) % 256) / 255.f;
  return image;
}

// Reads accessor `index` as floats (FLOAT) or integers (indices), honouring byteStride.
std::vector<double> ReadAccessor(const tinygltf::Model& model, int index) {
  const tinygltf::Accessor& accessor = model.accessors.at(index);
  const tinygltf::BufferView& view = model.bufferViews.at(accessor.bufferView);
  const unsigned char* data =
      model.buffers.at(view.buffer).data.data() + view.byteOffset + accessor.byteOffset;
  const int components = tinygltf::GetNumComponentsInType(accessor.type);
  const int size = tinygltf::GetComponentSizeInBytes(accessor.componentType);
  const size_t stride = view.byteStride ? view.byteStride : size_t(components) * size;
  std::vector<double> out;
  for (size_t i = 0; i < accessor.count; ++i)
    for (int c = 0; c < components; ++c) {
      const unsigned char* p = data + i * stride + c * size;
      if (accessor.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT) {
        float v;
        std::memcpy(&v, p, 4);
        out.push_back(v);
      } else if (accessor.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) {
        uint16_t v;
        std::memcpy(&v, p, 2);
        out.push_back(v);
      } else {
        uint32_t v;
        std::memcpy(&v, p, 4);
        out.push_back(v);
      }
    }
  return out;
}

using test_support::RunCommand;

class GlbWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("pb_glb_writer_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  static tinygltf::Model Load(const std::string& path) {
    tinygltf::Model model;
    tinygltf::TinyGLTF loader;
    std::string err, warn;
    EXPECT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, path)) << err;
    EXPECT_TRUE(err.empty()) << err;
    EXPECT_TRUE(warn.empty()) << warn;
    return model;
  }

  // Runs the Khronos validator through tools/validate_gltf.mjs; returns its JSON line.
  static std::string Validate(const std::string& path, int* status) {
    RunCommand("command -v node", status);
    if (*status != 0) {
      ADD_FAILURE() << "node is not installed: run tools/setup";
      return "";
    }
    const std::string out =
        RunCommand("node '" PB_SOURCE_DIR "/tools/validate_gltf.mjs' '" + path + "'", status);
    if (*status == 2)
      ADD_FAILURE() << "the glTF validator could not run (run tools/setup to install "
                       "gltf-validator into tools/node_modules):\n"
                    << out;
    return out;
  }

  fs::path dir_;
};

TEST_F(GlbWriterTest, ReloadedCubeMatchesTheMeshInItsOriginalFrame) {
  const Mesh mesh = TexturedCube({0.2f, 0.25f, -0.1f}, 0.6f, /*flat_normals=*/true);
  const Image texture = Texture(6, 4, 3);
  GlbOptions options;
  options.scale = 0.5f;
  options.translate = {0.1f, -0.2f, 0.3f};
  options.generator = "paintbrush-test";
  const std::string path = Path("cube.glb");
  ASSERT_TRUE(WriteGlb(path, mesh, texture, options).ok());

  const tinygltf::Model model = Load(path);
  EXPECT_EQ(model.asset.version, "2.0");
  EXPECT_EQ(model.asset.generator, "paintbrush-test");
  ASSERT_EQ(model.scenes.size(), 1u);
  ASSERT_EQ(model.nodes.size(), 1u);
  EXPECT_EQ(model.nodes[0].mesh, 0);
  ASSERT_EQ(model.meshes.size(), 1u);
  ASSERT_EQ(model.meshes[0].primitives.size(), 1u);
  const tinygltf::Primitive& primitive = model.meshes[0].primitives[0];
  EXPECT_EQ(primitive.mode, TINYGLTF_MODE_TRIANGLES);
  for (const tinygltf::BufferView& view : model.bufferViews) EXPECT_EQ(view.byteOffset % 4, 0u);

  const std::vector<double> positions = ReadAccessor(model, primitive.attributes.at("POSITION"));
  const std::vector<double> normals = ReadAccessor(model, primitive.attributes.at("NORMAL"));
  const std::vector<double> uvs = ReadAccessor(model, primitive.attributes.at("TEXCOORD_0"));
  const std::vector<double> indices = ReadAccessor(model, primitive.indices);
  // Each of the 6 sides has its own 4 UV corners: 24 distinct (position, uv, normal) triples.
  ASSERT_EQ(positions.size(), 24u * 3);
  ASSERT_EQ(uvs.size(), 24u * 2);
  ASSERT_EQ(indices.size(), mesh.faces.size() * 3);
  EXPECT_EQ(model.accessors[primitive.indices].componentType,
            TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);

  for (size_t f = 0; f < mesh.faces.size(); ++f)
    for (int k = 0; k < 3; ++k) {
      const size_t v = size_t(indices[3 * f + k]);
      ASSERT_LT(v, 24u);
      const Vec3 p = mesh.positions[mesh.faces[f][k]];
      const Vec3 back =
          Vec3{float(positions[3 * v]), float(positions[3 * v + 1]), float(positions[3 * v + 2])} *
              options.scale +
          options.translate;
      EXPECT_NEAR(back.x, p.x, 1e-6) << "face " << f << " corner " << k;
      EXPECT_NEAR(back.y, p.y, 1e-6) << "face " << f << " corner " << k;
      EXPECT_NEAR(back.z, p.z, 1e-6) << "face " << f << " corner " << k;
      const Vec2 uv = mesh.uvs[mesh.face_uvs[f][k]];
      EXPECT_NEAR(uvs[2 * v], uv.x, 1e-6);
      EXPECT_NEAR(1 - uvs[2 * v + 1], uv.y, 1e-6);  // glTF puts v = 0 at the top row
      const Vec3 n = mesh.normals[mesh.face_normals[f][k]];
      EXPECT_NEAR(normals[3 * v], n.x, 1e-6);
      EXPECT_NEAR(normals[3 * v + 1], n.y, 1e-6);
      EXPECT_NEAR(normals[3 * v + 2], n.z, 1e-6);
    }

  // min/max must be the exact extremes of the stored floats, and the cube's bounds.
  const tinygltf::Accessor& pa = model.accessors[primitive.attributes.at("POSITION")];
  ASSERT_EQ(pa.minValues.size(), 3u);
  ASSERT_EQ(pa.maxValues.size(), 3u);
  const float centre[3] = {0.2f, 0.25f, -0.1f}, translate[3] = {0.1f, -0.2f, 0.3f};
  for (int c = 0; c < 3; ++c) {
    double lo = std::numeric_limits<double>::max(), hi = -lo;
    for (size_t v = 0; v < 24; ++v) {
      lo = std::min(lo, positions[3 * v + c]);
      hi = std::max(hi, positions[3 * v + c]);
    }
    EXPECT_EQ(pa.minValues[c], lo);
    EXPECT_EQ(pa.maxValues[c], hi);
    EXPECT_NEAR(lo, (centre[c] - 0.6 - translate[c]) / 0.5, 1e-5);
    EXPECT_NEAR(hi, (centre[c] + 0.6 - translate[c]) / 0.5, 1e-5);
  }

  ASSERT_EQ(model.materials.size(), 1u);
  const tinygltf::Material& material = model.materials[0];
  EXPECT_EQ(primitive.material, 0);
  EXPECT_TRUE(material.doubleSided);
  EXPECT_EQ(material.pbrMetallicRoughness.metallicFactor, 0);
  EXPECT_GT(material.pbrMetallicRoughness.roughnessFactor, 0.5);
  EXPECT_LT(material.pbrMetallicRoughness.roughnessFactor, 1.0);
  const int texture_index = material.pbrMetallicRoughness.baseColorTexture.index;
  ASSERT_GE(texture_index, 0);
  ASSERT_LT(size_t(texture_index), model.textures.size());
  const tinygltf::Texture& gltf_texture = model.textures[texture_index];
  ASSERT_GE(gltf_texture.sampler, 0);
  const tinygltf::Image& image = model.images.at(gltf_texture.source);
  EXPECT_EQ(image.mimeType, "image/png");
  ASSERT_GE(image.bufferView, 0);
  // tinygltf decodes to RGBA, so decode the embedded PNG itself to see what was stored.
  const tinygltf::BufferView& png_view = model.bufferViews.at(image.bufferView);
  absl::StatusOr<Image> png =
      DecodeImage(model.buffers.at(png_view.buffer).data.data() + png_view.byteOffset,
                  png_view.byteLength, "embedded base colour");
  ASSERT_TRUE(png.ok()) << png.status();
  ASSERT_EQ(png->width, 6);
  ASSERT_EQ(png->height, 4);
  ASSERT_EQ(png->channels, 3);
  EXPECT_EQ(png->data, texture.data);  // on the 8-bit grid, so exact
  EXPECT_EQ(image.width, 6);
  EXPECT_EQ(image.height, 4);
}

TEST_F(GlbWriterTest, MissingNormalsBecomeAreaWeightedSmoothNormals) {
  // Two triangles meeting on the y axis: A lies in z = 0 with area 1, B in x = 0 with area 0.5.
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {0, 1, 0}, {-2, 0.5f, 0}, {0, 0.5f, 1}};
  mesh.faces = {{0, 1, 2}, {1, 0, 3}};
  mesh.uvs = {{0, 0}, {0, 1}, {1, 0}, {1, 1}};
  mesh.face_uvs = mesh.faces;
  const std::string path = Path("tent.glb");
  ASSERT_TRUE(WriteGlb(path, mesh, Texture(2, 2, 3)).ok());

  const tinygltf::Model model = Load(path);
  const tinygltf::Primitive& primitive = model.meshes.at(0).primitives.at(0);
  const std::vector<double> positions = ReadAccessor(model, primitive.attributes.at("POSITION"));
  const std::vector<double> normals = ReadAccessor(model, primitive.attributes.at("NORMAL"));
  ASSERT_EQ(positions.size(), 12u);
  const double s5 = std::sqrt(5.0);
  for (size_t v = 0; v < 4; ++v) {
    // Identify the vertex by its position: the vertex order is the writer's business.
    const double x = positions[3 * v], z = positions[3 * v + 2];
    const double* n = &normals[3 * v];
    if (x < -1) {  // only on A
      EXPECT_NEAR(n[0], 0, 1e-6);
      EXPECT_NEAR(n[2], 1, 1e-6);
    } else if (z > 0.5) {  // only on B
      EXPECT_NEAR(n[0], -1, 1e-6);
      EXPECT_NEAR(n[2], 0, 1e-6);
    } else {  // shared: twice-area weights 2 and 1 give (-1, 0, 2) / sqrt(5)
      EXPECT_NEAR(n[0], -1 / s5, 1e-6);
      EXPECT_NEAR(n[1], 0, 1e-6);
      EXPECT_NEAR(n[2], 2 / s5, 1e-6);
    }
  }
}

TEST_F(GlbWriterTest, SmoothCubeNormalsAreUnitAndPointOutwards) {
  const Vec3 centre{1, 2, 3};
  Mesh mesh = TexturedCube(centre, 1, /*flat_normals=*/false);
  const std::string path = Path("smooth.glb");
  ASSERT_TRUE(WriteGlb(path, mesh, Texture(3, 3, 4)).ok());
  const tinygltf::Model model = Load(path);
  const tinygltf::Primitive& primitive = model.meshes.at(0).primitives.at(0);
  const std::vector<double> positions = ReadAccessor(model, primitive.attributes.at("POSITION"));
  const std::vector<double> normals = ReadAccessor(model, primitive.attributes.at("NORMAL"));
  ASSERT_EQ(positions.size(), 24u * 3);  // still split at the UV seams
  for (size_t v = 0; v < 24; ++v) {
    const Vec3 n{float(normals[3 * v]), float(normals[3 * v + 1]), float(normals[3 * v + 2])};
    const Vec3 out =
        Vec3{float(positions[3 * v]), float(positions[3 * v + 1]), float(positions[3 * v + 2])} -
        centre;
    EXPECT_NEAR(Length(n), 1, 1e-6);
    // Every face at a corner faces away from the centre, so any positive blend does too.
    EXPECT_GT(Dot(n, out), 0.5f) << "vertex " << v;
  }
}

TEST_F(GlbWriterTest, UnusableInputNormalsFallBackToUnitNormals) {
  Mesh mesh = TexturedCube({0, 0, 0}, 1, /*flat_normals=*/true);
  mesh.normals[0] = {0, 0, 0};
  mesh.normals[1] = {std::numeric_limits<float>::quiet_NaN(), 0, 0};
  mesh.normals[2] = {0, 0, 7};  // not unit: rescaled
  absl::StatusOr<std::string> bytes = EncodeGlb(mesh, Texture(2, 2, 3));
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromMemory(&model, &err, &warn,
                                          reinterpret_cast<const unsigned char*>(bytes->data()),
                                          unsigned(bytes->size())))
      << err;
  const std::vector<double> normals =
      ReadAccessor(model, model.meshes.at(0).primitives.at(0).attributes.at("NORMAL"));
  for (size_t v = 0; v < normals.size() / 3; ++v) {
    const Vec3 n{float(normals[3 * v]), float(normals[3 * v + 1]), float(normals[3 * v + 2])};
    EXPECT_NEAR(Length(n), 1, 1e-6) << "vertex " << v;
  }
}

class GlbIndexTypeTest : public GlbWriterTest,
                         public ::testing::WithParamInterface<std::pair<int, int>> {};

TEST_P(GlbIndexTypeTest, ShortIndicesOnlyBelow65536Vertices) {
  const auto [w, h] = GetParam();
  const Mesh mesh = Grid(w, h);
  const size_t num_vertices = size_t(w + 1) * (h + 1);
  const std::string path = Path("grid.glb");
  ASSERT_TRUE(WriteGlb(path, mesh, Texture(4, 4, 3)).ok());
  const tinygltf::Model model = Load(path);
  const tinygltf::Primitive& primitive = model.meshes.at(0).primitives.at(0);
  const tinygltf::Accessor& index_accessor = model.accessors.at(primitive.indices);
  // 65535 is the primitive-restart value of 16-bit indices, so it may not be used as an index.
  EXPECT_EQ(index_accessor.componentType, num_vertices < 65536
                                              ? TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT
                                              : TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);
  const std::vector<double> indices = ReadAccessor(model, primitive.indices);
  const std::vector<double> positions = ReadAccessor(model, primitive.attributes.at("POSITION"));
  ASSERT_EQ(positions.size(), num_vertices * 3);
  ASSERT_EQ(indices.size(), mesh.faces.size() * 3);
  EXPECT_EQ(*std::max_element(indices.begin(), indices.end()), double(num_vertices - 1));
  for (size_t f = 0; f < mesh.faces.size(); f += 997)
    for (int k = 0; k < 3; ++k) {
      const size_t v = size_t(indices[3 * f + k]);
      const Vec3 p = mesh.positions[mesh.faces[f][k]];
      EXPECT_EQ(positions[3 * v], p.x);
      EXPECT_EQ(positions[3 * v + 1], p.y);
    }
}

// (w + 1) * (h + 1) vertices: 65535 = 255 * 257 and 65536 = 256 * 256.
INSTANTIATE_TEST_SUITE_P(Boundary, GlbIndexTypeTest,
                         ::testing::Values(std::make_pair(254, 256), std::make_pair(255, 255)));

TEST_F(GlbWriterTest, KhronosValidatorReportsNoErrorsOrWarnings) {
  const std::string path = Path("valid.glb");
  GlbOptions options;
  options.scale = 0.7f;
  options.translate = {0, 0.25f, 0};
  ASSERT_TRUE(
      WriteGlb(path, TexturedCube({0, 0.25f, 0}, 0.5f, false), Texture(8, 8, 3), options).ok());
  int status = 0;
  const std::string report = Validate(path, &status);
  EXPECT_EQ(status, 0) << report;
  EXPECT_NE(report.find("\"numErrors\":0"), std::string::npos) << report;
  EXPECT_NE(report.find("\"numWarnings\":0"), std::string::npos) << report;
}

TEST_F(GlbWriterTest, KhronosValidatorCatchesABrokenFile) {
  // Proves the check above can fail: a GLB cut in half must be reported.
  absl::StatusOr<std::string> bytes = EncodeGlb(TexturedCube({0, 0, 0}, 1, true), Texture(4, 4, 3));
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  const std::string path = Path("broken.glb");
  ASSERT_TRUE(WriteFileAtomic(path, bytes->substr(0, bytes->size() / 2)).ok());
  int status = 0;
  const std::string report = Validate(path, &status);
  EXPECT_EQ(status, 1) << report;
  EXPECT_EQ(report.find("\"numErrors\":0"), std::string::npos) << report;
}

TEST_F(GlbWriterTest, UnwritableTargetsFailAndLeaveNoFile) {
  const Mesh mesh = TexturedCube({0, 0, 0}, 1, true);
  const Image texture = Texture(2, 2, 3);
  // Tests run as root, so permissions prove nothing; a missing folder or a folder in the way
  // fails for anyone.
  EXPECT_FALSE(WriteGlb(Path("missing/sub/out.glb"), mesh, texture).ok());
  EXPECT_FALSE(fs::exists(Path("missing")));
  fs::create_directories(Path("taken.glb/inner"));
  EXPECT_FALSE(WriteGlb(Path("taken.glb"), mesh, texture).ok());
  EXPECT_TRUE(fs::is_directory(Path("taken.glb/inner")));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1)
      << "a temporary file was left behind";
}

TEST_F(GlbWriterTest, InvalidInputKeepsTheExistingFile) {
  const std::string path = Path("keep.glb");
  ASSERT_TRUE(WriteFileAtomic(path, "previous export").ok());
  Mesh mesh = TexturedCube({0, 0, 0}, 1, false);
  mesh.face_uvs[3][1] = 99;
  const absl::Status status = WriteGlb(path, mesh, Texture(2, 2, 3));
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find(path), std::string::npos) << status;
  EXPECT_NE(status.message().find("face_uvs[3][1]"), std::string::npos) << status;
  EXPECT_EQ(*ReadFile(path), "previous export");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1);
}

TEST(GlbEncodeTest, RejectsInvalidInputsWithClearErrors) {
  const Mesh cube = TexturedCube({0, 0, 0}, 1, true);
  const Image texture = Texture(2, 2, 3);
  auto error = [&](const Mesh& mesh, const Image& image, const GlbOptions& options = {}) {
    const absl::StatusOr<std::string> bytes = EncodeGlb(mesh, image, options);
    return bytes.ok() ? std::string("OK") : std::string(bytes.status().message());
  };
  auto contains = [](const std::string& haystack, const std::string& needle) {
    return haystack.find(needle) != std::string::npos;
  };

  Mesh no_uvs = cube;
  no_uvs.face_uvs.clear();
  EXPECT_TRUE(contains(error(no_uvs, texture), "no UVs")) << error(no_uvs, texture);
  EXPECT_TRUE(absl::IsFailedPrecondition(EncodeGlb(no_uvs, texture).status()));

  Mesh short_uvs = cube;
  short_uvs.face_uvs.pop_back();
  EXPECT_TRUE(contains(error(short_uvs, texture), "face_uvs has 11 entries for 12 faces"));

  Mesh bad_position = cube;
  bad_position.faces[5][2] = 8;
  EXPECT_TRUE(contains(error(bad_position, texture), "faces[5][2] = 8"));

  Mesh bad_normal = cube;
  bad_normal.face_normals[0][0] = -1;
  EXPECT_TRUE(contains(error(bad_normal, texture), "face_normals[0][0]"));

  Mesh per_position_mismatch = cube;
  per_position_mismatch.face_normals.clear();  // 6 normals cannot be per position (8)
  EXPECT_TRUE(contains(error(per_position_mismatch, texture), "normals must be per position"));

  Mesh nan = cube;
  nan.positions[2].y = std::numeric_limits<float>::quiet_NaN();
  EXPECT_TRUE(contains(error(nan, texture), "positions[2] is not finite"));
  Mesh nan_uv = cube;
  nan_uv.uvs[4].x = std::numeric_limits<float>::infinity();
  EXPECT_TRUE(contains(error(nan_uv, texture), "uvs[4] is not finite"));

  EXPECT_TRUE(contains(error(Mesh(), texture), "no faces"));
  EXPECT_TRUE(contains(error(cube, Image()), "base colour texture"));
  Image five(2, 2, 5);
  EXPECT_TRUE(contains(error(cube, five), "base colour texture"));

  GlbOptions zero_scale;
  zero_scale.scale = 0;
  EXPECT_TRUE(contains(error(cube, texture, zero_scale), "scale"));
  GlbOptions tiny_scale;
  tiny_scale.scale = 1e-39f;  // positions / scale overflow float
  EXPECT_TRUE(contains(error(cube, texture, tiny_scale), "not finite after"));

  Mesh degenerate = cube;
  for (Tri& t : degenerate.faces) t = {0, 0, 0};
  for (Tri& t : degenerate.face_uvs) t = {0, 0, 0};
  EXPECT_TRUE(contains(error(degenerate, texture), "degenerate"));
}

}  // namespace
}  // namespace pb
