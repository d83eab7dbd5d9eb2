// The edit loop's wiring, checked against something other than itself: a recording stage keeps
// every request, a recording renderer returns known images and keeps every gradient, and
// gradient probes on a real EditModel show which field a branch's gradient reaches.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <set>
#include <thread>

#include "common/rng.h"
#include "coordinator/edit_loop.h"
#include "renderer/mesh.h"

namespace pb {
namespace {

constexpr int kViews = 2, kSteps = 4;
constexpr int kRes[2] = {8, 16};
constexpr float kResidual[2] = {0.5f, -0.25f};  // what each stage answers, everywhere

struct Recorded {
  int step;
  ScoreRequest request;
};

// Stage `stage` of the test's cascade (kRes).
StageInfo TestStageInfo(int stage, const char* model_id) {
  StageInfo info;
  info.stage = stage;
  info.resolution = kRes[stage - 1];
  info.lower_resolution = stage > 1 ? kRes[stage - 2] : 0;
  info.schedule = CosineSchedule();
  info.model_id = model_id;
  return info;
}

// A stage that keeps every request and answers a constant residual.
class RecordingStage : public CascadeStage {
 public:
  RecordingStage(int stage, std::mutex* mu, std::vector<Recorded>* log, const int* step)
      : info_(TestStageInfo(stage, "recording")), mu_(mu), log_(log), step_(step) {}
  const StageInfo& info() const override { return info_; }
  absl::StatusOr<ImageBatch> Score(const ScoreRequest& r) override {
    std::lock_guard<std::mutex> lock(*mu_);
    log_->push_back({*step_, r});
    return ImageBatch(r.images.batch, 3, info_.resolution, info_.resolution, kResidual[info_.stage - 1]);
  }

 private:
  StageInfo info_;
  std::mutex* mu_;
  std::vector<Recorded>* log_;
  const int* step_;
};

// The value every pixel of (step, branch, stage, view) has in the recording renderer's images.
float PixelValue(int step, int branch, int stage, int view) {
  return 0.05f + 0.01f * step + 0.2f * branch + 0.07f * stage + 0.03f * view;
}

// A renderer whose renders are known and that keeps every gradient it is given.
class RecordingRenderer : public EditRenderer {
 public:
  std::vector<BranchImages> gradients;
  std::vector<ApplyOptions> options;

  absl::StatusOr<BranchImages> Render(const std::vector<Camera>& cameras) override {
    BranchImages out;
    for (int br = 0; br < kNumBranches; ++br)
      for (int s = 0; s < 2; ++s) {
        ImageBatch b(int(cameras.size()), 3, kRes[s], kRes[s]);
        for (int v = 0; v < b.batch; ++v) std::fill_n(b.image(v), b.image_size(), PixelValue(step_, br, s, v));
        out.images[br].push_back(std::move(b));
      }
    return out;
  }
  absl::StatusOr<ApplyStats> Apply(const BranchImages& g, const ApplyOptions& o) override {
    gradients.push_back(g);
    options.push_back(o);
    ApplyStats stats;
    stats.step = ++step_;
    return stats;
  }
  absl::StatusOr<std::string> SaveCheckpoint() override { return std::string(); }
  absl::Status LoadCheckpoint(const std::string&) override { return absl::OkStatus(); }
  absl::Status Export(const std::string&, int, const ExportOptions&) override { return absl::OkStatus(); }
  int step() const override { return step_; }
  RendererFacts facts() const override { return {}; }

 private:
  int step_ = 0;
};

struct Harness {
  std::mutex mu;
  std::vector<Recorded> log;
  int step = 0;
  RecordingRenderer* renderer = nullptr;
  std::unique_ptr<EditLoop> loop;

