#include "renderer/preview.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "common/image_io.h"

namespace pb {
namespace {

// The unit quad [-1, 1]^2 at z = 0 with UVs (0, 0) at its bottom-left corner.
Mesh UvQuad() {
  Mesh mesh;
  mesh.positions = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}};
  mesh.faces = {{0, 1, 2}, {0, 2, 3}};
  mesh.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  mesh.face_uvs = mesh.faces;
  return mesh;
}

Camera AxisCamera() {
  Camera camera;
  camera.eye = {0, 0, 3};
  camera.target = {0, 0, 0};
  return camera;
}

const Vec3 kColors[4] = {
    {0.9f, 0.1f, 0.2f}, {0.1f, 0.8f, 0.3f}, {0.2f, 0.3f, 0.9f}, {0.9f, 0.8f, 0.1f}};

// 8x8 texture of four 4x4 blocks: kColors[0] top-left, [1] top-right, [2] bottom-left,
// [3] bottom-right (row 0 is the top of the image).
Image Checker() {
  Image image(8, 8, 3);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x)
      for (int c = 0; c < 3; ++c) image.at(x, y, c) = kColors[(y / 4) * 2 + x / 4][c];
  return image;
}

// Where the ray through pixel (x, y) hits the plane z = 0, and the headlight factor there.
struct QuadHit {
  float x, y, light;
};
QuadHit HitQuad(const Camera& camera, int x, int y, int size) {
  const double f = camera.Projection()(0, 0);
  const double dx = ((x + 0.5) / size * 2 - 1) / f, dy = (1 - (y + 0.5) / size * 2) / f;
  const double t = camera.eye.z;  // the ray (dx, dy, -1) from the eye reaches z = 0 at t
  const double cosine = 1 / std::sqrt(dx * dx + dy * dy + 1);
  return {float(dx * t), float(dy * t), float(0.35 + 0.65 * cosine)};
}

void ExpectColor(const Image& image, int x, int y, Vec3 expected, float tol = 2e-3f) {
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(image.at(x, y, c), expected[c], tol) << x << "," << y;
}

TEST(RenderShadedTest, TexturedQuadShowsTheCheckerTheRightWayUp) {
  Mesh mesh = UvQuad();
  mesh.base_color = Checker();
  const Camera camera = AxisCamera();
  const int size = 64;
  const Image image = RenderShaded(mesh, camera, size);
  ASSERT_EQ(image.width, size);
  ASSERT_EQ(image.height, size);
  ASSERT_EQ(image.channels, 3);
  int checked[4] = {0, 0, 0, 0};
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const QuadHit hit = HitQuad(camera, x, y, size);
      const float u = (hit.x + 1) / 2, v = (hit.y + 1) / 2;
      // Bilinear lookups stay inside one block more than half a texel (1/16) from its edge.
      const auto clear = [](float s) {
        return std::fabs(s - 0.5f) > 0.07f && s > 0.01f && s < 0.99f;
      };
      if (!clear(u) || !clear(v)) continue;
      const int block = (v > 0.5f ? 0 : 2) + (u > 0.5f ? 1 : 0);  // v = 1 is the top row
      ExpectColor(image, x, y, kColors[block] * hit.light);
      ++checked[block];
    }
  }
  for (int n : checked) EXPECT_GT(n, 50);
  // The upper-left quarter of the picture shows the texture's upper-left block.
  EXPECT_GT(image.at(16, 16, 0), 2 * image.at(16, 16, 1));
}

TEST(RenderShadedTest, OverrideTextureAndFactorApply) {
  Mesh mesh = UvQuad();
  mesh.base_color = Checker();
  mesh.base_color_factor = {0.5f, 1.f, 0.25f};
  const Image flat(2, 2, 3, 0.6f);
  const Camera camera = AxisCamera();
  const Image image = RenderShaded(mesh, camera, 32, &flat);
  const QuadHit hit = HitQuad(camera, 10, 20, 32);
  ExpectColor(image, 10, 20, Vec3{0.3f, 0.6f, 0.15f} * hit.light);
}

TEST(RenderShadedTest, WithoutTextureOrUvsTheMeshIsGray) {
  const Camera camera = AxisCamera();
  const QuadHit hit = HitQuad(camera, 12, 9, 32);
  const Vec3 gray{0.71f, 0.71f, 0.71f};
  Mesh plain = UvQuad();
  ExpectColor(RenderShaded(plain, camera, 32), 12, 9, gray * hit.light);
  Mesh no_uvs = UvQuad();
  no_uvs.face_uvs.clear();
  no_uvs.base_color = Checker();
  ExpectColor(RenderShaded(no_uvs, camera, 32), 12, 9, gray * hit.light);
  Mesh bad_uvs = UvQuad();
  bad_uvs.face_uvs[0] = {0, 1, 9};
  bad_uvs.base_color = Checker();
  const Image image = RenderShaded(bad_uvs, camera, 32);  // no crash; that face is gray
  for (float v : image.data) EXPECT_TRUE(v >= 0 && v <= 1);
}

