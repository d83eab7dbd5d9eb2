// bench-edits: the task format, the scores on fields whose answer is known, and the real
// commands (train-prior, sample-prior, bench-edits) end to end.
#include "prior/edit_benchmark.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdio>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_split.h"
#include "common/image_io.h"
#include "common/rng.h"
#include "prior/prior_dataset.h"
#include "scorer/torch_placement.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;

const std::string kBinary = std::string(PB_BINARY_DIR) + "/paintbrush";

TEST(BenchTasks, TheDefaultListIsHeldOut) {
  const auto tasks = ParseBenchTasks(DefaultBenchTasksJson(), "default").value();
  EXPECT_GE(tasks.size(), 8u);
  std::set<std::string> prompts;
  int patterned = 0;
  for (const BenchTask& t : tasks) {
    EXPECT_GE(t.mesh_seed, kHeldOutMeshSeedBase) << t.name;
    prompts.insert(TaskTexturePrompt(t));
    patterned += t.style.find(' ') != std::string::npos;
  }
  EXPECT_EQ(prompts.size(), tasks.size());
  EXPECT_GE(patterned, 4);
  EXPECT_EQ(TaskTexturePrompt({"x", 1, "tail", "blue striped"}), "a 3d render of a gray creature with blue striped tail");
}

TEST(BenchTasks, BadListsNameTheTaskAndTheField) {
  auto error = [](const std::string& text) {
    return std::string(ParseBenchTasks(text, "my.json").status().message());
  };
  EXPECT_THAT(error("{"), HasSubstr("my.json: not valid JSON"));
  EXPECT_THAT(error("{\"tasks\": []}"), HasSubstr("at least one task"));
  const std::string ok = R"({"name": "a", "mesh_seed": 5, "part": "tail", "style": "red"})";
  EXPECT_TRUE(ParseBenchTasks("{\"tasks\": [" + ok + "]}", "x").ok());
  EXPECT_THAT(error(R"({"tasks": [{"name": "a", "mesh_seed": 5, "part": "wing", "style": "red"}]})"),
              HasSubstr("tasks[0].part"));
  EXPECT_THAT(error(R"({"tasks": [{"name": "a", "mesh_seed": 5, "part": "tail", "style": "red wavy"}]})"),
              HasSubstr("tasks[0].style \"red wavy\": unknown pattern"));
  EXPECT_THAT(error(R"({"tasks": [{"name": "a", "mesh_seed": -1, "part": "tail", "style": "red"}]})"),
              HasSubstr("tasks[0].mesh_seed"));
  EXPECT_THAT(error(R"({"tasks": [{"name": "../a", "mesh_seed": 1, "part": "tail", "style": "red"}]})"),
              HasSubstr("tasks[0].name"));
  EXPECT_THAT(error("{\"tasks\": [" + ok + "," + ok + "]}"), HasSubstr("tasks[1].name: \"a\" appears twice"));
  EXPECT_THAT(error(R"({"tasks": [{"name": "a", "mesh_seed": 5, "part": "tail", "style": "red", "steps": 3}]})"),
              HasSubstr("unknown key \"steps\""));
}

// Fields that paint exactly the ground truth of `task` (or variations of it).
struct Truth {
  float p_inside = 1, p_outside = 0;
  Vec3 phase{0, 0, 0};
  bool solid = false;  // paint the plain colour instead of the pattern
  bool noise = false;  // random texture
  Vec3 outside_texture{0.71f, 0.71f, 0.71f};
};

