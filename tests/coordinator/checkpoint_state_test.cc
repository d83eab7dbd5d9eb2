// state.json is checked field by field before a resume uses any of it: every corruption is
// DataLoss naming the file and key, and a refused resume leaves the edit resumable from a good one.
#include "coordinator/internal/checkpoint_state.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "common/atomic_file.h"
#include "coordinator/edit_loop.h"

namespace pb {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

CheckpointState GoodState() {
  CheckpointState s;
  s.step = 3;
  s.model_file = "model-3.pt";
  s.losses = {{0.1, 0.2, 0.3}, {0.4, 0.5, 0.6}};
  s.grad_norm = 1.5;
  s.stage_seconds = {0.5, 0.7};
  s.snapshot_rows = 1;
  s.config_json = R"({"steps": 6})";
  return s;
}

Json GoodJson() { return Json::parse(CheckpointStateToJson(GoodState())); }

TEST(CheckpointStateTest, RoundTrips) {
  auto parsed = ParseCheckpointState(CheckpointStateToJson(GoodState()), "state.json");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->step, 3);
  EXPECT_EQ(parsed->model_file, "model-3.pt");
  ASSERT_EQ(parsed->losses.size(), 2u);
  EXPECT_DOUBLE_EQ(parsed->losses[1][2], 0.6);
  EXPECT_EQ(parsed->stage_seconds, (std::vector<double>{0.5, 0.7}));
  EXPECT_EQ(parsed->snapshot_rows, 1);
  EXPECT_EQ(Json::parse(parsed->config_json)["steps"], 6);
}

struct Corruption {
  const char* name;
  std::function<void(Json&)> apply;
  const char* key;  // the words the error must name
};

class CheckpointCorruptionTest : public ::testing::TestWithParam<Corruption> {};

TEST_P(CheckpointCorruptionTest, IsDataLossNamingTheKey) {
  Json j = GoodJson();
  GetParam().apply(j);
  auto parsed = ParseCheckpointState(j.dump(), "/edits/x/checkpoint/state.json");
  ASSERT_FALSE(parsed.ok()) << j.dump();
  EXPECT_EQ(parsed.status().code(), absl::StatusCode::kDataLoss) << parsed.status();
  EXPECT_NE(parsed.status().message().find("/edits/x/checkpoint/state.json"), std::string::npos) << parsed.status();
  EXPECT_NE(parsed.status().message().find(GetParam().key), std::string::npos) << parsed.status();
}

INSTANTIATE_TEST_SUITE_P(
    Keys, CheckpointCorruptionTest,
    ::testing::Values(
        Corruption{"EmptyLossLists", [](Json& j) { j["losses"] = Json::parse("[[], []]"); }, "losses[0]: expected 3"},
        Corruption{"ShortLossLists", [](Json& j) { j["losses"] = Json::parse("[[1.0], [2.0]]"); }, "losses[0]"},
        Corruption{"NoStages", [](Json& j) { j["losses"] = Json::array(); }, "losses"},
        Corruption{"LossNotANumber", [](Json& j) { j["losses"][1][1] = "x"; }, "losses[1][1]"},
        Corruption{"LossesNotAList", [](Json& j) { j["losses"] = 3; }, "losses"},
        Corruption{"StepMissing", [](Json& j) { j.erase("step"); }, "step: missing"},
        Corruption{"StepNegative", [](Json& j) { j["step"] = -1; }, "step"},
        Corruption{"StepNotAnInteger", [](Json& j) { j["step"] = 2.5; }, "step"},
        Corruption{"StepHuge", [](Json& j) { j["step"] = 1e30; }, "step"},
        Corruption{"ModelOutsideTheFolder", [](Json& j) { j["model"] = "../../../etc/hostname"; }, "model"},
        Corruption{"ModelOfAnotherStep", [](Json& j) { j["model"] = "model-2.pt"; }, "model-3.pt"},
        Corruption{"ModelAbsolute", [](Json& j) { j["model"] = "/etc/passwd"; }, "model"},
        Corruption{"TimingsMissing", [](Json& j) { j.erase("timings"); }, "timings"},
        Corruption{"StageTimingsNotAList", [](Json& j) { j["timings"]["stage"] = 1.0; }, "timings.stage"},
        Corruption{"StageTimingsOfAnotherCount", [](Json& j) { j["timings"]["stage"] = Json::parse("[0.5]"); },
                   "timings.stage: 1 numbers, but losses has 2 stages"},
        Corruption{"TimingNegative", [](Json& j) { j["timings"]["render"] = -3; }, "timings.render"},
        Corruption{"SnapshotRowsHuge", [](Json& j) { j["snapshot_rows"] = 100000000; }, "snapshot_rows"},
        Corruption{"ConfigNotAnObject", [](Json& j) { j["config"] = "steps: 3"; }, "config"},
        Corruption{"NotAnObject", [](Json& j) { j = Json::array(); }, "state"}),
    [](const auto& info) { return std::string(info.param.name); });

