// The tiny prior served by real `paintbrush scorer --backend tiny` processes (one per stage) gives
// the in-process backend's edit. Not bit for bit: the servers batch views differently, and a
// convolution's float sums depend on the batch. Guidance is the scorer's setting, so the servers
// get preset tiny's.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>

#include "common/atomic_file.h"
#include "common/image_io.h"
#include "tests/support/child_process.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

const std::string kBinary = std::string(PB_BINARY_DIR) + "/paintbrush";

TEST(TinyCluster, ServedStagesGiveTheInProcessEdit) {
  test_support::ChildProcess s1({"scorer", "--backend", "tiny", "--stage", "1", "--host", "127.0.0.1", "--port", "0",
                                 "--metrics-port", "-1", "--param", "num_threads=1", "--param", "guidance_scale=100"});
  test_support::ChildProcess s2({"scorer", "--backend", "tiny", "--stage", "2", "--host", "127.0.0.1", "--port", "0",
                                 "--metrics-port", "-1", "--param", "num_threads=1", "--param", "guidance_scale=100"});
  ASSERT_TRUE(s1.AwaitListening(absl::Seconds(60))) << s1.listening_line();
  ASSERT_TRUE(s2.AwaitListening(absl::Seconds(60))) << s2.listening_line();
  test_support::ScratchDir dir;
  const std::string edit = kBinary + " edit --preset tiny --mesh 'builtin:creature?seed=1000009' --edit legs --style "
                                     "'green striped' --steps 3 --threads 1 --out ";
  int status = -1;
  std::string out = test_support::RunCommand(edit + (dir / "local") + " 2>&1", &status);
  ASSERT_EQ(status, 0) << out;
  out = test_support::RunCommand(edit + (dir / "remote") + " --scorer grpc --stage1 " + s1.address() +
                                     " --stage2 " + s2.address() + " 2>&1",
                                 &status);
  ASSERT_EQ(status, 0) << out;
  for (const char* file : {"texture.png", "localization.png", "background.png"}) {
    const Image a = ReadImage(dir / ("local/" + std::string(file))).value();
    const Image b = ReadImage(dir / ("remote/" + std::string(file))).value();
    ASSERT_EQ(a.data.size(), b.data.size()) << file;
    double worst = 0, sum = 0;
    for (size_t i = 0; i < a.data.size(); ++i) {
      const double d = std::fabs(a.data[i] - b.data[i]);
      worst = std::max(worst, d);
      sum += d;
    }
    // texture.png's alpha is the localization cut at 0.5: a texel near the cut may flip.
    if (std::string(file) != "texture.png") EXPECT_LE(worst, 3.0 / 255) << file;
    EXPECT_LT(sum / a.data.size(), 0.2 / 255) << file;
  }
  const std::string json = ReadFile(dir / "remote/edit.json").value();
  EXPECT_THAT(json, HasSubstr("tiny:"));
}

}  // namespace
}  // namespace pb
