// The tiny prior's machinery on a prior trained here for a few steps: folder format, tokens,
// resumable deterministic training, the `tiny` backend's contract and the sampler.
#include "scorer/tiny_prior.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <map>

#include "common/atomic_file.h"
#include "prior/prior_dataset.h"
#include "prior/prior_sampler.h"
#include "prior/prior_training.h"
#include "scorer/cascade_stage.h"
#include "scorer/tiny_stage.h"
#include "scorer/tiny_unet.h"
#include "scorer/torch_placement.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;

const PriorDataset& MicroData() {
  static const PriorDataset* data = [] {
    PriorDatasetOptions o;
    o.examples = 48;
    o.mesh_seeds = 3;
    o.seed = 1;
    o.held_out_captions = {"a 3d render of a gray creature with red tail"};
    return new PriorDataset(MakePriorDataset(o).value());
  }();
  return *data;
}

PriorTrainingData Training() {
  PriorTrainingData d;
  d.resolution = MicroData().resolution;
  d.pixels = &MicroData().pixels;
  d.captions = &MicroData().captions;
  d.held_out_captions = {"a 3d render of a gray creature with red tail"};
  return d;
}

PriorTrainingOptions MicroOptions(const std::string& out) {
  PriorTrainingOptions o;
  o.out = out;
  o.seed = 9;
  o.steps = {6, 6};
  o.batch = {4, 2};
  o.warmup = 2;
  o.checkpoint_every = 2;
  o.quiet = true;
  return o;
}

// One micro prior for the suite (trained once).
const std::string& MicroPrior() {
  static const std::string* folder = [] {
    static test_support::ScratchDir dir;
    EXPECT_TRUE(TrainTinyPrior(Training(), MicroOptions(dir.path())).ok());
    return new std::string(dir.path());
  }();
  return *folder;
}

std::vector<torch::Tensor> Weights(const std::string& folder, int stage) {
  const TinyPriorConfig prior = ReadTinyPriorConfig(folder).value();
  TinyStageNet net = LoadTinyStage(folder, prior, stage).value();
  std::vector<torch::Tensor> out;
  for (const auto& p : net->parameters()) out.push_back(p.detach().clone());
  return out;
}

void ExpectSameWeights(const std::string& a, const std::string& b, int stage) {
  const auto x = Weights(a, stage), y = Weights(b, stage);
  ASSERT_EQ(x.size(), y.size());
  for (size_t i = 0; i < x.size(); ++i) EXPECT_TRUE(torch::equal(x[i], y[i])) << "stage " << stage << " tensor " << i;
}

PriorTrainingOptions MicroV2Options(const std::string& out, std::vector<int> steps) {
  PriorTrainingOptions o = MicroOptions(out);
  o.architecture = "v2";
  o.steps = std::move(steps);
  return o;
}

TEST(TinyPriorTokens, MapWordsToIdsPadAndTruncate) {
  TinyPriorConfig c = DefaultTinyPriorConfig({"a", "creature", "gray", "render", "tail", "with", "yellow"});
  c.max_tokens = 6;
  EXPECT_EQ(c.vocabulary[0], "<pad>");
  EXPECT_EQ(c.vocabulary[1], "<unk>");
  const std::vector<int64_t> ids = TokenizePrompt(c, "A gray creature with a WING");
  EXPECT_EQ(ids, (std::vector<int64_t>{2, 4, 3, 7, 2, 1}));  // case-folded; wing is unknown
  EXPECT_EQ(TokenizePrompt(c, "tail"), (std::vector<int64_t>{6, 0, 0, 0, 0, 0}));
  EXPECT_EQ(TokenizePrompt(c, ""), std::vector<int64_t>(6, 0));
  EXPECT_EQ(TokenizePrompt(c, "a a a a a a a a").size(), 6u);
}

TEST(TinyPriorFolder, ConfigRoundTripsAndBadFilesAreNamed) {
  test_support::ScratchDir dir;
  TinyPriorConfig c = DefaultTinyPriorConfig({"tail"});
  c.seed = 42;
  c.trained_steps = {3, 4};
  c.held_out_captions = {"x"};
  ASSERT_TRUE(WriteTinyPriorConfig(c, dir.path()).ok());
  const TinyPriorConfig r = ReadTinyPriorConfig(dir.path()).value();
  EXPECT_EQ(r.vocabulary, c.vocabulary);
  EXPECT_EQ(r.stages[1].space_to_depth, 2);
  EXPECT_EQ(r.stages[1].lower_resolution, 16);
  EXPECT_EQ(r.seed, 42u);
  EXPECT_EQ(r.trained_steps, (std::vector<int>{3, 4}));
  EXPECT_EQ(r.held_out_captions, (std::vector<std::string>{"x"}));

  dir.Write("prior.json", "{\"format\": \"something-else\"}");
  EXPECT_THAT(std::string(ReadTinyPriorConfig(dir.path()).status().message()),
              HasSubstr("format is not paintbrush-tiny-prior/1"));
  dir.Write("prior.json", "{nope");
  EXPECT_THAT(std::string(ReadTinyPriorConfig(dir.path()).status().message()), HasSubstr("prior.json"));
  EXPECT_FALSE(ReadTinyPriorConfig(dir / "missing").ok());
}