FieldFunction TruthFields(const Mesh& mesh, const BenchTask& task, const Truth& truth) {
  const PartFrame part = FindPart(mesh, task.part).value();
  std::string colour;
  Pattern pattern;
  EXPECT_TRUE(ParseStyle(task.style, &colour, &pattern).ok());
  const std::map<std::string, Vec3> rgb = {{"red", {0.9f, 0.1f, 0.1f}}, {"blue", {0.1f, 0.3f, 0.9f}},
                                           {"orange", {1.0f, 0.5f, 0.0f}}};
  const Vec3 c = rgb.at(colour);
  return [&mesh, part, pattern, c, truth](const std::vector<Vec3>& points, const std::vector<int>& faces) {
    EditModel::FieldSamples s;
    Rng rng(1);
    for (size_t i = 0; i < points.size(); ++i) {
      const bool in = InPart(part, mesh.face_labels[faces[i]]);
      s.p.push_back(in ? truth.p_inside : truth.p_outside);
      const float v = truth.solid ? 1.f : PatternValue(pattern, part, points[i], truth.phase);
      Vec3 tex = in ? c * v + kPatternSecondColour * (1 - v) : truth.outside_texture;
      if (truth.noise) tex = {float(rng.Uniform()), float(rng.Uniform()), float(rng.Uniform())};
      s.texture.push_back(tex);
      s.background.push_back(tex);
    }
    return s;
  };
}

TEST(BenchScores, TheGroundTruthScoresPerfectly) {
  const Mesh mesh = NormalizedCreature(1000004).value();
  for (const BenchTask& task : {BenchTask{"a", 1000004, "body", "blue striped"}, BenchTask{"b", 1000004, "tail", "red"},
                                BenchTask{"c", 1000004, "legs", "orange dotted"},
                                BenchTask{"d", 1000004, "head", "blue checkered"}}) {
    const EditScores s = ScoreFields(mesh, task, TruthFields(mesh, task, {})).value();
    EXPECT_DOUBLE_EQ(s.iou, 1) << task.name;
    EXPECT_DOUBLE_EQ(s.precision, 1) << task.name;
    EXPECT_DOUBLE_EQ(s.recall, 1) << task.name;
    EXPECT_NEAR(s.colour_error, 0, 1e-5) << task.name;
    EXPECT_DOUBLE_EQ(s.leakage, 0) << task.name;
    if (task.style.find(' ') != std::string::npos) {
      EXPECT_GT(s.pattern_score, 0.99) << task.name;
      EXPECT_NEAR(s.pattern_period, 1, 0.01) << task.name << ": the truth is at the trained period";
    } else {
      EXPECT_EQ(s.pattern_score, -2) << "solid tasks have no pattern score";
      EXPECT_EQ(s.pattern_period, -2) << task.name;
    }
  }
}

TEST(BenchScores, PatternScoreIgnoresPhaseButNotThePattern) {
  const Mesh mesh = NormalizedCreature(1000004).value();
  const BenchTask stripes{"a", 1000004, "body", "blue striped"};
  Truth shifted;
  shifted.phase = {0.25f, 0, 0};
  EXPECT_GT(ScoreFields(mesh, stripes, TruthFields(mesh, stripes, shifted)).value().pattern_score, 0.99);
  const BenchTask dots{"b", 1000004, "body", "orange dotted"};
  shifted.phase = {1 / 3.f, 1 / 6.f, 0.5f};
  EXPECT_GT(ScoreFields(mesh, dots, TruthFields(mesh, dots, shifted)).value().pattern_score, 0.95);
  Truth solid;
  solid.solid = true;
  const EditScores s = ScoreFields(mesh, stripes, TruthFields(mesh, stripes, solid)).value();
  EXPECT_EQ(s.pattern_score, 0) << "a plain blue body shows no stripes";
  EXPECT_NEAR(s.colour_error, 0, 1e-5) << "but it has the right colour";
  Truth noise;
  noise.noise = true;
  EXPECT_LT(ScoreFields(mesh, stripes, TruthFields(mesh, stripes, noise)).value().pattern_score, 0.15);
  // Dots painted where stripes were asked for correlate only weakly with stripes.
  const FieldFunction dotted = TruthFields(mesh, dots, {});
  EXPECT_LT(ScoreFields(mesh, stripes, dotted).value().pattern_score, 0.5);
}

