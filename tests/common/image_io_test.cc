#include "common/image_io.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iterator>
#include <limits>
#include <string>

#include "common/atomic_file.h"
#include "common/rng.h"
#include "tests/support/run_command.h"

namespace pb {
namespace {

namespace fs = std::filesystem;

class ImageIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("pb_image_io_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
};

// Odd, non-square sizes catch row/column stride mix-ups.
Image RandomImage(int w, int h, int c, float lo, float hi, uint64_t seed) {
  Image img(w, h, c);
  Rng rng(seed);
  for (float& v : img.data) v = float(rng.Uniform(lo, hi));
  return img;
}

std::string ReadAll(const std::string& path) {
  absl::StatusOr<std::string> bytes = ReadFile(path);
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  return bytes.ok() ? *bytes : "";
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  ASSERT_TRUE(WriteFileAtomic(path, bytes).ok());
}

using test_support::RunCommand;

class PngChannelsTest : public ImageIoTest, public ::testing::WithParamInterface<int> {};

TEST_P(PngChannelsTest, RoundTripIsWithinHalfAQuantisationStep) {
  const int channels = GetParam();
  const Image image = RandomImage(7, 5, channels, 0.f, 1.f, 11 + channels);
  const std::string path = Path("img.png");
  ASSERT_TRUE(WritePng(path, image).ok());

  absl::StatusOr<Image> back = ReadImage(path);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->width, 7);
  ASSERT_EQ(back->height, 5);
  ASSERT_EQ(back->channels, channels);
  for (size_t i = 0; i < image.data.size(); ++i) {
    EXPECT_NEAR(back->data[i], image.data[i], 0.5f / 255.f + 1e-6f) << "value " << i;
    // Decoded values lie exactly on the 8-bit grid.
    EXPECT_FLOAT_EQ(back->data[i] * 255.f, std::round(back->data[i] * 255.f));
  }
}

TEST_P(PngChannelsTest, EncodeAndDecodeInMemoryMatchTheFileRoundTrip) {
  const int channels = GetParam();
  const Image image = RandomImage(4, 9, channels, 0.f, 1.f, 99);
  absl::StatusOr<std::vector<unsigned char>> png = EncodePng(image);
  ASSERT_TRUE(png.ok()) << png.status();
  absl::StatusOr<Image> back = DecodeImage(png->data(), png->size(), "memory");
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->channels, channels);
  ASSERT_EQ(back->data.size(), image.data.size());
  for (size_t i = 0; i < image.data.size(); ++i)
    EXPECT_NEAR(back->data[i], image.data[i], 0.5f / 255.f + 1e-6f);
}

INSTANTIATE_TEST_SUITE_P(Channels, PngChannelsTest, ::testing::Values(1, 2, 3, 4));

TEST_F(ImageIoTest, PngValuesOnTheByteGridRoundTripExactly) {
  Image image(256, 1, 1);
  for (int x = 0; x < 256; ++x) image.at(x, 0, 0) = x / 255.f;
  ASSERT_TRUE(WritePng(Path("ramp.png"), image).ok());
  absl::StatusOr<Image> back = ReadImage(Path("ramp.png"));
  ASSERT_TRUE(back.ok()) << back.status();
  for (int x = 0; x < 256; ++x) EXPECT_EQ(back->at(x, 0, 0), x / 255.f) << x;
}

TEST_F(ImageIoTest, PngClampsOutOfRangeAndNonFiniteValues) {
  Image image(4, 1, 1);
  image.data = {-0.5f, 1.7f, std::numeric_limits<float>::quiet_NaN(),
                std::numeric_limits<float>::infinity()};
  ASSERT_TRUE(WritePng(Path("clamp.png"), image).ok());
  absl::StatusOr<Image> back = ReadImage(Path("clamp.png"));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->data[0], 0.f);
  EXPECT_EQ(back->data[1], 1.f);
  EXPECT_EQ(back->data[2], 0.f);  // NaN has no meaningful colour; black is the safe choice
  for (float v : back->data) EXPECT_TRUE(v >= 0.f && v <= 1.f);
}

TEST_F(ImageIoTest, EncodersRejectMalformedImages) {
  EXPECT_FALSE(EncodePng(Image()).ok());
  EXPECT_FALSE(EncodePng(Image(2, 2, 5)).ok());
  EXPECT_FALSE(WriteExr(Path("empty.exr"), Image()).ok());
  Image short_data(8, 8, 3);
  short_data.data.resize(10);  // fewer values than the shape claims: must not read past them
  EXPECT_FALSE(EncodePng(short_data).ok());
  EXPECT_FALSE(WriteExr(Path("short.exr"), short_data).ok());
  EXPECT_FALSE(fs::exists(Path("short.exr")));
}

class ExrChannelsTest : public ImageIoTest, public ::testing::WithParamInterface<int> {};

TEST_P(ExrChannelsTest, RoundTripIsBitExactIncludingValuesOutsideUnitRange) {
  const int channels = GetParam();
  Image image = RandomImage(6, 5, channels, -40.f, 40.f, 7 * channels);
  // Values a lossy or clamping writer would change.
  const float specials[] = {-0.f,
                            1e-30f,
                            -1e30f,
                            65504.f * 4,
                            std::numeric_limits<float>::denorm_min(),
                            std::numeric_limits<float>::infinity(),
                            1.f + 1e-7f};
  for (size_t i = 0; i < std::size(specials); ++i)
    image.data[i * 3 % image.data.size()] = specials[i];
  const std::string path = Path("img.exr");
  ASSERT_TRUE(WriteExr(path, image).ok());

  absl::StatusOr<Image> back = ReadExr(path);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->width, image.width);
  ASSERT_EQ(back->height, image.height);
  ASSERT_EQ(back->channels, channels);
  ASSERT_EQ(back->data.size(), image.data.size());
  EXPECT_EQ(std::memcmp(back->data.data(), image.data.data(), image.data.size() * sizeof(float)),
            0);
}

