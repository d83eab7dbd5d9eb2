// End-to-end tests of `paintbrush preview`: the binary runs as a real subprocess.
#include <algorithm>
#include <filesystem>
#include <string>
#include <utility>

#include "common/image_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/cli/cli_test_util.h"

namespace pb::cli_test {
namespace {

using ::testing::HasSubstr;

constexpr int kGap = 4;  // pixels between contact-sheet cells (renderer/preview.h)

// Share of pixels that are not background white.
double CoveredFraction(const Image& image) {
  size_t covered = 0;
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x)
      if (image.at(x, y, 0) < 0.95f || image.at(x, y, 1) < 0.95f || image.at(x, y, 2) < 0.95f)
        ++covered;
  return double(covered) / (double(image.width) * image.height);
}

// `views` tiles of `tile` pixels, four per row (fewer columns when there are fewer views).
void ExpectSheetSize(const Image& image, int views, int tile) {
  const int columns = std::min(views, 4);
  const int rows = (views + 3) / 4;
  EXPECT_EQ(image.width, columns * tile + (columns - 1) * kGap);
  EXPECT_EQ(image.height, rows * tile + (rows - 1) * kGap);
}

TEST(PreviewCliTest, WritesAContactSheetOfTheBuiltinCube) {
  ScratchDir dir;
  struct Case {
    int views, tile;
  };
  for (const Case c : {Case{6, 32}, Case{3, 40}, Case{8, 16}}) {
    const std::string png = dir / ("cube-" + std::to_string(c.views) + ".png");
    const CommandResult r =
        RunPaintbrush({"preview", "--mesh", "builtin:cube", "--out", png, "--views",
                       std::to_string(c.views), "--size", std::to_string(c.tile)});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const absl::StatusOr<Image> image = ReadImage(png);
    ASSERT_TRUE(image.ok()) << image.status();
    ExpectSheetSize(*image, c.views, c.tile);
    EXPECT_GT(CoveredFraction(*image), 0.05) << png << " is (nearly) all white";
  }
}

TEST(PreviewCliTest, PreviewsTheResultOfAnEdit) {
  const std::string out = SharedTinyEdit(7);
  ASSERT_FALSE(out.empty());
  ScratchDir dir;
  const std::string png = dir / "result.png";
  const CommandResult r = RunPaintbrush(
      {"preview", "--mesh", out + "/result.glb", "--out", png, "--views", "4", "--size", "32"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const absl::StatusOr<Image> image = ReadImage(png);
  ASSERT_TRUE(image.ok()) << image.status();
  ExpectSheetSize(*image, 4, 32);
  EXPECT_GT(CoveredFraction(*image), 0.05);
}

TEST(PreviewCliTest, MissingMeshIsAnErrorNamingTheFile) {
  ScratchDir dir;
  const std::string mesh = dir / "no_such_mesh.glb";
  const std::string png = dir / "preview.png";
  const CommandResult r = RunPaintbrush({"preview", "--mesh", mesh, "--out", png});
  EXPECT_GT(r.exit_code, 0);
  EXPECT_THAT(r.err, HasSubstr(mesh));
  EXPECT_FALSE(std::filesystem::exists(png));
}

TEST(PreviewCliTest, RejectsBadSizes) {
  ScratchDir dir;
  const std::string png = dir / "preview.png";
  for (const auto& [flag, value] :
       {std::pair<std::string, std::string>{"--views", "0"}, {"--size", "4"}, {"--views", "x"}}) {
    const CommandResult r =
        RunPaintbrush({"preview", "--mesh", "builtin:cube", "--out", png, flag, value});
    EXPECT_GT(r.exit_code, 0) << flag << " " << value;
    EXPECT_THAT(r.err, HasSubstr(flag));
  }
  EXPECT_FALSE(std::filesystem::exists(png));
}

TEST(PreviewCliTest, BeforeAndAfterAreTwoRowsOfTheSameViews) {
  ScratchDir dir;
  const std::string png = dir / "before_after.png";
  const CommandResult r = RunPaintbrush({"preview", "--before", "builtin:sphere", "--mesh", "builtin:cube", "--views",
                                         "3", "--size", "32", "--out", png});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("before: builtin:sphere"));
  const Image image = ReadImage(png).value();
  EXPECT_EQ(image.width, 3 * 32 + 2 * kGap);
  EXPECT_EQ(image.height, 2 * 32 + kGap);
  // Row 1 is the sphere, row 2 the cube: their first tiles differ.
  double diff = 0;
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x) diff += std::fabs(image.at(x, y, 0) - image.at(x, y + 32 + kGap, 0));
  EXPECT_GT(diff, 20);
  const CommandResult bad = RunPaintbrush({"preview", "--before", "missing.obj", "--out", png});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_THAT(bad.err, HasSubstr("--before"));
}

}  // namespace
}  // namespace pb::cli_test