TEST(TinyPriorTraining, WritesTheFolderAndAnInterruptedRunResumesToTheSameWeights) {
  const std::string& straight = MicroPrior();
  for (const char* f : {"prior.json", "stage1.pt", "stage2.pt", "log.csv", "checkpoint/stage1-train.pt"})
    EXPECT_TRUE(fs::exists(fs::path(straight) / f)) << f;
  const TinyPriorConfig prior = ReadTinyPriorConfig(straight).value();
  EXPECT_EQ(prior.trained_steps, (std::vector<int>{6, 6}));
  EXPECT_EQ(prior.dataset_size, 48);
  EXPECT_EQ(prior.held_out_captions, (std::vector<std::string>{"a 3d render of a gray creature with red tail"}));

  test_support::ScratchDir dir;
  std::atomic<int> asked{0};
  PriorTrainingOptions first = MicroOptions(dir.path()), again = MicroOptions(dir.path());
  first.command = "train-prior --first";
  again.command = "train-prior --again";
  const absl::Status stopped = TrainTinyPrior(Training(), first, [&] { return ++asked > 7; });
  ASSERT_EQ(stopped.code(), absl::StatusCode::kCancelled) << stopped;
  EXPECT_THAT(std::string(stopped.message()), HasSubstr("resumes"));
  ASSERT_TRUE(TrainTinyPrior(Training(), again).ok());
  // The record keeps the command that started the run and the one that finished it.
  EXPECT_EQ(ReadTinyPriorConfig(dir.path()).value().command, "train-prior --first; resumed as: train-prior --again");
  for (int stage : {1, 2}) ExpectSameWeights(straight, dir.path(), stage);
  // The weights moved away from the zero-initialized output.
  const auto w = Weights(straight, 1);
  EXPECT_GT(w.back().abs().sum().item<double>(), 0);
}

TEST(TinyPriorTraining, RefusesToResumeOnOtherDataAndBadOptions) {
  test_support::ScratchDir dir;
  PriorTrainingOptions o = MicroOptions(dir.path());
  o.steps = {1, 1};
  ASSERT_TRUE(TrainTinyPrior(Training(), o).ok());
  std::vector<std::string> captions = MicroData().captions;
  captions[0] = "a 3d render of a gray creature with zebra tail";
  PriorTrainingData other = Training();
  other.captions = &captions;
  EXPECT_EQ(TrainTinyPrior(other, o).code(), absl::StatusCode::kFailedPrecondition);
  o.steps = {1};
  EXPECT_THAT(std::string(TrainTinyPrior(Training(), o).message()), HasSubstr("one number per stage"));
  o.steps = {0, 1};  // a stage of 0 steps keeps warm-start weights, and there are none
  EXPECT_THAT(std::string(TrainTinyPrior(Training(), o).message()), HasSubstr("init_from"));
  PriorTrainingData empty;
  EXPECT_FALSE(TrainTinyPrior(empty, MicroOptions(dir.path())).ok());
}

// Architecture v2: per-token cross-attention. It round-trips through prior.json, attends where
// the feature maps are 8^2 or smaller, reads which token is where, and masks the padding.
TEST(TinyPriorArchitecture, V2AttendsToTokensAndRoundTrips) {
  test_support::ScratchDir dir;
  const TinyPriorConfig c = DefaultTinyPriorConfig({"blue", "red", "tail", "head", "with"}, "v2");
  ASSERT_TRUE(WriteTinyPriorConfig(c, dir.path()).ok());
  const TinyPriorConfig r = ReadTinyPriorConfig(dir.path()).value();
  EXPECT_EQ(r.text_encoder, "tokens");
  EXPECT_EQ(r.stages[0].attention_resolution, 8);
  EXPECT_EQ(r.stages[0].prediction, "v");
  EXPECT_EQ(DefaultTinyPriorConfig({"tail"}).text_encoder, "mean");  // v1 stays the default

  torch::manual_seed(3);
  TinyStageNet net(r, 1);
  int attention_blocks = 0;
  for (const auto& item : net->named_modules())
    if (item.key().find("attend") != std::string::npos && item.key().find('.', item.key().find("attend")) == std::string::npos)
      ++attention_blocks;
  EXPECT_EQ(attention_blocks, 3);  // 16^2: down at 8^2, the 4^2 middle, up at 8^2
  torch::NoGradGuard no_grad;
  const torch::Tensor z = torch::randn({2, 3, 16, 16});
  const torch::Tensor t = torch::full({2}, 500, torch::kInt64);
  const torch::Tensor a = torch::tensor({{4, 5, 2, 0}, {4, 5, 3, 0}}, torch::kInt64);
  const torch::Tensor b = torch::tensor({{2, 5, 4, 0}, {3, 5, 4, 0}}, torch::kInt64);  // the same words, another order
  for (auto& p : net->parameters()) p.add_(torch::randn_like(p) * 0.05);
  const torch::Tensor out_a = net->Raw(z, t, a), out_b = net->Raw(z, t, b);
  EXPECT_GT((out_a - out_b).abs().max().item<double>(), 1e-4);
  // Padding is masked out of the attention, and the empty prompt (only the null token) works.
  const torch::Tensor padded = torch::tensor({{4, 5, 2, 0, 0, 0}, {4, 5, 3, 0, 0, 0}}, torch::kInt64);
  EXPECT_TRUE(torch::allclose(out_a, net->Raw(z, t, padded), 0, 1e-5));
  EXPECT_TRUE(torch::isfinite(net->Raw(z, t, torch::zeros({2, 4}, torch::kInt64))).all().item<bool>());
  // A bad key is named.
  dir.Write("prior.json", "");
  TinyPriorConfig bad = c;
  bad.text_encoder = "mean";
  ASSERT_TRUE(WriteTinyPriorConfig(bad, dir.path()).ok());
  EXPECT_THAT(std::string(ReadTinyPriorConfig(dir.path()).status().message()),
              HasSubstr("attention_resolution needs text_encoder"));
}