TEST(BenchScores, WrongLocalizationLosesIouAndLeaks) {
  const Mesh mesh = NormalizedCreature(1000001).value();
  const BenchTask task{"a", 1000001, "tail", "red"};
  Truth inverted;
  inverted.p_inside = 0;
  inverted.p_outside = 1;
  inverted.outside_texture = {0.9f, 0.1f, 0.1f};
  const EditScores s = ScoreFields(mesh, task, TruthFields(mesh, task, inverted)).value();
  EXPECT_EQ(s.iou, 0);
  EXPECT_EQ(s.precision, 0);
  EXPECT_EQ(s.recall, 0);
  EXPECT_NEAR(s.leakage, std::sqrt(0.19 * 0.19 + 0.61 * 0.61 + 0.61 * 0.61), 1e-3);
  Truth everywhere;
  everywhere.p_outside = 1;
  const EditScores e = ScoreFields(mesh, task, TruthFields(mesh, task, everywhere)).value();
  EXPECT_GT(e.iou, 0);
  EXPECT_LT(e.iou, 0.1) << "the tail is a small part of the creature";
  EXPECT_DOUBLE_EQ(e.recall, 1) << "all of the part is localized";
  EXPECT_NEAR(e.precision, e.iou, 1e-12) << "the localized area is the union: the spill is all of the miss";
  // Only the front half of the tail: nothing spills, half is missed.
  const PartFrame tail = FindPart(mesh, "tail").value();
  const FieldFunction front = [&](const std::vector<Vec3>& points, const std::vector<int>& faces) {
    EditModel::FieldSamples f = TruthFields(mesh, task, {})(points, faces);
    for (size_t i = 0; i < points.size(); ++i)
      if (Dot(points[i] - tail.centre, tail.axis) < 0) f.p[i] = 0;
    return f;
  };
  const EditScores h = ScoreFields(mesh, task, front).value();
  EXPECT_DOUBLE_EQ(h.precision, 1);
  EXPECT_GT(h.recall, 0.2);
  EXPECT_LT(h.recall, 0.8);
  EXPECT_NEAR(h.recall, h.iou, 1e-12) << "nothing outside the part: the union is the part";
  Truth half;
  half.p_inside = 0.5f;  // not above the threshold
  EXPECT_EQ(ScoreFields(mesh, task, TruthFields(mesh, task, half)).value().iou, 0);
  const BenchTask wing{"w", 1000001, "wing", "red"};
  EXPECT_FALSE(ScoreFields(mesh, wing, TruthFields(mesh, task, {})).ok());
}