  explicit Harness(const EditConfig& config) {
    std::vector<std::unique_ptr<CascadeStage>> stages;
    for (int s = 1; s <= 2; ++s) stages.push_back(std::make_unique<RecordingStage>(s, &mu, &log, &step));
    auto r = std::make_unique<RecordingRenderer>();
    renderer = r.get();
    loop = EditLoop::Create(config, std::move(stages), std::move(r)).value();
  }
  void Run() {
    for (step = 0; step < kSteps; ++step) ASSERT_TRUE(loop->Step().ok());
  }
};

// The edit of `config` against the recording stages and renderer, run to its end.
std::unique_ptr<Harness> Ran(const EditConfig& config) {
  auto h = std::make_unique<Harness>(config);
  h->Run();
  return h;
}

EditConfig WiringConfig() {
  EditConfig c;
  c.stage_resolutions = {kRes[0], kRes[1]};
  c.views = kViews;
  c.steps = kSteps;
  c.seed = 17;
  c.prompt.object = "creature";
  c.prompt.edit = "tail";
  c.prompt.style = "blue";
  c.lambdas = {{1.0, 1.0}, {0.0, 0.8}};  // lambda_2(k) = 0.8 k / 4: 0 at step 0
  c.distillation.t_min = 100, c.distillation.t_max = 300;
  c.distillation.s_min = 500, c.distillation.s_max = 600;
  return c;
}

// The branch a prompt belongs to, written out rather than built by the code under test.
int BranchOf(const std::string& prompt) {
  if (prompt == "a 3d render of a gray creature with yellow tail") return kLocalizationBranch;
  if (prompt == "a 3d render of a gray creature with blue tail") return kTextureBranch;
  if (prompt == "a 3d render of a creature with yellow tail") return kBackgroundBranch;
  ADD_FAILURE() << "a prompt of no branch: " << prompt;
  return -1;
}

bool AllEqual(const ImageBatch& b, int view, float value) {
  const float* p = b.image(view);
  return std::all_of(p, p + b.image_size(), [&](float x) { return x == value; });
}

TEST(EditLoopWiring, EachStageAndBranchGetsItsImagesTimestepsPromptAndNoise) {
  const auto h = Ran(WiringConfig());
  std::set<std::pair<int, int>> stage_branch_steps[3];
  std::set<uint64_t> seeds;
  for (const Recorded& rec : h->log) {
    const ScoreRequest& r = rec.request;
    const int br = BranchOf(r.prompt), s = r.stage;
    stage_branch_steps[s].insert({rec.step, br});
    ASSERT_EQ(r.images.batch, kViews);
    ASSERT_EQ(r.images.height, kRes[s - 1]);
    for (int v = 0; v < kViews; ++v) {
      EXPECT_TRUE(AllEqual(r.images, v, PixelValue(rec.step, br, s - 1, v))) << "stage " << s << " branch " << br;
      EXPECT_GE(r.t[v], 100);
      EXPECT_LE(r.t[v], 300);
      EXPECT_TRUE(seeds.insert(r.noise_seeds[v]).second) << "a noise seed used twice";
      if (s == 1) continue;
      ASSERT_EQ(r.lower_images.height, kRes[0]);
      EXPECT_TRUE(AllEqual(r.lower_images, v, PixelValue(rec.step, br, 0, v))) << "stage 2's lower image";
      EXPECT_GE(r.s[v], 500);
      EXPECT_LE(r.s[v], 600);
    }
    if (s == 1) {
      EXPECT_TRUE(r.s.empty() && r.lower_images.batch == 0);
    }
    // The documented draw of (seed, step, stage, branch).
    const TimestepDraw d = DrawTimesteps(WiringConfig().distillation, 17, rec.step, s, br, kViews);
    EXPECT_EQ(r.t, d.t);
    EXPECT_EQ(r.noise_seeds, d.noise_seeds);
    if (s == 2) {
      EXPECT_EQ(r.s, d.s);
    }
  }
  // Stage 1 every step, every branch; stage 2 from step 1 on (lambda_2(0) = 0).
  EXPECT_EQ(stage_branch_steps[1].size(), size_t(kSteps * kNumBranches));
  EXPECT_EQ(stage_branch_steps[2].size(), size_t((kSteps - 1) * kNumBranches));
  for (const auto& [step, br] : stage_branch_steps[2]) EXPECT_GE(step, 1);
  // Different steps, stages and branches draw different timesteps.
  std::set<std::vector<int>> draws;
  for (const Recorded& rec : h->log) draws.insert(rec.request.t);
  EXPECT_GT(draws.size(), h->log.size() / 2);
}

TEST(EditLoopWiring, GradientIsLambdaTimesWeightTimesResidual) {
  const auto h = Ran(WiringConfig());
  ASSERT_EQ(h->renderer->gradients.size(), size_t(kSteps));
  const NoiseSchedule schedule = CosineSchedule();
  for (const Recorded& rec : h->log) {
    const ScoreRequest& r = rec.request;
    const int br = BranchOf(r.prompt), s = r.stage;
    // lambda_i(k): 1 for stage 1; 0.8 k / steps for stage 2 (the ramp).
    const double lambda = s == 1 ? 1.0 : 0.8 * rec.step / kSteps;
    const ImageBatch& g = h->renderer->gradients[rec.step].images[br][s - 1];
    ASSERT_EQ(g.batch, kViews);
    for (int v = 0; v < kViews; ++v) {
      // d loss / d image = 2 (x = 2 img - 1) * lambda * w(t) * residual / B, w(t) = 1 - abar_t.
      const double abar = schedule.alphas_cumprod[r.t[v]];
      const float expected = float(2 * lambda * (1 - abar) * kResidual[s - 1] / kViews);
      for (size_t i = 0; i < g.image_size(); ++i) ASSERT_NEAR(g.image(v)[i], expected, 1e-6 * std::fabs(expected));
    }
  }
  // No stage-2 gradient where lambda_2 is 0.
  for (int br = 0; br < kNumBranches; ++br) EXPECT_EQ(h->renderer->gradients[0].images[br][1].batch, 0);
}

TEST(EditLoopWiring, BranchWeightsScaleEachStagesLambdaAndZeroSkipsTheRequest) {
  EditConfig c = WiringConfig();
  c.branch_weights = {{1.0, 2.0, 1.0}, {0.0, 3.0, 0.0}};  // stage 2 on the texture branch only
  const auto h = Ran(c);
  const NoiseSchedule schedule = CosineSchedule();
  int stage2 = 0;
  for (const Recorded& rec : h->log) {
    const ScoreRequest& r = rec.request;
    const int br = BranchOf(r.prompt), s = r.stage;
    if (s == 2) {
      ++stage2;
      EXPECT_EQ(br, kTextureBranch) << "stage 2 asked for a branch of weight 0";
    }
    const double weight = s == 1 ? (br == kTextureBranch ? 2.0 : 1.0) : 3.0;
    const double lambda = (s == 1 ? 1.0 : 0.8 * rec.step / kSteps) * weight;
    const ImageBatch& g = h->renderer->gradients[rec.step].images[br][s - 1];
    ASSERT_EQ(g.batch, kViews);
    for (int v = 0; v < kViews; ++v) {
      const double abar = schedule.alphas_cumprod[r.t[v]];
      EXPECT_NEAR(g.image(v)[0], 2 * lambda * (1 - abar) * kResidual[s - 1] / kViews, 1e-6);
    }
  }
  EXPECT_EQ(stage2, kSteps - 1);
  EXPECT_EQ(h->renderer->gradients[2].images[kLocalizationBranch][1].batch, 0);
}

TEST(EditLoopWiring, AnnealingLowersTheUpperTimestepFromItsStepOn) {
  EditConfig c = WiringConfig();
  c.distillation.t_min = 20, c.distillation.t_max = 980;
  c.distillation.anneal_after = 0.5;  // steps 2 and 3 of 4
  c.distillation.anneal_t_max = 200;
  const auto h = Ran(c);
  int above_before = 0;
  for (const Recorded& rec : h->log)
    for (int t : rec.request.t) {
      if (rec.step >= 2) {
        EXPECT_LE(t, 200) << "step " << rec.step;
      } else {
        above_before += t > 200;
      }
    }
  EXPECT_GT(above_before, 0) << "the full range before annealing";
}

TEST(EditLoopWiring, StageTwoAloneGivesNoGradientToItsLowResolutionImage) {
  EditConfig c = WiringConfig();
  c.stages = StageSelection::kStage2Only;
  const auto h = Ran(c);
  for (const Recorded& rec : h->log) {
    EXPECT_EQ(rec.request.stage, 2);
    EXPECT_EQ(rec.request.lower_images.batch, kViews) << "stage 2 is conditioned on the lower image";
  }
  EXPECT_FALSE(h->log.empty());
  // ... but the lower image is data: no gradient lands on the stage-1 image of any branch.
  for (const BranchImages& g : h->renderer->gradients)
    for (int br = 0; br < kNumBranches; ++br) EXPECT_EQ(g.images[br][0].batch, 0) << "branch " << br;
}

TEST(EditLoopWiring, InSeriesScoresLocalizationThenTextureAndNoBackgroundDropsItsBranch) {
  EditConfig c = WiringConfig();
  c.composition = Composition::kInSeries;
  const auto h = Ran(c);
  for (const Recorded& rec : h->log) {
    const int br = BranchOf(rec.request.prompt);
    EXPECT_EQ(br == kTextureBranch, rec.step >= kSteps / 2) << "step " << rec.step << " branch " << br;
  }
  for (int k = 0; k < kSteps; ++k) {
    const ApplyOptions& o = h->renderer->options[k];
    EXPECT_EQ(o.update_texture, k >= kSteps / 2);
    EXPECT_EQ(o.update_localization, k < kSteps / 2);
    EXPECT_EQ(o.update_background, k < kSteps / 2);
  }
  c = WiringConfig();
  c.model.background_branch = false;
  const auto no_background = Ran(c);
  for (const Recorded& rec : no_background->log) EXPECT_NE(BranchOf(rec.request.prompt), kBackgroundBranch);
}

// Gradient probes on a real model: where does a gradient on one branch's render go?
class GradientProbe : public ::testing::Test {
 protected:
  void SetUp() override {
    ModelConfig mc;
    for (FieldConfig* f : {&mc.localization, &mc.texture, &mc.background}) {
      f->width = 8;
      f->fourier_features = 4;
      f->depth = 1;
      f->sigma = 2;
    }
    mc.stage_resolutions = {8, 16};
    mc.threads = 1;
    Mesh mesh = LoadMesh("builtin:creature?seed=2").value();
    model_ = EditModel::Create(std::move(mesh), mc).value();
    cameras_ = SampleCameras(CameraSampling{}, 3, 2);
    // The layout of FlatParameters: per field, per layer, weight then bias (LayerNorms too).
    auto count = [](const FieldConfig& f, int out) {
      int64_t n = 0, in = 3 + 2 * f.fourier_features;
      for (int i = 0; i <= f.depth; ++i, in = f.width) n += in * f.width + f.width + 2 * f.width;
      return n + in * out + out;
    };
    loc_ = count(mc.localization, 2), tex_ = count(mc.texture, 3), bg_ = count(mc.background, 3);
    ASSERT_EQ(loc_ + tex_ + bg_, model_->num_parameters());
    width_ = mc.localization.width;
  }

