// Texture maps -> the files a user gets: EXR read back exactly, PNG alpha = thresholded
// localization, GLB reloads with the composite texture, dilation, and clean failures.
#include "renderer/texture_export.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "common/image_io.h"
#include "renderer/texel_map.h"
#include "renderer/uv_atlas.h"

namespace pb {
namespace {

namespace fs = std::filesystem;

struct Fixture {
  Mesh mesh;
  Similarity norm;
  TextureMaps maps;
};

// A normalized, atlased cube with maps whose values are known functions of the texel.
Fixture MakeFixture(int R) {
  Fixture f;
  auto mesh = LoadMesh("builtin:cube");
  EXPECT_TRUE(mesh.ok());
  f.mesh = *mesh;
  f.norm = NormalizeMesh(f.mesh);
  BuildUvAtlas(f.mesh);
  const TexelMap tm = BuildTexelMap(f.mesh, R);
  f.maps.resolution = R;
  f.maps.localization = Image(R, R, 1, 0.f);
  f.maps.texture = Image(R, R, 3, 0.f);
  f.maps.background = Image(R, R, 3, 0.f);
  f.maps.base = Image(R, R, 3, 0.f);
  f.maps.coverage = Image(R, R, 1, 0.f);
  for (int i = 0; i < tm.size(); ++i) {
    const int t = tm.texel[i];
    const Vec3 p = tm.point[i];
    f.maps.localization.data[t] = p.y > 0.25f ? 0.9f : 0.1f;  // top half of the cube is the edit
    f.maps.coverage.data[t] = tm.inside[i] ? 1.f : 0.5f;
    for (int c = 0; c < 3; ++c) {
      f.maps.texture.data[t * 3 + c] = c == 2 ? 1.f : 0.f;    // blue edit
      f.maps.background.data[t * 3 + c] = 0.5f;
      f.maps.base.data[t * 3 + c] = c == 0 ? 1.f : 0.f;       // red base
    }
  }
  return f;
}

std::string TempDir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("pb_export_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(p);
  return p.string();
}

TEST(TextureExport, WritesEveryFileAndTheyReadBack) {
  const Fixture f = MakeFixture(64);
  const std::string dir = TempDir("ok");
  ASSERT_TRUE(ExportTextureMaps(dir, f.maps, f.mesh, f.norm).ok());

  auto exr = ReadExr(dir + "/localization.exr");
  ASSERT_TRUE(exr.ok()) << exr.status();
  EXPECT_EQ(exr->channels, 1);
  EXPECT_EQ(exr->data, f.maps.localization.data);  // raw probabilities, bit for bit

  auto rgba = ReadImage(dir + "/texture.png");
  ASSERT_TRUE(rgba.ok());
  ASSERT_EQ(rgba->channels, 4);
  for (int i = 0; i < 64 * 64; ++i) {
    if (f.maps.coverage.data[i] != 1.f) continue;
    const float p = f.maps.localization.data[i];
    EXPECT_NEAR(rgba->data[i * 4 + 3], p > 0.5f ? p : 0.f, 1.f / 255) << "texel " << i;
    EXPECT_NEAR(rgba->data[i * 4 + 2], 1.f, 1.f / 255);
  }
  for (const char* name : {"localization.png", "background.png"}) EXPECT_TRUE(ReadImage(dir + "/" + name).ok()) << name;

  // The GLB is the mesh in its original frame with the composite p' * tex + (1 - p') * base.
  auto glb = LoadMesh(dir + "/result.glb");
  ASSERT_TRUE(glb.ok()) << glb.status();
  ASSERT_TRUE(glb->base_color.has_value());
  EXPECT_EQ(glb->num_faces(), f.mesh.num_faces());
  float max_abs = 0;
  for (const Vec3& p : glb->positions) max_abs = std::max({max_abs, std::abs(p.x), std::abs(p.y), std::abs(p.z)});
  EXPECT_NEAR(max_abs, 1.f, 1e-4);  // builtin:cube spans [-1, 1] before normalization
  const Image& tex = *glb->base_color;
  const Image composite = CompositeOverBase(f.maps, 0.5f);
  for (int i = 0; i < 64 * 64; ++i) {
    if (f.maps.coverage.data[i] != 1.f) continue;
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(tex.data[i * tex.channels + c], composite.data[i * 3 + c], 1.f / 255);
  }
  fs::remove_all(dir);
}

TEST(TextureExport, CompositeKeepsSoftValuesAboveTheThreshold) {
  const Fixture f = MakeFixture(32);
  const Image c = CompositeOverBase(f.maps, 0.5f);
  for (int i = 0; i < 32 * 32; ++i) {
    if (f.maps.coverage.data[i] == 0) continue;
    const float p = f.maps.localization.data[i] > 0.5f ? f.maps.localization.data[i] : 0.f;
    EXPECT_FLOAT_EQ(c.data[i * 3 + 0], 1 - p);  // base red
    EXPECT_FLOAT_EQ(c.data[i * 3 + 2], p);      // edit blue
  }
}

TEST(TextureExport, DilationFillsUnusedTexelsNextToCharts) {
  Image img(8, 1, 1, 0.f), cov(8, 1, 1, 0.f);
  img.data[3] = 5.f;
  cov.data[3] = 1.f;
  DilateIntoUnused(img, cov, 2);
  EXPECT_EQ(img.data[2], 5.f);
  EXPECT_EQ(img.data[1], 5.f);
  EXPECT_EQ(img.data[0], 0.f);  // three rings away: untouched after two passes
  EXPECT_EQ(img.data[5], 5.f);
  EXPECT_EQ(img.data[6], 0.f);
}

TEST(TextureExport, FailsCleanly) {
  Fixture f = MakeFixture(32);
  const std::string dir = TempDir("bad");
  TextureMaps mixed = f.maps;
  mixed.texture = Image(16, 16, 3);
  EXPECT_EQ(ExportTextureMaps(dir, mixed, f.mesh, f.norm).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(dir));
  // An output folder under a regular file cannot be created: an error, and nothing written.
  const std::string file = TempDir("file");
  std::ofstream(file) << "x";
  EXPECT_FALSE(ExportTextureMaps(file + "/out", f.maps, f.mesh, f.norm).ok());
  fs::remove(file);
}

}  // namespace
}  // namespace pb