TEST(TinyPriorTraining, V2TrainsAndResumesToTheSameWeights) {
  test_support::ScratchDir straight, stopped;
  PriorTrainingOptions o = MicroV2Options(straight.path(), {4, 4});
  ASSERT_TRUE(TrainTinyPrior(Training(), o).ok());
  EXPECT_EQ(ReadTinyPriorConfig(straight.path()).value().text_encoder, "tokens");
  o.out = stopped.path();
  std::atomic<int> asked{0};
  ASSERT_EQ(TrainTinyPrior(Training(), o, [&] { return ++asked > 5; }).code(), absl::StatusCode::kCancelled);
  o.architecture = "v1";  // a resume keeps the checkpoint's architecture
  ASSERT_TRUE(TrainTinyPrior(Training(), o).ok());
  for (int stage : {1, 2}) ExpectSameWeights(straight.path(), stopped.path(), stage);
}

// The detail weight is a stage-2 loss term: stage 1 trains as before, byte for byte; stage 2
// moves; a negative weight is refused.
TEST(TinyPriorTraining, DetailWeightTrainsOnlyStageTwoOtherwise) {
  test_support::ScratchDir plain, detail;
  ASSERT_TRUE(TrainTinyPrior(Training(), MicroV2Options(plain.path(), {3, 3})).ok());
  PriorTrainingOptions o = MicroV2Options(detail.path(), {3, 3});
  o.detail_weight = 4;
  ASSERT_TRUE(TrainTinyPrior(Training(), o).ok());
  ExpectSameWeights(plain.path(), detail.path(), 1);
  const auto x = Weights(plain.path(), 2), y = Weights(detail.path(), 2);
  ASSERT_EQ(x.size(), y.size());
  bool moved = false;
  for (size_t i = 0; i < x.size(); ++i) moved = moved || !torch::equal(x[i], y[i]);
  EXPECT_TRUE(moved) << "the detail band changes stage 2's gradient";
  o.detail_weight = -1;
  o.out = (fs::path(detail.path()) / "bad").string();
  EXPECT_THAT(std::string(TrainTinyPrior(Training(), o).message()), HasSubstr("detail_weight must be >= 0"));
}

// `config` with the stages of `architecture`: a newer architecture over older weights.
TinyPriorConfig WithStages(TinyPriorConfig config, const std::string& architecture) {
  config.stages = DefaultTinyPriorConfig(config.vocabulary, architecture).stages;
  return config;
}

// Stage 2's eps on fixed inputs (a captioned row and an unconditional one), the same every call.
torch::Tensor StageTwoOutput(TinyStageNet& net, const TinyPriorConfig& config) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(11);
  const torch::Tensor z = torch::randn({2, 3, 64, 64}), low = torch::randn({2, 3, 16, 16});
  const torch::Tensor t = torch::tensor({100, 700}, torch::kInt64), s = torch::tensor({20, 300}, torch::kInt64);
  const torch::Tensor tokens = torch::stack({torch::tensor(TokenizePrompt(config, "a 3d render of a gray creature with red tail")),
                                             torch::tensor(TokenizePrompt(config, ""))});
  return net(z, t, tokens, low, s);
}