TEST(BenchScores, TheSeenScoresLeaveOutWhatNoCameraSees) {
  const Mesh mesh = NormalizedCreature(1000004).value();
  const std::vector<char> seen = SeenFaces(mesh, CameraSampling{});
  // Faces no camera sees: the creature's primitives overlap, so some of its surface is inside
  // it (seen from nowhere, even from below), and the authors' cameras stay above the horizon.
  const std::vector<char> seen_anywhere = OuterFaces(mesh);
  double total = 0, unseen = 0, inside = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const double a = FaceArea(mesh, f);
    total += a;
    unseen += seen[f] ? 0 : a;
    inside += seen_anywhere[f] ? 0 : a;
  }
  std::printf("creature 1000004: area %.3f, seen by no edit camera %.3f, inside the mesh %.3f\n", total, unseen,
              inside);
  EXPECT_GT(inside, 0.02 * total);
  EXPECT_GT(unseen, inside) << "and a little of the underside";
  EXPECT_LT(unseen, 0.3 * total);
  // A localization right where it is seen and inverted where it is not: perfect seen scores.
  const BenchTask task{"a", 1000004, "body", "blue striped"};
  const FieldFunction truth = TruthFields(mesh, task, {});
  const FieldFunction wrong_unseen = [&](const std::vector<Vec3>& points, const std::vector<int>& faces) {
    EditModel::FieldSamples s = truth(points, faces);
    for (size_t i = 0; i < points.size(); ++i)
      if (!seen[faces[i]]) s.p[i] = 1 - s.p[i], s.texture[i] = {0.71f, 0.71f, 0.71f};
    return s;
  };
  const EditScores s = ScoreFields(mesh, task, wrong_unseen, {{}, seen}).value();
  EXPECT_DOUBLE_EQ(s.iou_seen, 1);
  EXPECT_LT(s.iou, 0.95);
  EXPECT_EQ(s.iou, s.iou_all_faces) << "no outer flags: every face is outer";
  EXPECT_GT(s.pattern_seen, 0.99);
  EXPECT_LT(s.pattern_score, s.pattern_seen - 0.02);
  const EditScores all = ScoreFields(mesh, task, wrong_unseen).value();
  EXPECT_EQ(all.iou_seen, all.iou) << "no flags: every face is seen";
  // Wrong only inside the mesh: perfect plain scores, and only the all-faces IoU sees it.
  const FieldFunction wrong_inside = [&](const std::vector<Vec3>& points, const std::vector<int>& faces) {
    EditModel::FieldSamples s = truth(points, faces);
    for (size_t i = 0; i < points.size(); ++i)
      if (!seen_anywhere[faces[i]]) s.p[i] = 1 - s.p[i], s.texture[i] = {0.71f, 0.71f, 0.71f};
    return s;
  };
  const EditScores outer = ScoreFields(mesh, task, wrong_inside, {seen_anywhere, seen}).value();
  EXPECT_DOUBLE_EQ(outer.iou, 1);
  EXPECT_GT(outer.pattern_score, 0.99);
  EXPECT_LT(outer.iou_all_faces, 0.95);
  EXPECT_FALSE(ScoreFields(mesh, task, truth, {{}, std::vector<char>(3, 1)}).ok());
  EXPECT_FALSE(ScoreFields(mesh, task, truth, {std::vector<char>(3, 1), {}}).ok());
}

std::string Paintbrush(const std::string& args, int* status) {
  return test_support::RunCommand(kBinary + " " + args + " 2>&1", status);
}

// The scorer refuses at start, before serving anything, a device this build cannot use.
TEST(PriorCommands, ScorerRefusesACudaDeviceOnACpuOnlyLibTorch) {
  if (LibTorchHasCuda()) GTEST_SKIP() << "this LibTorch has CUDA";
  int status = -1;
  std::string out = Paintbrush("scorer --backend tiny --stage 1 --port 0 --metrics-port -1 --param device=cuda:0", &status);
  EXPECT_EQ(status, 1) << out;
  EXPECT_THAT(out, HasSubstr("params.device=cuda:0: this paintbrush is linked against a LibTorch built without CUDA"));
  EXPECT_THAT(out, HasSubstr("docker build --target runtime-cuda"));
  out = Paintbrush("scorer --backend tiny --stage 2 --port 0 --metrics-port -1 --param dtype=fp16", &status);
  EXPECT_EQ(status, 1) << out;
  EXPECT_THAT(out, HasSubstr("params.dtype=fp16 needs device=cuda:N"));
}

TEST(PriorCommands, EvalPriorNamesAndDrawsAndRefusesNothingToMeasure) {
  int status = -1;
  std::string out = Paintbrush("eval-prior --renders 1 --draws 1 --drawings 1 --drawing-samples 1 --threads 1", &status);
  ASSERT_EQ(status, 0) << out;
  EXPECT_THAT(out, HasSubstr("| texture | colour | 6 (0.17) | 1 |"));
  EXPECT_THAT(out, HasSubstr("| striped | 1 | 1.000 |")) << "the true render scores its own pattern";
  EXPECT_THAT(out, HasSubstr("Drawn / given image by part (renders):"));
  out = Paintbrush("eval-prior --renders 0 --drawings 0", &status);
  EXPECT_EQ(status, 2);
  EXPECT_THAT(out, HasSubstr("--renders 0 and --drawings 0 leave nothing to measure"));
  out = Paintbrush("eval-prior --renders 0 --drawings 1 --drawing-augment 500", &status);
  EXPECT_EQ(status, 1);
  EXPECT_THAT(out, HasSubstr("augment level must be in [0, 400), the range stage 2 was trained on"));
  out = Paintbrush("eval-prior --renders 0 --drawings 1 --drawing-guidance -1", &status);
  EXPECT_EQ(status, 2);
  EXPECT_THAT(out, HasSubstr("--drawing-guidance must be >= 0"));
}