INSTANTIATE_TEST_SUITE_P(Channels, ExrChannelsTest, ::testing::Values(1, 2, 3, 4));

TEST_F(ImageIoTest, ExrheaderToolSeesOurChannels) {
  int status = 0;
  RunCommand("command -v exrheader", &status);
  ASSERT_EQ(status, 0) << "exrheader (Debian package openexr) is missing: run tools/setup";

  const Image image = RandomImage(6, 4, 3, -2.f, 2.f, 5);
  const std::string path = Path("tool.exr");
  ASSERT_TRUE(WriteExr(path, image).ok());
  const std::string out = RunCommand("exrheader '" + path + "'", &status);
  ASSERT_EQ(status, 0) << out;
  for (const char* channel : {"R", "G", "B"})
    EXPECT_NE(out.find(std::string(channel) + ", 32-bit floating-point"), std::string::npos)
        << "channel " << channel << " missing in:\n"
        << out;
  EXPECT_NE(out.find("(0 0) - (5 3)"), std::string::npos) << out;  // data window of 6x4
  EXPECT_NE(out.find("zip"), std::string::npos) << out;

  const Image gray = RandomImage(3, 3, 1, 0.f, 5.f, 6);
  ASSERT_TRUE(WriteExr(Path("gray.exr"), gray).ok());
  const std::string gray_out = RunCommand("exrheader '" + Path("gray.exr") + "'", &status);
  ASSERT_EQ(status, 0) << gray_out;
  EXPECT_NE(gray_out.find("Y, 32-bit floating-point"), std::string::npos) << gray_out;
}

TEST_F(ImageIoTest, TruncatedOrCorruptPngGivesAnError) {
  absl::StatusOr<std::vector<unsigned char>> png = EncodePng(RandomImage(16, 16, 3, 0, 1, 3));
  ASSERT_TRUE(png.ok());
  const std::string bytes(png->begin(), png->end());

  WriteBytes(Path("half.png"), bytes.substr(0, bytes.size() / 2));
  EXPECT_FALSE(ReadImage(Path("half.png")).ok());
  WriteBytes(Path("header.png"), bytes.substr(0, 12));
  EXPECT_FALSE(ReadImage(Path("header.png")).ok());
  WriteBytes(Path("empty.png"), "");
  EXPECT_FALSE(ReadImage(Path("empty.png")).ok());
  std::string flipped = bytes;
  for (size_t i = 40; i < flipped.size(); i += 7) flipped[i] = char(~flipped[i]);
  WriteBytes(Path("flipped.png"), flipped);
  absl::StatusOr<Image> corrupt = ReadImage(Path("flipped.png"));
  EXPECT_FALSE(corrupt.ok());

  const absl::StatusOr<Image> missing = ReadImage(Path("missing.png"));
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("missing.png"), std::string::npos);
  const std::string garbage = "not an image at all";
  EXPECT_FALSE(
      DecodeImage(reinterpret_cast<const unsigned char*>(garbage.data()), garbage.size(), "garbage")
          .ok());
}

TEST_F(ImageIoTest, TruncatedOrCorruptExrGivesAnError) {
  ASSERT_TRUE(WriteExr(Path("good.exr"), RandomImage(32, 32, 3, 0, 1, 4)).ok());
  const std::string bytes = ReadAll(Path("good.exr"));
  ASSERT_GT(bytes.size(), 100u);

  for (size_t keep : {size_t(0), size_t(4), size_t(40), bytes.size() / 2, bytes.size() - 1}) {
    const std::string path = Path("cut" + std::to_string(keep) + ".exr");
    WriteBytes(path, bytes.substr(0, keep));
    const absl::StatusOr<Image> image = ReadExr(path);
    ASSERT_FALSE(image.ok()) << "kept " << keep << " of " << bytes.size() << " bytes";
    EXPECT_NE(image.status().message().find(path), std::string::npos) << image.status();
  }
  WriteBytes(Path("png.exr"), "\x89PNG\r\n\x1a\n not an exr");
  EXPECT_FALSE(ReadExr(Path("png.exr")).ok());
  EXPECT_FALSE(ReadExr(Path("missing.exr")).ok());
}

TEST_F(ImageIoTest, WritersFailCleanlyWhenTheFolderIsMissing) {
  const Image image = RandomImage(4, 4, 3, 0, 1, 8);
  const std::string png = Path("no/such/folder/a.png"), exr = Path("no/such/folder/a.exr");
  EXPECT_FALSE(WritePng(png, image).ok());
  EXPECT_FALSE(WriteExr(exr, image).ok());
  EXPECT_FALSE(fs::exists(Path("no")));
}

TEST_F(ImageIoTest, ExrWriteOntoAFolderLeavesNoTemporary) {
  fs::create_directories(Path("target.exr"));
  EXPECT_FALSE(WriteExr(Path("target.exr"), RandomImage(4, 4, 1, 0, 1, 9)).ok());
  EXPECT_TRUE(fs::is_directory(Path("target.exr")));
  // Only the folder itself remains: the temporary was cleaned up.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1);
}

}  // namespace
}  // namespace pb