  // The localization made constant: its last layer's weights 0, biases (logit, 0), so p = sigmoid(logit).
  void SetConstantLocalization(float logit) {
    std::vector<float> params = model_->FlatParameters();
    const int64_t last = loc_ - (2 * width_ + 2);
    std::fill(params.begin() + last, params.begin() + loc_, 0.f);
    params[loc_ - 2] = logit;
    ASSERT_TRUE(model_->SetFlatParameters(params).ok());
  }

  // d loss / d params for a fixed random gradient on `branch`'s top-stage render only.
  std::vector<float> Probe(int branch) {
    const BranchImages render = model_->Render(cameras_).value();
    BranchImages g;
    for (int br = 0; br < kNumBranches; ++br) g.images[br].resize(render.images[br].size());
    ImageBatch probe = render.images[branch][1];
    Rng rng(5);
    for (float& x : probe.data) x = float(rng.Uniform(-1, 1));
    g.images[branch][1] = probe;
    return model_->Backward(g).value();
  }

  static double Norm(const std::vector<float>& v, int64_t from, int64_t to) {
    double s = 0;
    for (int64_t i = from; i < to; ++i) s += double(v[i]) * v[i];
    return std::sqrt(s);
  }

  std::unique_ptr<EditModel> model_;
  std::vector<Camera> cameras_;
  int64_t loc_ = 0, tex_ = 0, bg_ = 0;
  int width_ = 0;
};

TEST_F(GradientProbe, TextureBranchReachesTheTextureFieldOnlyThroughTheMask) {
  SetConstantLocalization(30.f);  // p = 1
  const std::vector<float> full = Probe(kTextureBranch);
  const double tex_norm = Norm(full, loc_, loc_ + tex_);
  EXPECT_GT(tex_norm, 1e-4);
  EXPECT_EQ(Norm(full, loc_ + tex_, loc_ + tex_ + bg_), 0) << "the background field is not in the texture branch";
  SetConstantLocalization(std::log(0.25f / 0.75f));  // p = 0.25: the texture field's gradient is 0.25 times as large
  const std::vector<float> quarter = Probe(kTextureBranch);
  for (int64_t i = loc_; i < loc_ + tex_; ++i) ASSERT_NEAR(quarter[i], 0.25f * full[i], 1e-5 * tex_norm + 1e-7);
  EXPECT_GT(Norm(quarter, 0, loc_), 0) << "simultaneous: the texture branch also trains the localization";
  SetConstantLocalization(-30.f);  // p = 0: nothing reaches the texture field
  EXPECT_LT(Norm(Probe(kTextureBranch), loc_, loc_ + tex_), 1e-9 * tex_norm);
}

TEST_F(GradientProbe, LocalizationAndBackgroundBranchesNeverReachTheTextureField) {
  SetConstantLocalization(0.3f);
  for (int br : {kLocalizationBranch, kBackgroundBranch}) {
    const std::vector<float> g = Probe(br);
    EXPECT_EQ(Norm(g, loc_, loc_ + tex_), 0) << BranchName(br);
    EXPECT_GT(Norm(g, 0, loc_), 0) << BranchName(br);
  }
  EXPECT_EQ(Norm(Probe(kLocalizationBranch), loc_ + tex_, loc_ + tex_ + bg_), 0);
  EXPECT_GT(Norm(Probe(kBackgroundBranch), loc_ + tex_, loc_ + tex_ + bg_), 0);
}

// Where a step's stages run: in-process ones one after another on the loop's thread, those that
// wait on a service side by side.
class PlacedStage : public CascadeStage {
 public:
  struct Shared {
    std::mutex mu;
    std::condition_variable cv;
    int in_flight = 0, most_in_flight = 0;
    std::set<std::thread::id> threads;
  };
  PlacedStage(int stage, bool computes_here, Shared* shared)
      : info_(TestStageInfo(stage, "placed")), computes_here_(computes_here), shared_(shared) {}
  const StageInfo& info() const override { return info_; }
  bool ComputesHere() const override { return computes_here_; }
  absl::StatusOr<ImageBatch> Score(const ScoreRequest& r) override {
    return ImageBatch(r.images.batch, 3, info_.resolution, info_.resolution, 0.f);
  }
  std::vector<absl::StatusOr<ImageBatch>> ScoreMany(const std::vector<const ScoreRequest*>& requests) override {
    std::unique_lock<std::mutex> lock(shared_->mu);
    shared_->threads.insert(std::this_thread::get_id());
    shared_->most_in_flight = std::max(shared_->most_in_flight, ++shared_->in_flight);
    shared_->cv.notify_all();
    // A stage that waits gives the other time to arrive: with both in flight, both go on.
    if (!computes_here_)
      shared_->cv.wait_for(lock, std::chrono::seconds(5), [&] { return shared_->in_flight == 2; });
    --shared_->in_flight;
    lock.unlock();
    return CascadeStage::ScoreMany(requests);
  }

 private:
  StageInfo info_;
  bool computes_here_;
  Shared* shared_;
};

TEST(EditLoopWiring, InProcessStagesTakeTurnsAndServedStagesOverlap) {
  for (bool computes_here : {true, false}) {
    PlacedStage::Shared shared;
    std::vector<std::unique_ptr<CascadeStage>> stages;
    for (int s = 1; s <= 2; ++s) stages.push_back(std::make_unique<PlacedStage>(s, computes_here, &shared));
    EditConfig config = WiringConfig();
    config.lambdas = {{1.0, 1.0}, {0.5, 0.5}};  // both stages every step
    auto loop = EditLoop::Create(config, std::move(stages), std::make_unique<RecordingRenderer>()).value();
    for (int k = 0; k < kSteps; ++k) ASSERT_TRUE(loop->Step().ok());
    if (computes_here) {
      EXPECT_EQ(shared.most_in_flight, 1) << "two in-process stages would split the cores";
      EXPECT_EQ(shared.threads, std::set<std::thread::id>{std::this_thread::get_id()});
    } else {
      EXPECT_EQ(shared.most_in_flight, 2) << "served stages wait side by side";
    }
  }
}

}  // namespace
}  // namespace pb