TEST(PriorCommands, TrainPriorThenSamplePrior) {
  test_support::ScratchDir dir;
  int status = -1;
  const std::string train = "train-prior --out " + dir.path() +
                            " --examples 32 --mesh-seeds 2 --steps1 2 --steps2 2 --batch1 4 --batch2 2 --quiet";
  const std::string out = Paintbrush(train, &status);
  ASSERT_EQ(status, 0) << out;
  for (const char* f : {"prior.json", "stage1.pt", "stage2.pt", "log.csv", "data.png", "samples.png"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  const Image data = ReadImage(dir / "data.png").value();
  EXPECT_EQ(data.width, 8 * 64 + 7 * 4);
  std::ifstream legend(dir / "data.png.txt");
  std::string first;
  std::getline(legend, first);
  EXPECT_THAT(first, HasSubstr("row 1 column 1: a 3d render of a"));

  const std::string png = dir / "grid.png";
  const std::string sample = Paintbrush("sample-prior --weights " + dir.path() + " --count 3 --steps 2 --out " + png +
                                     " --prompt 'a 3d render of a gray creature with yellow tail|a 3d render of a creature with yellow head'",
                                 &status);
  ASSERT_EQ(status, 0) << sample;
  const Image grid = ReadImage(png).value();
  EXPECT_EQ(grid.width, 3 * 64 + 2 * 4);
  EXPECT_EQ(grid.height, 4 * 64 + 3 * 4) << "two rows per prompt";
  std::ifstream rows(png + ".txt");
  std::stringstream text;
  text << rows.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("rows 3-4 (stage 1, stage 2): a 3d render of a creature with yellow head"));

  EXPECT_NE((Paintbrush("train-prior --examples 32", &status), status), 0);
  EXPECT_THAT(Paintbrush("train-prior --out " + dir.path() + " --steps1 -1", &status), HasSubstr("--steps1"));
  EXPECT_THAT(Paintbrush("train-prior --out " + dir.path() + " --texture-fraction 1", &status),
              HasSubstr("--texture-fraction must be in (0, 1)"));
  EXPECT_THAT(Paintbrush("train-prior --out " + dir.path() + " --detail-weight -2", &status),
              HasSubstr("--detail-weight must be >= 0"));
  EXPECT_EQ(status, 2);
  EXPECT_THAT(Paintbrush("train-prior --out " + dir.path() + " --steps2 0", &status), HasSubstr("--steps2 0 keeps a warm start's stage: it needs --init"));
  EXPECT_EQ(status, 2);
  EXPECT_THAT(Paintbrush("train-prior --out " + dir.path() + " --init /nonexistent --steps1 0", &status),
              HasSubstr("/nonexistent/prior.json"));
  EXPECT_EQ(status, 2);
  EXPECT_THAT(Paintbrush("sample-prior --weights /nonexistent --out " + png, &status), HasSubstr("/nonexistent/prior.json"));
  EXPECT_NE(status, 0);
}

TEST(BenchEditsCommand, RunsTasksAndWritesTheTables) {
  test_support::ScratchDir dir;
  const std::string tasks = dir.Write("tasks.json", R"({"tasks": [
    {"name": "tail-blue", "mesh_seed": 1000011, "part": "tail", "style": "blue"},
    {"name": "body-red-stripes", "mesh_seed": 1000012, "part": "body", "style": "red striped"}]})");
  int status = -1;
  const std::string out = Paintbrush("bench-edits --out " + (dir / "bench") + " --tasks " + tasks +
                                  " --steps 3 --methods sds,csd --seeds 0 --quiet",
                              &status);
  ASSERT_EQ(status, 0) << out;
  std::ifstream csv_file(dir / "bench/table.csv");
  std::string line;
  std::vector<std::vector<std::string>> rows;
  while (std::getline(csv_file, line)) rows.push_back(absl::StrSplit(line, ','));
  ASSERT_EQ(rows.size(), 1u + 4 + 2 * 2) << "header, 2 tasks x 2 methods, a mean and an sd per method";
  EXPECT_THAT(rows[0], ::testing::ElementsAre("task", "method", "seed", "iou", "iou_seen", "iou_all_faces",
                                              "colour_error", "leakage", "pattern_score", "pattern_seen",
                                              "pattern_any_pose", "pattern_any_scale", "pattern_period", "precision", "recall", "seconds",
                                              "error"));
  for (size_t i = 1; i <= 4; ++i) {
    EXPECT_EQ(rows[i][2], "0") << "the seed";
    for (int column : {3, 4, 5}) {
      const double iou = std::stod(rows[i][column]);
      EXPECT_GE(iou, 0);
      EXPECT_LE(iou, 1);
    }
    EXPECT_EQ(rows[i][8].empty(), rows[i][0] == "tail-blue") << "pattern score only for the patterned task";
  }
  EXPECT_EQ(rows[1][1], "sds");
  EXPECT_EQ(rows[2][1], "csd");
  EXPECT_EQ(rows[5][0], "all");
  EXPECT_EQ(rows[5][2], "mean");
  EXPECT_EQ(rows[6][2], "sd");
  std::ifstream md(dir / "bench/table.md");
  std::stringstream text;
  text << md.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("| body-red-stripes | csd |"));
  EXPECT_THAT(text.str(), HasSubstr("method (mean over tasks; ± sd over seeds)"));
  EXPECT_TRUE(fs::exists(dir / "bench/tail-blue/csd/seed-0/result.glb"));
  EXPECT_TRUE(fs::exists(dir / "bench/tail-blue/sds/seed-0/edit.json"));

  // --no-outputs: the same edits, scored, with nothing but the tables written.
  const std::string lean = Paintbrush("bench-edits --out " + (dir / "lean") + " --tasks " + tasks +
                                      " --steps 2 --methods csd --seeds 4,5 --no-outputs --quiet",
                                      &status);
  ASSERT_EQ(status, 0) << lean;
  EXPECT_THAT(lean, Not(HasSubstr("failed")));
  std::vector<std::string> written;
  for (const auto& entry : fs::directory_iterator(dir / "lean")) written.push_back(entry.path().filename().string());
  EXPECT_THAT(written, ::testing::UnorderedElementsAre("table.md", "table.csv"));
  // Two seeds: one row per edit, and mean ± sd over the seeds.
  EXPECT_THAT(lean, HasSubstr("| tail-blue | csd | "));
  EXPECT_THAT(lean, HasSubstr(" ± "));
  EXPECT_THAT(lean, HasSubstr("| 2 |"));
  std::ifstream lean_csv(dir / "lean/table.csv");
  std::vector<std::string> seeds;
  while (std::getline(lean_csv, line)) seeds.push_back(std::vector<std::string>(absl::StrSplit(line, ','))[2]);
  EXPECT_THAT(seeds, ::testing::ElementsAre("seed", "4", "5", "4", "5", "mean", "sd"));
  EXPECT_THAT(Paintbrush("bench-edits --out " + (dir / "x") + " --seeds 1,x", &status), HasSubstr("--seeds: \"x\""));
  EXPECT_EQ(status, 2);
  EXPECT_THAT(Paintbrush("bench-edits --out " + (dir / "x") + " --seeds 1,2,1", &status), HasSubstr("--seeds: 1 appears twice"));
  EXPECT_EQ(status, 2);

  EXPECT_THAT(Paintbrush("bench-edits --out " + (dir / "x") + " --methods csd,magic", &status), HasSubstr("unknown method \"magic\""));
  EXPECT_NE(status, 0);
  EXPECT_THAT(Paintbrush("bench-edits --out " + (dir / "x") + " --tasks " + (dir / "none.json"), &status), HasSubstr("none.json"));
  EXPECT_EQ(status, 2);
  EXPECT_THAT(Paintbrush("bench-edits --print-tasks", &status), HasSubstr("\"mesh_seed\": 1000001"));
}