// Warm start: v3 is v2 plus stage-2 attention at 16^2, whose output starts at zero, so a v3 net
// loaded from v2 weights is the v2 net; training then moves only what it trains.
TEST(TinyPriorTraining, V3WarmStartsFromV2WeightsAsTheSameNetwork) {
  test_support::ScratchDir v2, v3;
  ASSERT_TRUE(TrainTinyPrior(Training(), MicroV2Options(v2.path(), {3, 3})).ok());
  const TinyPriorConfig old_config = ReadTinyPriorConfig(v2.path()).value();
  const TinyPriorConfig new_config = WithStages(old_config, "v3");
  EXPECT_EQ(new_config.stages[1].attention_resolution, 16);
  EXPECT_EQ(new_config.stages[0].attention_resolution, old_config.stages[0].attention_resolution);

  torch::manual_seed(5);
  TinyStageNet wide(new_config, 2);
  const auto fresh = LoadMatchingWeights(wide, (fs::path(v2.path()) / "stage2.pt").string());
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  ASSERT_FALSE(fresh->empty());
  for (const std::string& name : *fresh) EXPECT_THAT(name, HasSubstr("attend")) << name;
  TinyStageNet narrow = LoadTinyStage(v2.path(), old_config, 2).value();
  for (const auto& p : narrow->named_parameters())
    EXPECT_TRUE(torch::equal(p.value(), wide->named_parameters()[p.key()])) << p.key();
  wide->eval();
  EXPECT_TRUE(torch::allclose(StageTwoOutput(wide, old_config), StageTwoOutput(narrow, old_config), 1e-5, 1e-6));

  // A file that is not a subset of the net is named, not half-loaded: v3 weights into v2.
  TinyStageNet v3_net(new_config, 2);
  ASSERT_TRUE(SaveStageWeights(v3_net, (fs::path(v3.path()) / "wide.pt").string()).ok());
  TinyStageNet v2_net(old_config, 2);
  const auto refused = LoadMatchingWeights(v2_net, (fs::path(v3.path()) / "wide.pt").string());
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("attend"));
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("does not have"));

  // train-prior --init: stage 1 kept (0 steps), stage 2 trained from the v2 weights.
  PriorTrainingOptions w = MicroOptions(v3.path());
  w.architecture = "v3";
  w.init_from = v2.path();
  w.steps = {0, 2};
  w.command = "train-prior --init";
  EXPECT_TRUE(CheckWarmStart(w).ok()) << CheckWarmStart(w);
  ASSERT_TRUE(TrainTinyPrior(Training(), w).ok());
  const TinyPriorConfig written = ReadTinyPriorConfig(v3.path()).value();
  EXPECT_EQ(written.stages[1].attention_resolution, 16);
  EXPECT_THAT(written.command, HasSubstr("warm-started from those weights as: train-prior --init"));
  EXPECT_THAT(written.command, Not(HasSubstr("resumed as"))) << "a first run is not a resume";
  ExpectSameWeights(v2.path(), v3.path(), 1);
  TinyStageNet trained = LoadTinyStage(v3.path(), written, 2).value();
  double moved = 0;
  for (const auto& p : trained->named_parameters())
    if (p.key().find("attend") == std::string::npos) {
      torch::Tensor before;
      for (const auto& q : narrow->named_parameters())
        if (q.key() == p.key()) before = q.value();
      ASSERT_TRUE(before.defined()) << p.key();
      moved += (p.value() - before).abs().sum().item<double>();
    }
  EXPECT_GT(moved, 0);
  // A stage of 0 steps must be all of the init's: v2's stage 2 lacks v3's attention.
  test_support::ScratchDir bad;
  w.out = bad.path();
  w.steps = {1, 0};
  EXPECT_THAT(std::string(CheckWarmStart(w).message()), HasSubstr("has 0 steps"));  // before any data
  EXPECT_THAT(std::string(TrainTinyPrior(Training(), w).message()), HasSubstr("has 0 steps"));
  // A folder without a stage's weights, and a stage file of another shape, named up front.
  test_support::ScratchDir partial;
  fs::copy(fs::path(v2.path()) / "prior.json", partial / "prior.json");
  fs::copy(fs::path(v2.path()) / "stage1.pt", partial / "stage1.pt");
  test_support::ScratchDir fresh_out;
  w.out = fresh_out.path();
  w.init_from = partial.path();
  w.steps = {0, 1};
  EXPECT_THAT(std::string(CheckWarmStart(w).message()), HasSubstr("stage2.pt: no such file"));
  fs::copy(fs::path(v2.path()) / "stage1.pt", partial / "stage2.pt");
  EXPECT_THAT(std::string(CheckWarmStart(w).message()), HasSubstr("there and"));
}

StageConfig TinyConfig(int stage, const std::string& folder) {
  StageConfig c;
  c.type = "tiny";
  c.stage = stage;
  c.resolution = stage == 1 ? 16 : 64;
  c.lower_resolution = stage == 1 ? 0 : 16;
  c.params = {{"weights", folder}};
  return c;
}