TEST(RenderShadedTest, BackgroundIsWhiteAndSupersamplingKeepsTheInterior) {
  Mesh mesh = UvQuad();
  for (Vec3& p : mesh.positions) p = p * 0.5f;
  const Camera camera = AxisCamera();
  const Image one = RenderShaded(mesh, camera, 32);
  const Image two = RenderShaded(mesh, camera, 32, nullptr, 2);
  ASSERT_EQ(two.width, 32);
  ASSERT_EQ(two.height, 32);
  ExpectColor(one, 0, 0, {1, 1, 1}, 0);
  ExpectColor(two, 31, 31, {1, 1, 1}, 0);
  ExpectColor(two, 16, 15, {one.at(16, 15, 0), one.at(16, 15, 1), one.at(16, 15, 2)}, 2e-3f);
  // Somewhere on the outline a pixel is part quad, part background.
  bool blended = false;
  for (float v : two.data) blended |= v > 0.75f && v < 0.95f;
  EXPECT_TRUE(blended);
  EXPECT_TRUE(RenderShaded(mesh, camera, 0).empty());
}

TEST(ContactSheetTest, TilesGoRowByRowWithGaps) {
  std::vector<Image> tiles;
  for (int n = 0; n < 3; ++n) tiles.emplace_back(2, 3, 3, 0.1f * (n + 1));
  tiles[2] = Image(2, 3, 1, 0.4f);  // gray spreads to RGB
  const Image sheet = ContactSheet(tiles, 2, 0.9f);
  ASSERT_EQ(sheet.width, 2 * 2 + 4);
  ASSERT_EQ(sheet.height, 2 * 3 + 4);
  ASSERT_EQ(sheet.channels, 3);
  for (int c = 0; c < 3; ++c) {
    EXPECT_FLOAT_EQ(sheet.at(1, 2, c), 0.1f);  // tile 0, top-left
    EXPECT_FLOAT_EQ(sheet.at(6, 0, c), 0.2f);  // tile 1, right of a 4-pixel gap
    EXPECT_FLOAT_EQ(sheet.at(3, 1, c), 0.9f);  // the gap
    EXPECT_FLOAT_EQ(sheet.at(0, 7, c), 0.4f);  // tile 2, second row
    EXPECT_FLOAT_EQ(sheet.at(0, 4, c), 0.9f);
    EXPECT_FLOAT_EQ(sheet.at(7, 9, c), 0.9f);  // the empty cell
  }
  EXPECT_TRUE(ContactSheet({}, 3).empty());
  EXPECT_EQ(ContactSheet(tiles, 0).width, 3 * 2 + 2 * 4);  // one row
}

// A closed octahedron around (0, 0.25, 0), the frame TurntableCameras look at.
Mesh Octahedron() {
  Mesh mesh;
  const float r = 0.5f, c = 0.25f;
  mesh.positions = {{r, c, 0}, {-r, c, 0}, {0, c + r, 0}, {0, c - r, 0}, {0, c, r}, {0, c, -r}};
  mesh.faces = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return mesh;
}

TEST(TurntablePreviewTest, WritesAPngWithOneTilePerView) {
  const std::string path = testing::TempDir() + "/raster_preview_test.png";
  std::filesystem::remove(path);
  ASSERT_TRUE(WriteTurntablePreview(Octahedron(), path, 6, 40).ok());
  ASSERT_GT(std::filesystem::file_size(path), 0u);
  const absl::StatusOr<Image> image = ReadImage(path);
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->width, 4 * 40 + 3 * 4);
  EXPECT_EQ(image->height, 2 * 40 + 4);
  // Each view shows the object in the middle of a white frame.
  for (int n = 0; n < 6; ++n) {
    const int ox = (n % 4) * 44, oy = (n / 4) * 44;
    EXPECT_LT(image->at(ox + 20, oy + 20, 0), 0.9f) << "view " << n;
    EXPECT_FLOAT_EQ(image->at(ox, oy, 0), 1.f) << "view " << n;
  }
  std::filesystem::remove(path);
}

TEST(TurntablePreviewTest, RejectsBadArguments) {
  const std::string path = testing::TempDir() + "/raster_preview_bad.png";
  EXPECT_EQ(WriteTurntablePreview(Octahedron(), path, 0).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteTurntablePreview(Octahedron(), path, 4, -1).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteTurntablePreview(Octahedron(), path, 4, 1 << 20).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(WriteTurntablePreview(Mesh{}, path).ok());
  EXPECT_FALSE(WriteTurntablePreview(Octahedron(), "/nonexistent-dir/x/preview.png", 1, 8).ok());
  EXPECT_FALSE(std::filesystem::exists(path));
}

}  // namespace
}  // namespace pb