TEST(CheckpointStateTest, TextThatIsNoJsonIsDataLoss) {
  for (const char* text : {"", "{", "\xff\xfe", "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[]"}) {
    auto parsed = ParseCheckpointState(text, "state.json");
    ASSERT_FALSE(parsed.ok());
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kDataLoss) << parsed.status();
  }
}

TEST(CheckpointStateTest, MustFitTheEdit) {
  const CheckpointState s = GoodState();
  EXPECT_TRUE(CheckCheckpointFitsEdit(s, 2, 6, "state.json").ok());
  const absl::Status stages = CheckCheckpointFitsEdit(s, 3, 6, "state.json");
  EXPECT_EQ(stages.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(stages.message().find("losses: 2 stages, but the edit has 3"), std::string::npos) << stages;
  const absl::Status steps = CheckCheckpointFitsEdit(s, 2, 2, "state.json");
  EXPECT_NE(steps.message().find("step: 3 is past the edit's 2 steps"), std::string::npos) << steps;
}

// Through the real loop: a corrupted state.json is refused before anything is loaded, and the
// same loop then resumes from the repaired file.
TEST(CheckpointStateTest, ResumeRefusesACorruptedStateAndKeepsGoing) {
  EditConfig c;
  ASSERT_TRUE(ApplyPreset("fast", c).ok());
  for (FieldConfig* f : {&c.model.localization, &c.model.texture, &c.model.background}) {
    f->width = 16;
    f->fourier_features = 8;
    f->depth = 1;
  }
  c.stage_resolutions = {16, 32};
  c.views = 1;
  c.steps = 4;
  c.checkpoint_every = 2;
  c.snapshots = 1;
  c.export_resolution = 32;
  c.model.threads = 1;
  c.mesh = "builtin:sphere";
  const fs::path dir = fs::temp_directory_path() / ("pb_checkpoint_state_" + std::to_string(getpid()));
  fs::remove_all(dir);
  RunOptions o;
  o.progress_bar = false;
  o.out_dir = dir.string();
  o.stop_after = 2;
  ASSERT_TRUE(RunLocalEdit(c, o).ok());
  const fs::path state = dir / "checkpoint" / "state.json";
  auto good = ReadFile(state.string());
  ASSERT_TRUE(good.ok()) << good.status();

  Json bad = Json::parse(*good);
  bad["losses"] = Json::parse("[[], []]");
  ASSERT_TRUE(WriteFileAtomic(state.string(), bad.dump()).ok());
  o.stop_after = -1;
  auto refused = RunLocalEdit(c, o, dir.string());
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kDataLoss) << refused.status();
  EXPECT_NE(refused.status().message().find(state.string() + ": losses[0]"), std::string::npos) << refused.status();
  EXPECT_FALSE(fs::exists(dir / "edit.json"));

  ASSERT_TRUE(WriteFileAtomic(state.string(), *good).ok());
  auto resumed = RunLocalEdit(c, o, dir.string());
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(resumed->steps_done, 4);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace pb