// v4 is v2 with a second block per level in stage 2: same width in and out and a zero last
// conv, so it starts as v2's function from v2's weights, the new blocks are the only new
// tensors, they change the output once they move, and prior.json keeps the count.
TEST(TinyPriorTraining, V4WarmStartsFromV2WeightsAsTheSameNetwork) {
  test_support::ScratchDir v2, v4;
  ASSERT_TRUE(TrainTinyPrior(Training(), MicroV2Options(v2.path(), {2, 2})).ok());
  const TinyPriorConfig old_config = ReadTinyPriorConfig(v2.path()).value();
  const TinyPriorConfig deep_config = WithStages(old_config, "v4");
  EXPECT_EQ(deep_config.stages[1].blocks, 2);
  EXPECT_EQ(deep_config.stages[0].blocks, 1);
  EXPECT_EQ(old_config.stages[1].blocks, 1) << "v2's prior.json";

  torch::manual_seed(3);
  TinyStageNet deep(deep_config, 2);
  const auto fresh = LoadMatchingWeights(deep, (fs::path(v2.path()) / "stage2.pt").string());
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  ASSERT_FALSE(fresh->empty());
  for (const std::string& name : *fresh) EXPECT_THAT(name, HasSubstr("_more.")) << name;
  TinyStageNet shallow = LoadTinyStage(v2.path(), old_config, 2).value();
  deep->eval();
  const torch::Tensor before = StageTwoOutput(shallow, old_config);
  EXPECT_TRUE(torch::allclose(StageTwoOutput(deep, old_config), before, 1e-5, 1e-6));
  {
    torch::NoGradGuard no_grad;
    for (const auto& p : deep->unet->up_more->named_parameters())
      if (p.key().find("conv2.weight") != std::string::npos) p.value().normal_(0, 0.05);
  }
  EXPECT_GT((StageTwoOutput(deep, old_config) - before).abs().max().item<double>(), 1e-3) << "the blocks are in the path";

  // Through train-prior --init: the count is written and read back, stage 1 is the init's.
  PriorTrainingOptions w = MicroOptions(v4.path());
  w.architecture = "v4";
  w.init_from = v2.path();
  w.steps = {0, 2};
  w.command = "train-prior --arch v4 --init";
  ASSERT_TRUE(TrainTinyPrior(Training(), w).ok());
  const TinyPriorConfig written = ReadTinyPriorConfig(v4.path()).value();
  EXPECT_EQ(written.stages[1].blocks, 2);
  ExpectSameWeights(v2.path(), v4.path(), 1);
  EXPECT_TRUE(LoadTinyStage(v4.path(), written, 2).ok());
  // Weights with more blocks than the config are named, not half-loaded.
  EXPECT_THAT(std::string(LoadTinyStage(v4.path(), old_config, 2).status().message()), HasSubstr("_more"));
  // And weights without the blocks prior.json describes: named, not left at their initialization.
  EXPECT_THAT(std::string(LoadTinyStage(v2.path(), written, 2).status().message()), HasSubstr("lacks 40 of its tensors"));

  // A block count outside [1, 4] is refused by name.
  std::string text = ReadFile((fs::path(v4.path()) / "prior.json").string()).value();
  const size_t at = text.find("\"blocks\": 2");
  ASSERT_NE(at, std::string::npos) << text;
  text.replace(at, std::string("\"blocks\": 2").size(), "\"blocks\": 0");
  test_support::ScratchDir bad;
  bad.Write("prior.json", text);
  EXPECT_THAT(std::string(ReadTinyPriorConfig(bad.path()).status().message()),
              HasSubstr("stages[].blocks must be in [1, 4], got 0"));
}

// v5 runs stage 2 at full resolution: no space-to-depth, so its first and last convolutions
// change shape. v2's stage 2 warm-starts it by unfolding them; --init-stages 1 keeps v2's stage 1
// and starts stage 2 fresh instead.
TEST(TinyPriorTraining, V5TrainsAFullResolutionStageTwoOverAWarmStartedStageOne) {
  test_support::ScratchDir v2, v5, unstarted;
  ASSERT_TRUE(TrainTinyPrior(Training(), MicroV2Options(v2.path(), {2, 2})).ok());
  const TinyPriorConfig full = WithStages(ReadTinyPriorConfig(v2.path()).value(), "v5");
  EXPECT_EQ(full.stages[1].space_to_depth, 1);
  EXPECT_EQ(full.stages[1].attention_resolution, 16) << "its coarsest level: 64 / 2^2";
  EXPECT_EQ(full.stages[0].space_to_depth, 1);

  PriorTrainingOptions w = MicroOptions(v5.path());
  w.architecture = "v5";
  w.init_from = v2.path();
  w.steps = {0, 2};
  // Stage 1 at 0 steps must be warm-started, or it would keep untrained weights.
  w.out = unstarted.path();
  w.init_stages = {2};
  EXPECT_THAT(std::string(CheckWarmStart(w).message()), HasSubstr("stage 1 has 0 steps but is not among the warm-started"));
  EXPECT_THAT(std::string(TrainTinyPrior(Training(), w).message()), HasSubstr("stage 1 has 0 steps"));

  w.out = v5.path();
  w.init_stages = {1};
  ASSERT_TRUE(CheckWarmStart(w).ok());
  ASSERT_TRUE(TrainTinyPrior(Training(), w).ok());
  const TinyPriorConfig written = ReadTinyPriorConfig(v5.path()).value();
  EXPECT_EQ(written.stages[1].space_to_depth, 1);
  EXPECT_EQ(written.stages[1].attention_resolution, 16);
  ExpectSameWeights(v2.path(), v5.path(), 1);
  TinyStageNet stage2 = LoadTinyStage(v5.path(), written, 2).value();
  const torch::Tensor out = StageTwoOutput(stage2, written);
  EXPECT_EQ(out.size(-1), 64);
  EXPECT_TRUE(torch::isfinite(out).all().item<bool>());
  // v5 weights under v2's prior.json are refused by name, not half-loaded.
  EXPECT_FALSE(LoadTinyStage(v5.path(), ReadTinyPriorConfig(v2.path()).value(), 2).ok());
}

