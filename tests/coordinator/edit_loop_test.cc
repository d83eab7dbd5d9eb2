// The local edit loop end to end with mock scorers: convergence to the mocks' optima,
// determinism, resume == uninterrupted, ablation switches, and bad input.
#include "coordinator/edit_loop.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/atomic_file.h"
#include "renderer/texel_map.h"

namespace pb {
namespace {

namespace fs = std::filesystem;

std::string TempDir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("pb_edit_loop_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(p);
  return p.string();
}

// Small and fast: narrow fields, 16/32 renders, low Fourier frequencies.
EditConfig FastConfig() {
  EditConfig c;
  EXPECT_TRUE(ApplyPreset("fast", c).ok());
  for (FieldConfig* f : {&c.model.localization, &c.model.texture, &c.model.background}) {
    f->width = 32;
    f->fourier_features = 16;
    f->depth = 2;
    f->sigma = 2;
  }
  c.stage_resolutions = {16, 32};
  c.views = 2;
  c.steps = 6;
  c.checkpoint_every = 3;
  c.snapshots = 2;
  c.export_resolution = 64;
  c.model.threads = 1;
  c.mesh = "builtin:creature?seed=2";
  return c;
}

struct Regions {
  double high_fraction = 0;   // share of chart texels with p > 0.5
  double mean_y_high = 0, mean_y_low = 0;
  double tex_in_region[3] = {0, 0, 0};  // mean texture colour where p > 0.5
  double mean_p = 0;
};

Regions Measure(EditLoop& loop) {
  const int R = 64;
  auto maps = loop.local_model()->BakeMaps(R);
  EXPECT_TRUE(maps.ok());
  const TexelMap tm = BuildTexelMap(loop.local_model()->mesh(), R);
  Regions r;
  int high = 0, low = 0, inside = 0;
  for (int i = 0; i < tm.size(); ++i) {
    if (!tm.inside[i]) continue;
    ++inside;
    const float p = maps->localization.data[tm.texel[i]];
    r.mean_p += p;
    if (p > 0.5f) {
      ++high;
      r.mean_y_high += tm.point[i].y;
      for (int c = 0; c < 3; ++c) r.tex_in_region[c] += maps->texture.data[tm.texel[i] * 3 + c];
    } else {
      ++low;
      r.mean_y_low += tm.point[i].y;
    }
  }
  r.high_fraction = double(high) / inside;
  r.mean_p /= inside;
  if (high) r.mean_y_high /= high;
  if (low) r.mean_y_low /= low;
  for (double& v : r.tex_in_region) v /= std::max(high, 1);
  return r;
}

std::unique_ptr<EditLoop> MakeLoop(const EditConfig& c) {
  auto stages = CreateLocalStages(c);
  EXPECT_TRUE(stages.ok()) << stages.status();
  auto loop = EditLoop::Create(c, std::move(stages).value());
  EXPECT_TRUE(loop.ok()) << loop.status();
  return std::move(loop).value();
}

TEST(EditLoopConvergence, GaussianMockPaintsTheTargetColour) {
  // Every branch's target is its prompt's colour everywhere: the texture branch drives p -> 1
  // and the texture to the style colour.
  EditConfig c = FastConfig();
  c.scorer = "gaussian";
  c.prompt.style = "red";
  c.steps = 120;
  c.model.learning_rate = 3e-3;
  auto loop = MakeLoop(c);
  for (int i = 0; i < c.steps; ++i) ASSERT_TRUE(loop->Step().ok());
  const Regions r = Measure(*loop);
  EXPECT_GT(r.mean_p, 0.8);
  // "red" is (1, 0, 0) in the colour vocabulary.
  EXPECT_GT(r.tex_in_region[0], 0.8);
  EXPECT_LT(r.tex_in_region[1], 0.2);
  EXPECT_LT(r.tex_in_region[2], 0.2);
}

TEST(EditLoopConvergence, RegionMockLocalizesTheTopAndTexturesIt) {
  // Side views: the mock's "top rows of the silhouette" is then the creature's upper part.
  EditConfig c = FastConfig();
  c.scorer = "region";
  c.prompt.style = "blue";
  c.cameras.elevation_min = 0;
  c.cameras.elevation_max = 20;
  c.steps = 200;
  c.views = 4;
  c.model.learning_rate = 3e-3;
  auto loop = MakeLoop(c);
  for (int i = 0; i < c.steps; ++i) ASSERT_TRUE(loop->Step().ok());
  const Regions r = Measure(*loop);
  std::printf("region: high %.3f, mean y high %.3f low %.3f, tex %.2f %.2f %.2f\n", r.high_fraction, r.mean_y_high,
              r.mean_y_low, r.tex_in_region[0], r.tex_in_region[1], r.tex_in_region[2]);
  EXPECT_GT(r.high_fraction, 0.05);  // a region, not nothing ...
  EXPECT_LT(r.high_fraction, 0.7);   // ... and not everything
  EXPECT_GT(r.mean_y_high, r.mean_y_low + 0.05);
  EXPECT_GT(r.tex_in_region[2], r.tex_in_region[0] + 0.2);  // blue inside the region
}

std::map<std::string, std::string> ReadOutputs(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const char* name : {"localization.exr", "localization.png", "texture.png", "background.png", "result.glb",
                           "progress.png"}) {
    auto bytes = ReadFile((fs::path(dir) / name).string());
    EXPECT_TRUE(bytes.ok()) << name << ": " << bytes.status();
    files[name] = bytes.ok() ? *bytes : "";
  }
  return files;
}

class EditLoopDeterminism : public ::testing::TestWithParam<FieldEncoding> {};
INSTANTIATE_TEST_SUITE_P(Encodings, EditLoopDeterminism,
                         ::testing::Values(FieldEncoding::kFourier, FieldEncoding::kHashGrid),
                         [](const auto& info) { return info.param == FieldEncoding::kFourier ? "Fourier" : "HashGrid"; });

TEST_P(EditLoopDeterminism, SameSeedSameFilesAndResumeEqualsUninterrupted) {
  EditConfig c = FastConfig();
  for (FieldConfig* f : {&c.model.localization, &c.model.texture, &c.model.background}) {
    f->encoding = GetParam();
    f->hashgrid.levels = 6;
    f->hashgrid.log2_table_size = 12;
    f->hashgrid.finest_resolution = 128;
    f->hashgrid.width = 16;
  }
  c.model.chunk_points = 512;  // several chunks, recomputed in Apply
  const std::string a = TempDir("a"), b = TempDir("b"), part = TempDir("part");
  RunOptions o;
  o.progress_bar = false;
  o.out_dir = a;
  auto ra = RunLocalEdit(c, o);
  ASSERT_TRUE(ra.ok()) << ra.status();
  EXPECT_TRUE(ra->finished);
  o.out_dir = b;
  ASSERT_TRUE(RunLocalEdit(c, o).ok());
  const auto files_a = ReadOutputs(a);
  EXPECT_EQ(files_a, ReadOutputs(b));

  // Interrupted after its first checkpoint, then resumed from the folder.
  o.out_dir = part;
  o.stop_after = 3;
  auto rp = RunLocalEdit(c, o);
  ASSERT_TRUE(rp.ok()) << rp.status();
  EXPECT_FALSE(rp->finished);
  EXPECT_FALSE(fs::exists(fs::path(part) / "edit.json"));
  auto stored = EditLoop::ReadCheckpointConfig(part);
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(EditConfigToJson(*stored), EditConfigToJson(c));
  o.stop_after = -1;
  auto rr = RunLocalEdit(*stored, o, part);
  ASSERT_TRUE(rr.ok()) << rr.status();
  EXPECT_EQ(rr->steps_done, 6);
  EXPECT_EQ(files_a, ReadOutputs(part));

  EditConfig other = c;
  other.seed = 9;
  o.out_dir = TempDir("other");
  ASSERT_TRUE(RunLocalEdit(other, o).ok());
  EXPECT_NE(files_a.at("texture.png"), ReadOutputs(o.out_dir).at("texture.png"));
  for (const std::string& d : {a, b, part, o.out_dir}) fs::remove_all(d);
}

TEST(EditLoopAblations, StageSelectionScoresOnlyTheChosenStages) {
  EditConfig c = FastConfig();
  c.lambdas = {{1, 1}, {0.5, 0.5}};
  for (StageSelection sel : {StageSelection::kCascade, StageSelection::kStage1Only, StageSelection::kStage2Only}) {
    c.stages = sel;
    auto loop = MakeLoop(c);
    auto r = loop->Step();
    ASSERT_TRUE(r.ok()) << r.status();
    const double s1 = r->losses[0][0] + r->losses[0][1] + r->losses[0][2];
    const double s2 = r->losses[1][0] + r->losses[1][1] + r->losses[1][2];
    EXPECT_EQ(s1 > 0, sel != StageSelection::kStage2Only) << StageSelectionName(sel);
    EXPECT_EQ(s2 > 0, sel != StageSelection::kStage1Only) << StageSelectionName(sel);
  }
}

TEST(EditLoopAblations, CompositionAndBackgroundSwitches) {
  EditConfig c = FastConfig();
  c.lambdas = {{1, 1}, {1, 1}};
  c.steps = 4;
  c.composition = Composition::kInSeries;
  auto loop = MakeLoop(c);
  auto first = loop->Step();  // localization phase: no texture branch
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first->losses[0][kTextureBranch], 0);
  EXPECT_GT(first->losses[0][kLocalizationBranch], 0);
  ASSERT_TRUE(loop->Step().ok());
  auto third = loop->Step();  // texture phase: only the texture branch
  EXPECT_GT(third->losses[0][kTextureBranch], 0);
  EXPECT_EQ(third->losses[0][kLocalizationBranch], 0);

