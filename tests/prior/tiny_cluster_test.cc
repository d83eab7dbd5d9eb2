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

// Both stages served, once for the suite.
class TinyCluster : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    for (const char* stage : {"1", "2"})
      scorers_.push_back(new test_support::ChildProcess({"scorer", "--backend", "tiny", "--stage", stage, "--host",
                                                         "127.0.0.1", "--port", "0", "--metrics-port", "-1", "--param",
                                                         "num_threads=1", "--param", "guidance_scale=30"}));
    for (auto* s : scorers_)
      listening_.push_back(s->AwaitListening(absl::Seconds(60)) ? "" : "not listening: " + s->listening_line());
  }
  static void TearDownTestSuite() {
    for (auto* s : scorers_) delete s;
    scorers_.clear();
    listening_.clear();
  }
  void SetUp() override {
    for (const std::string& failed : listening_) ASSERT_EQ(failed, "") << "a scorer did not start";
  }
  static test_support::ChildProcess& s1() { return *scorers_[0]; }
  static test_support::ChildProcess& s2() { return *scorers_[1]; }
  static inline std::vector<test_support::ChildProcess*> scorers_;
  static inline std::vector<std::string> listening_;  // per scorer: "" once listening, else what it printed
};

TEST_F(TinyCluster, ServedStagesGiveTheInProcessEdit) {
  test_support::ChildProcess& s1 = TinyCluster::s1();
  test_support::ChildProcess& s2 = TinyCluster::s2();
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

// A word outside the prior's vocabulary would reach it as <unk>: `edit` (in process and with
// served stages) and `submit` refuse the edit, name the words and say what the prior knows.
TEST_F(TinyCluster, WordsThePriorDoesNotKnowAreRefused) {
  test_support::ScratchDir dir;
  const std::string words = "does not know the words \"cow\", \"hat\"";
  const std::string knows = "the words it knows: a black blue body checkered creature d dotted gray green head legs of "
                            "orange purple red render striped tail with yellow";
  const std::string edit = kBinary + " edit --preset tiny --object cow --edit hat --steps 3 --threads 1 --out ";
  int status = -1;
  std::string out = test_support::RunCommand(edit + (dir / "local") + " 2>&1", &status);
  EXPECT_NE(status, 0) << out;
  EXPECT_THAT(out, HasSubstr("prompt: guidance stage 1: tiny:"));
  EXPECT_THAT(out, HasSubstr(words));
  EXPECT_THAT(out, HasSubstr(knows));
  EXPECT_FALSE(std::filesystem::exists(dir / "local")) << "nothing written";
  out = test_support::RunCommand(edit + (dir / "remote") + " --scorer grpc --stage1 " + s1().address() + " --stage2 " +
                                     s2().address() + " 2>&1",
                                 &status);
  EXPECT_NE(status, 0) << out;
  EXPECT_THAT(out, HasSubstr(words)) << "the vocabulary travels with the stage's Info";
  EXPECT_FALSE(std::filesystem::exists(dir / "remote"));

  test_support::ChildProcess renderer({"renderer", "--host", "127.0.0.1", "--port", "0", "--metrics-port", "-1"});
  ASSERT_TRUE(renderer.AwaitListening(absl::Seconds(60))) << renderer.listening_line();
  test_support::ChildProcess coordinator({"coordinator", "--host", "127.0.0.1", "--port", "0", "--metrics-port", "-1",
                                          "--data", dir / "data", "--renderers", renderer.address(), "--stage1",
                                          s1().address(), "--stage2", s2().address()});
  ASSERT_TRUE(coordinator.AwaitListening(absl::Seconds(60))) << coordinator.listening_line();
  const std::string submit = kBinary + " submit --preset tiny --coordinator " + coordinator.address() + " --quiet ";
  out = test_support::RunCommand(submit + "--object cow --edit hat 2>&1", &status);
  EXPECT_EQ(status, 2) << out;
  EXPECT_THAT(out, HasSubstr("spec.config_json: prompt: guidance stage 1: tiny:"));
  EXPECT_THAT(out, HasSubstr(words));
  EXPECT_THAT(out, HasSubstr(knows));
  out = test_support::RunCommand(submit + "--edit tail --style 'red sparkly' 2>&1", &status);
  EXPECT_EQ(status, 2) << out;
  EXPECT_THAT(out, HasSubstr("does not know the word \"sparkly\""));
  out = test_support::RunCommand(submit + "--edit tail --style red --steps 1 2>&1", &status);
  EXPECT_EQ(status, 0) << "the words it knows are accepted: " << out;
}

}  // namespace
}  // namespace pb