// v2's stage 2 runs its UNet on 2x2 pixel blocks; v5's is the same UNet on pixels. The warm start
// copies every inner tensor and folds the stem (summed over the block: a flat image gets v2's
// features) and the head (averaged: each block's mean output is v2's).
TEST(TinyPriorTraining, V2StageTwoWarmStartsV5ByUnfoldingItsFirstAndLastConvolutions) {
  test_support::ScratchDir v2, v5, trained, v4, refused;
  ASSERT_TRUE(TrainTinyPrior(Training(), MicroV2Options(v2.path(), {2, 2})).ok());
  PriorTrainingOptions w = MicroOptions(v5.path());
  w.architecture = "v5";
  w.init_from = v2.path();
  w.steps = {0, 0};
  ASSERT_TRUE(CheckWarmStart(w).ok()) << CheckWarmStart(w);
  ASSERT_TRUE(TrainTinyPrior(Training(), w).ok());

  const TinyPriorConfig folded_config = ReadTinyPriorConfig(v2.path()).value();
  const TinyPriorConfig full_config = ReadTinyPriorConfig(v5.path()).value();
  ASSERT_EQ(full_config.stages[1].space_to_depth, 1);
  TinyStageNet folded = LoadTinyStage(v2.path(), folded_config, 2).value();
  TinyStageNet full = LoadTinyStage(v5.path(), full_config, 2).value();
  std::map<std::string, torch::Tensor> before;
  for (const auto& p : folded->named_parameters()) before[p.key()] = p.value();
  int copied = 0;
  for (const auto& p : full->named_parameters()) {
    ASSERT_TRUE(before.count(p.key())) << p.key();
    if (p.key() == "unet.stem.weight" || p.key() == "unet.head.weight" || p.key() == "unet.head.bias") {
      EXPECT_NE(before[p.key()].sizes(), p.value().sizes()) << p.key();
    } else {
      EXPECT_TRUE(torch::equal(before[p.key()], p.value())) << p.key();
      ++copied;
    }
  }
  EXPECT_EQ(copied + 3, int(before.size()));

  torch::NoGradGuard no_grad;
  torch::manual_seed(3);
  // The stem on a flat 6-channel image (z_t and the upsampled z_s): the same features inside.
  const torch::Tensor flat = torch::randn({1, 6, 1, 1}).expand({1, 6, 16, 16}).contiguous();
  const torch::Tensor v2_features = folded->unet->stem(torch::pixel_unshuffle(flat, 2));
  const torch::Tensor v5_features = full->unet->stem(flat);
  EXPECT_TRUE(torch::allclose(v2_features.index({0, torch::indexing::Slice(), 4, 4}),
                              v5_features.index({0, torch::indexing::Slice(), 8, 8}), 1e-4, 1e-6));
  // The head on flat features: v5's output is the mean of v2's over each 2x2 block.
  const torch::Tensor h = torch::randn({1, 32, 1, 1}).expand({1, 32, 8, 8}).contiguous();
  const torch::Tensor v2_out = torch::pixel_shuffle(folded->unet->head(h), 2);
  const torch::Tensor v5_out = full->unet->head(h);
  EXPECT_GT(v2_out.abs().max().item<double>(), 0) << "a trained head, not the zero it starts at";
  EXPECT_TRUE(torch::allclose(torch::avg_pool2d(v2_out, 2).index({0, torch::indexing::Slice(), 4, 4}),
                              v5_out.index({0, torch::indexing::Slice(), 4, 4}), 1e-4, 1e-6));

  // Training on from the unfolded weights works.
  w.out = trained.path();
  w.steps = {0, 2};
  ASSERT_TRUE(TrainTinyPrior(Training(), w).ok());
  const TinyPriorConfig trained_config = ReadTinyPriorConfig(trained.path()).value();
  TinyStageNet stage2 = LoadTinyStage(trained.path(), trained_config, 2).value();
  EXPECT_TRUE(torch::isfinite(StageTwoOutput(stage2, trained_config)).all().item<bool>());

  // v4's stage 2 has a second block per level, which v5 lacks: refused by name, before any data.
  PriorTrainingOptions o4 = MicroV2Options(v4.path(), {2, 2});
  o4.architecture = "v4";
  ASSERT_TRUE(TrainTinyPrior(Training(), o4).ok());
  w.init_from = v4.path();
  w.out = refused.path();
  const absl::Status extra = CheckWarmStart(w);
  EXPECT_THAT(std::string(extra.message()), HasSubstr("stage2.pt: holds unet.down_more")) << extra;
  EXPECT_THAT(std::string(extra.message()), HasSubstr("which the full-resolution network does not have"));
}