  c.composition = Composition::kSimultaneous;
  c.model.background_branch = false;
  auto no_bg = MakeLoop(c)->Step();
  ASSERT_TRUE(no_bg.ok());
  EXPECT_EQ(no_bg->losses[0][kBackgroundBranch], 0);
  EXPECT_GT(no_bg->losses[0][kTextureBranch], 0);
}

TEST(EditLoopBadInput, RejectedBeforeAnythingIsWritten) {
  const std::string dir = TempDir("bad");
  RunOptions o;
  o.out_dir = dir;
  o.progress_bar = false;
  struct Bad {
    const char* what;
    std::function<void(EditConfig&)> mutate;
    const char* expect;
  };
  const Bad cases[] = {
      {"empty object", [](EditConfig& c) { c.prompt.object = ""; }, "object"},
      {"overlong edit", [](EditConfig& c) { c.prompt.edit = std::string(600, 'x'); }, "edit"},
      {"negative lambda", [](EditConfig& c) { c.lambdas[1].end = -0.5; }, "lambdas[1]"},
      {"NaN lambda", [](EditConfig& c) { c.lambdas[0].start = std::nan(""); }, "lambdas[0]"},
      {"zero steps", [](EditConfig& c) { c.steps = 0; }, "steps"},
      {"unknown scorer", [](EditConfig& c) { c.scorer = "bogus"; }, "bogus"},
      {"missing mesh", [](EditConfig& c) { c.mesh = "/nonexistent/mesh.obj"; }, "/nonexistent/mesh.obj"},
  };
  for (const Bad& b : cases) {
    EditConfig c = FastConfig();
    b.mutate(c);
    auto r = RunLocalEdit(c, o);
    ASSERT_FALSE(r.ok()) << b.what;
    EXPECT_NE(r.status().message().find(b.expect), std::string::npos) << b.what << ": " << r.status();
    EXPECT_FALSE(fs::exists(dir)) << b.what << " left files behind";
  }
  // An output folder that cannot be created.
  const std::string file = TempDir("file");
  std::ofstream(file) << "x";
  o.out_dir = file + "/sub";
  auto r = RunLocalEdit(FastConfig(), o);
  EXPECT_FALSE(r.ok());
  fs::remove(file);
}

}  // namespace
}  // namespace pb