// --prior oracle, the point mass and the phase-free mixture, end to end; phases are the
// oracle's only.
TEST(BenchEditsCommand, RunsAgainstTheOracleWithAndWithoutPhases) {
  test_support::ScratchDir dir;
  const std::string tasks = dir.Write("tasks.json", R"({"tasks": [
    {"name": "body-red-stripes", "mesh_seed": 1000012, "part": "body", "style": "red striped"}]})");
  int status = -1;
  for (const char* phases : {"1", "4"}) {
    const std::string out = Paintbrush("bench-edits --prior oracle --oracle-phases " + std::string(phases) + " --out " +
                                           (dir / phases) + " --tasks " + tasks +
                                           " --steps 3 --methods csd --seeds 0 --no-outputs --quiet",
                                       &status);
    ASSERT_EQ(status, 0) << out;
    EXPECT_THAT(out, HasSubstr("| body-red-stripes | csd | ")) << phases;
    EXPECT_THAT(out, Not(HasSubstr("failed"))) << phases;
  }
  EXPECT_THAT(Paintbrush("bench-edits --oracle-phases 4 --out " + (dir / "x") + " --tasks " + tasks, &status),
              HasSubstr("for the oracle prior only"));
  EXPECT_NE(status, 0);
  EXPECT_THAT(Paintbrush("bench-edits --prior oracle --oracle-phases 0 --out " + (dir / "x") + " --tasks " + tasks, &status),
              HasSubstr("--oracle-phases"));
  EXPECT_EQ(status, 2);
}