TEST(TinyBackend, ChecksItsConfigAgainstTheWeights) {
  RegisterTinyBackend();
  EXPECT_TRUE(CreateStage(TinyConfig(1, MicroPrior())).ok());
  StageConfig wrong = TinyConfig(1, MicroPrior());
  wrong.resolution = 64;
  EXPECT_THAT(std::string(CreateStage(wrong).status().message()), HasSubstr("use stage resolutions 16,64"));
  StageConfig param = TinyConfig(2, MicroPrior());
  param.params["temperature"] = "1";
  EXPECT_THAT(std::string(CreateStage(param).status().message()), HasSubstr("unknown key 'temperature'"));
  StageConfig g = TinyConfig(2, MicroPrior());
  g.params["guidance_scale"] = "-3";
  EXPECT_THAT(std::string(CreateStage(g).status().message()), HasSubstr("params.guidance_scale"));
  StageConfig missing = TinyConfig(1, "/nonexistent/prior");
  EXPECT_THAT(std::string(CreateStage(missing).status().message()), HasSubstr("/nonexistent/prior/prior.json"));
  StageConfig three = TinyConfig(1, MicroPrior());
  three.stage = 3;
  EXPECT_FALSE(CreateStage(three).ok());
  // Weights that do not match prior.json are refused with the file named.
  test_support::ScratchDir dir;
  fs::copy(fs::path(MicroPrior()) / "prior.json", dir / "prior.json");
  fs::copy(fs::path(MicroPrior()) / "stage1.pt", dir / "stage2.pt");
  EXPECT_THAT(std::string(CreateStage(TinyConfig(2, dir.path())).status().message()), HasSubstr("stage2.pt"));
}

ScoreRequest Request(int stage, int batch) {
  ScoreRequest r;
  r.stage = stage;
  const int res = stage == 1 ? 16 : 64;
  r.images = ImageBatch(batch, 3, res, res, 0.5f);
  for (size_t i = 0; i < r.images.data.size(); ++i) r.images.data[i] = float(i % 17) / 17.f;
  if (stage > 1) r.lower_images = ImageBatch(batch, 3, 16, 16, 0.3f);
  for (int b = 0; b < batch; ++b) {
    r.t.push_back(300 + 50 * b);
    if (stage > 1) r.s.push_back(100 + 20 * b);
    r.noise_seeds.push_back(77 + b);
  }
  r.prompt = "a 3d render of a gray creature with yellow tail";
  return r;
}

TEST(TinyBackend, ScoresDeterministicallyAndBatchesExactly) {
  RegisterTinyBackend();
  for (int stage : {1, 2}) {
    auto s = CreateStage(TinyConfig(stage, MicroPrior())).value();
    EXPECT_EQ(s->info().resolution, stage == 1 ? 16 : 64);
    EXPECT_THAT(s->info().model_id, HasSubstr("tiny:"));
    const ScoreRequest a = Request(stage, 2), b = Request(stage, 3);
    const ImageBatch ra = s->Score(a).value(), rb = s->Score(b).value();
    EXPECT_EQ(ra.batch, 2);
    EXPECT_EQ(ra.height, stage == 1 ? 16 : 64);
    EXPECT_EQ(ra.data, s->Score(a).value().data) << "same request, same residual";
    const auto many = s->ScoreMany({&a, &b});
    ASSERT_TRUE(many[0].ok() && many[1].ok());
    for (size_t i = 0; i < ra.data.size(); ++i) ASSERT_NEAR(many[0]->data[i], ra.data[i], 1e-5);
    for (size_t i = 0; i < rb.data.size(); ++i) ASSERT_NEAR(many[1]->data[i], rb.data[i], 1e-5);
    ScoreRequest bad = a;
    bad.t[0] = 5000;
    const auto mixed = s->ScoreMany({&bad, &a});
    EXPECT_FALSE(mixed[0].ok());
    EXPECT_TRUE(mixed[1].ok()) << "a bad request fails alone";
  }
}

// One guidance convention for every learned backend, the authors' (docs/tiny-prior.md):
// eps_hat = eps_c + g (eps_c - eps_u). Checked against the backend's own unguided answers: at
// g = 0 the prompt gives eps_c - eps, and a prompt of no words (the unconditional tokens)
// eps_u - eps, so the residual at g is r_c + g (r_c - r_u).
TEST(TinyBackend, GuidanceIsTheAuthorsForm) {
  RegisterTinyBackend();
  for (int stage : {1, 2}) {
    auto at = [&](double g) {
      StageConfig c = TinyConfig(stage, MicroPrior());
      c.params["guidance_scale"] = std::to_string(g);
      return CreateStage(c).value();
    };
    const ScoreRequest cond = Request(stage, 2);
    ScoreRequest uncond = cond;
    uncond.prompt = " ";
    auto g0 = at(0), g7 = at(7);
    const std::vector<float> rc = g0->Score(cond).value().data, ru = g0->Score(uncond).value().data;
    const std::vector<float> r7 = g7->Score(cond).value().data;
    double scale = 0;
    for (size_t i = 0; i < rc.size(); ++i) scale = std::max(scale, double(std::fabs(rc[i] - ru[i])));
    ASSERT_GT(scale, 1e-3) << "the caption changes the prediction";
    for (size_t i = 0; i < rc.size(); ++i) {
      // (The old eps_u + g (eps_c - eps_u) form is off by r_c - r_u, up to `scale`.)
      ASSERT_NEAR(r7[i], rc[i] + 7 * (rc[i] - ru[i]), 1e-4 * (1 + scale)) << "stage " << stage << " value " << i;
    }
  }
}

