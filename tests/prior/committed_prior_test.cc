// The committed weights (scorer/models/tiny) are a trained prior: they denoise held-out renders,
// listen to the caption and to the low-resolution image, sample what the caption says, and
// score the same over gRPC as in-process.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "prior/edit_benchmark.h"
#include "prior/prior_dataset.h"
#include "prior/prior_sampler.h"
#include "scorer/cascade_stage.h"
#include "scorer/scorer_client.h"
#include "scorer/scorer_server.h"
#include "scorer/tiny_prior.h"
#include "scorer/tiny_stage.h"
#include "tests/prior/committed_prior_util.h"

namespace pb {
namespace {

using ::testing::Contains;
using ::testing::HasSubstr;

StageConfig Committed(int stage, double guidance) { return CommittedStage(stage, guidance); }

// CHW batch of one image from an HWC render, area-downsampled by `factor`.
void AppendView(const Image& hwc, int factor, ImageBatch& batch) {
  const int r = hwc.width / factor;
  const size_t base = batch.data.size();
  batch.data.resize(base + size_t(3) * r * r);
  for (int c = 0; c < 3; ++c)
    for (int y = 0; y < r; ++y)
      for (int x = 0; x < r; ++x) {
        float s = 0;
        for (int dy = 0; dy < factor; ++dy)
          for (int dx = 0; dx < factor; ++dx) s += hwc.at(x * factor + dx, y * factor + dy, c);
        batch.data[base + (size_t(c) * r + y) * r + x] = s / float(factor * factor);
      }
  batch.batch += 1;
  batch.channels = 3;
  batch.height = batch.width = r;
}

struct Views {
  ImageBatch high, low;
  std::string prompt;
};

// Eight held-out views (unseen creatures) of one caption.
Views HeldOutViews(const PaintSpec& spec) {
  Views v;
  v.prompt = Caption(spec);
  for (int i = 0; i < 8; ++i) {
    const uint64_t seed = kHeldOutMeshSeedBase + 100 + i;
    const Mesh mesh = NormalizedCreature(seed).value();
    const Camera cam = SampleCameras(CameraSampling{}, 900 + i, 1)[0];
    const Image img = RenderPainted(mesh, seed, cam, spec, 64).value();
    AppendView(img, 1, v.high);
    AppendView(img, 4, v.low);
  }
  return v;
}

ScoreRequest At(int stage, const Views& v, int t, const std::string& prompt, const ImageBatch* lower = nullptr) {
  ScoreRequest r;
  r.stage = stage;
  r.images = stage == 1 ? v.low : v.high;
  if (stage > 1) r.lower_images = lower ? *lower : v.low;
  for (int b = 0; b < r.images.batch; ++b) {
    r.t.push_back(t);
    if (stage > 1) r.s.push_back(50);
    r.noise_seeds.push_back(4000 + b);
  }
  r.prompt = prompt;
  return r;
}

double MeanSquare(const ImageBatch& b) {
  double s = 0;
  for (float v : b.data) s += double(v) * v;
  return s / double(b.data.size());
}

TEST(CommittedPrior, RecordsHowItWasMadeAndHoldsOutTheBenchmarkPrompts) {
  const TinyPriorConfig prior = ReadTinyPriorConfig(DefaultTinyPriorFolder()).value();
  EXPECT_THAT(prior.command, HasSubstr("train-prior"));
  ASSERT_EQ(prior.trained_steps.size(), 2u);
  EXPECT_GE(prior.trained_steps[0], 1000);
  EXPECT_GT(prior.dataset_size, 1000);
  const auto tasks = ParseBenchTasks(DefaultBenchTasksJson(), "default").value();
  for (const BenchTask& t : tasks) EXPECT_THAT(prior.held_out_captions, Contains(TaskTexturePrompt(t)));
}

TEST(CommittedPrior, DenoisesHeldOutRendersAndListensToTheCaption) {
  RegisterTinyBackend();
  // guidance 0: the residual is the conditional prediction's error.
  auto s1 = CreateStage(Committed(1, 0)).value();
  const Views tail = HeldOutViews({Look::kLocalization, "tail", "", Pattern::kSolid});
  const Views body = HeldOutViews({Look::kTexture, "body", "blue", Pattern::kSolid});
  for (int t : {200, 500, 800}) {
    const double right = MeanSquare(s1->Score(At(1, body, t, body.prompt)).value());
    const double wrong =
        MeanSquare(s1->Score(At(1, body, t, "a 3d render of a creature with yellow head")).value());
    EXPECT_LT(right, 0.35) << "t=" << t << ": predicting zero noise scores 1";
    EXPECT_LT(right, wrong) << "t=" << t;
  }
  const double tail_right = MeanSquare(s1->Score(At(1, tail, 600, tail.prompt)).value());
  EXPECT_LT(tail_right, 0.35);
}

TEST(CommittedPrior, SuperResolutionStageUsesTheLowResolutionImage) {
  RegisterTinyBackend();
  auto s2 = CreateStage(Committed(2, 0)).value();
  const Views v = HeldOutViews({Look::kTexture, "body", "blue", Pattern::kStriped});
  // The same views' low-resolution images shifted by one: each high image gets another's.
  ImageBatch shifted = v.low;
  const size_t plane = v.low.image_size();
  for (int b = 0; b < v.low.batch; ++b)
    std::copy_n(v.low.image((b + 1) % v.low.batch), plane, shifted.image(b));
  const double own = MeanSquare(s2->Score(At(2, v, 700, v.prompt)).value());
  const double other = MeanSquare(s2->Score(At(2, v, 700, v.prompt, &shifted)).value());
  EXPECT_LT(own, 0.5);
  EXPECT_LT(own, 0.8 * other);
}

int CountPixels(const ImageBatch& b, bool (*pred)(float, float, float)) {
  int n = 0;
  const size_t plane = size_t(b.width) * b.height;
  for (int i = 0; i < b.batch; ++i) {
    const float* p = b.image(i);
    for (size_t k = 0; k < plane; ++k) n += pred(p[k], p[plane + k], p[2 * plane + k]);
  }
  return n;
}

TEST(CommittedPrior, SamplesShowWhatTheCaptionSays) {
  PriorSampleOptions o;
  o.steps = 20;
  o.seed = 3;
  const auto yellow = SampleTinyPrior(DefaultTinyPriorFolder(), "a 3d render of a gray creature with yellow body", 6, o).value();
  const auto blue = SampleTinyPrior(DefaultTinyPriorFolder(), "a 3d render of a gray creature with blue body", 6, o).value();
  auto is_yellow = +[](float r, float g, float b) { return r > 0.5f && g > 0.55f && b < 0.3f; };
  auto is_blue = +[](float r, float g, float b) { return b > 0.5f && r < 0.35f && b > g + 0.2f; };
  for (int stage : {0, 1}) {
    EXPECT_GT(CountPixels(yellow[stage], is_yellow), 3 * CountPixels(blue[stage], is_yellow) + 10) << stage;
    EXPECT_GT(CountPixels(blue[stage], is_blue), 3 * CountPixels(yellow[stage], is_blue) + 10) << stage;
  }
  // White background around the creature.
  auto is_white = +[](float r, float g, float b) { return r > 0.9f && g > 0.9f && b > 0.9f; };
  EXPECT_GT(CountPixels(yellow[1], is_white), 6 * 64 * 64 / 3);
}

TEST(CommittedPrior, ScoresTheSameOverGrpc) {
  RegisterTinyBackend();
  ScorerServer server([] { return CreateStage(Committed(2, 7.5)); });
  ScorerServerOptions options;
  options.stage = 2;
  const int port = server.Start("127.0.0.1:0", options).value();
  const absl::Status ready = server.WaitUntilReady();
  ASSERT_TRUE(ready.ok()) << ready;
  auto remote = ConnectScorer("127.0.0.1:" + std::to_string(port), ClientOptions{}).value();
  EXPECT_EQ(remote->info().resolution, 64);
  EXPECT_THAT(remote->info().model_id, HasSubstr("tiny:"));
  auto local = CreateStage(Committed(2, 7.5)).value();
  const Views v = HeldOutViews({Look::kBackground, "head", "", Pattern::kSolid});
  const ScoreRequest r = At(2, v, 400, v.prompt);
  EXPECT_EQ(remote->Score(r).value().data, local->Score(r).value().data);
  server.Shutdown();
}

}  // namespace
}  // namespace pb