// A --config file's per-stage settings reach the stages (the harness adds the weights folder
// without dropping them); --guidance, when given, sets every stage.
TEST(BenchEditsCommand, TheConfigFilesStageSettingsReachTheStages) {
  test_support::ScratchDir dir;
  const std::string tasks = dir.Write("tasks.json", R"({"tasks": [
    {"name": "tail-blue", "mesh_seed": 1000011, "part": "tail", "style": "blue"}]})");
  const std::string config = dir.Write("s2.json", R"({"guidance": {"stage_params": [{}, {"guidance_scale": 77}]}})");
  auto scorers = [&](const std::string& extra) {
    int status = -1;
    const std::string out = Paintbrush("bench-edits --out " + (dir / "b") + " --tasks " + tasks + " --config " +
                                           config + " --steps 1 --methods csd --seeds 0 --quiet" + extra,
                                       &status);
    EXPECT_EQ(status, 0) << out;
    std::ifstream file(dir / "b/tail-blue/csd/seed-0/edit.json");
    return nlohmann::json::parse(file, nullptr, false)["scorers"];
  };
  const nlohmann::json own = scorers("");
  ASSERT_EQ(own.size(), 2u) << own.dump();
  EXPECT_THAT(own[0].get<std::string>(), HasSubstr("stage=1 guidance_scale=30 "));
  EXPECT_THAT(own[1].get<std::string>(), HasSubstr("stage=2 guidance_scale=77 "));
  const nlohmann::json flag = scorers(" --guidance 12");
  ASSERT_EQ(flag.size(), 2u) << flag.dump();
  EXPECT_THAT(flag[1].get<std::string>(), HasSubstr("stage=2 guidance_scale=12 "));
}

}  // namespace
}  // namespace pb