// A copy of the micro prior whose prior.json has `z_s_order` replaced by `line` ("" drops it).
std::string PriorWithOrder(const test_support::ScratchDir& dir, const std::string& line) {
  for (const char* f : {"stage1.pt", "stage2.pt"}) fs::copy(fs::path(MicroPrior()) / f, dir / f);
  std::string json = ReadFile((fs::path(MicroPrior()) / "prior.json").string()).value();
  const std::string key = "\"z_s_order\": \"noise_then_upsample\"";
  const size_t at = json.find(key);
  EXPECT_NE(at, std::string::npos) << "the trainer writes its order";
  json.replace(at, key.size(), line.empty() ? "\"unrelated\": 0" : line);
  dir.Write("prior.json", json);
  return dir.path();
}

// prior.json says how stage 2 was given z_s; without the key the trained order, bit for bit.
TEST(TinyBackend, ZsOrderComesFromPriorJson) {
  RegisterTinyBackend();
  EXPECT_EQ(ReadTinyPriorConfig(MicroPrior()).value().z_s_order, "noise_then_upsample");
  const ScoreRequest request = Request(2, 2);
  auto score = [&](const std::string& folder) {
    auto stage = CreateStage(TinyConfig(2, folder));
    EXPECT_TRUE(stage.ok()) << stage.status();
    return stage.ok() ? (*stage)->Score(request).value().data : std::vector<float>();
  };
  const std::vector<float> trained = score(MicroPrior());
  test_support::ScratchDir absent, if_order, bad;
  EXPECT_EQ(score(PriorWithOrder(absent, "")), trained);
  const std::vector<float> upsampled = score(PriorWithOrder(if_order, "\"z_s_order\": \"upsample_then_noise\""));
  ASSERT_EQ(upsampled.size(), trained.size());
  EXPECT_NE(upsampled, trained);
  EXPECT_THAT(CreateStage(TinyConfig(2, if_order.path())).value()->info().model_id,
              HasSubstr("z_s_order=upsample_then_noise"));
  EXPECT_THAT(std::string(CreateStage(TinyConfig(2, PriorWithOrder(bad, "\"z_s_order\": \"sideways\""))).status().message()),
              HasSubstr("prior.json: z_s_order must be"));
  // The sampler follows it too.
  PriorSampleOptions o;
  o.steps = 2;
  EXPECT_TRUE(SampleTinyPrior(if_order.path(), "a 3d render of a gray creature with yellow tail", 1, o).ok());
}

TEST(TinyBackend, DeviceAndDtypeParams) {
  RegisterTinyBackend();
  StageConfig cpu = TinyConfig(1, MicroPrior());
  cpu.params = {{"weights", MicroPrior()}, {"device", "cpu"}, {"dtype", "fp32"}};
  auto stage = CreateStage(cpu);
  ASSERT_TRUE(stage.ok()) << stage.status();
  EXPECT_THAT((*stage)->info().model_id, HasSubstr("device=cpu dtype=fp32"));
  if (!LibTorchHasCuda()) {  // Debian's LibTorch
    StageConfig gpu = TinyConfig(2, MicroPrior());
    gpu.params["device"] = "cuda:0";
    const absl::Status refused = CreateStage(gpu).status();
    EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition) << refused;
    EXPECT_THAT(std::string(refused.message()), HasSubstr("LibTorch built without CUDA"));
    EXPECT_THAT(std::string(refused.message()), HasSubstr("docker build --target runtime-cuda"));
  }
  StageConfig half = TinyConfig(1, MicroPrior());
  half.params["dtype"] = "fp16";
  EXPECT_THAT(std::string(CreateStage(half).status().message()), HasSubstr("params.dtype=fp16 needs device=cuda:N"));
  StageConfig odd = TinyConfig(1, MicroPrior());
  odd.params["device"] = "tpu";
  EXPECT_THAT(std::string(CreateStage(odd).status().message()), HasSubstr("expected cpu or cuda:N"));
}

TEST(TinySampler, GivesBothStagesInRangeAndRepeatsWithTheSeed) {
  PriorSampleOptions o;
  o.steps = 3;
  o.seed = 5;
  const auto a = SampleTinyPrior(MicroPrior(), "a 3d render of a gray creature with yellow tail", 2, o).value();
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[0].height, 16);
  EXPECT_EQ(a[1].height, 64);
  EXPECT_EQ(a[1].batch, 2);
  for (const ImageBatch& b : a)
    for (float v : b.data) ASSERT_TRUE(v >= 0 && v <= 1);
  EXPECT_EQ(SampleTinyPrior(MicroPrior(), "a 3d render of a gray creature with yellow tail", 2, o).value()[1].data,
            a[1].data);
  o.steps = 0;
  EXPECT_FALSE(SampleTinyPrior(MicroPrior(), "x", 2, o).ok());
}

}  // namespace
}  // namespace pb
