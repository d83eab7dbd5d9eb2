// The oracle prior of bench-edits: its residual is the exact point-mass denoiser's, towards the
// ground truth of the request's branch, from the request's camera.
#include "prior/oracle_stage.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "prior/prior_dataset.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

constexpr uint64_t kSeed = 2000003;

struct Fixture {
  std::shared_ptr<OracleTask> task = std::make_shared<OracleTask>();
  std::shared_ptr<CameraLog> cameras = std::make_shared<CameraLog>();
  std::vector<Camera> views = SampleCameras(CameraSampling{}, 7, 2);

  Fixture() {
    task->mesh = NormalizedCreature(kSeed).value();
    task->mesh_seed = kSeed;
    task->part = "tail";
    task->style = "red striped";
    PromptSpec spec;
    spec.edit = "tail";
    spec.style = "red striped";
    task->prompts = BuildPrompts(spec).value();
    task->render_resolution = 32;
    cameras->Set(views);
  }

  std::unique_ptr<CascadeStage> Stage(int stage, int resolution, int phases = 1) {
    StageConfig sc;
    sc.stage = stage;
    sc.resolution = resolution;
    sc.lower_resolution = stage > 1 ? 8 : 0;
    if (phases > 1) sc.params[kOraclePhasesParam] = std::to_string(phases);
    return CreateOracleStage(sc, task, cameras).value();
  }

  // The look of `spec` from every view, box-averaged from render_resolution to `resolution`.
  ImageBatch Truth(Look look, int resolution, float phase = 0) const {
    PaintSpec spec{look, "tail", "red", Pattern::kStriped, Vec3{phase, 0, 0}};
    const int f = task->render_resolution / resolution;
    ImageBatch out(int(views.size()), 3, resolution, resolution);
    for (size_t b = 0; b < views.size(); ++b) {
      const Image full = RenderPainted(task->mesh, kSeed, views[b], spec, task->render_resolution).value();
      for (int c = 0; c < 3; ++c)
        for (int y = 0; y < resolution; ++y)
          for (int x = 0; x < resolution; ++x) {
            double sum = 0;
            for (int k = 0; k < f * f; ++k) sum += full.at(x * f + k % f, y * f + k / f, c);
            out.image(int(b))[(c * resolution + y) * resolution + x] = float(sum / (f * f));
          }
    }
    return out;
  }

  ScoreRequest Request(const ImageBatch& images, const std::string& prompt, int t, int stage = 1) const {
    ScoreRequest r;
    r.stage = stage;
    r.images = images;
    r.prompt = prompt;
    r.t.assign(images.batch, t);
    r.noise_seeds = {11, 12};
    if (stage > 1) {
      r.lower_images = ImageBatch(images.batch, 3, 8, 8, 0.5f);
      r.s.assign(images.batch, 100);
    }
    return r;
  }
};

double MaxAbs(const ImageBatch& b) {
  double m = 0;
  for (float v : b.data) m = std::max(m, double(std::fabs(v)));
  return m;
}

TEST(OracleStage, TheTruthOfEachBranchHasNoResidual) {
  Fixture fx;
  auto stage1 = fx.Stage(1, 8);
  auto stage2 = fx.Stage(2, 32);
  const std::pair<Look, std::string> branches[] = {{Look::kTexture, fx.task->prompts.texture},
                                                   {Look::kLocalization, fx.task->prompts.localization},
                                                   {Look::kBackground, fx.task->prompts.background}};
  for (const auto& [look, prompt] : branches) {
    EXPECT_LT(MaxAbs(stage1->Score(fx.Request(fx.Truth(look, 8), prompt, 500)).value()), 1e-4) << prompt;
    EXPECT_LT(MaxAbs(stage2->Score(fx.Request(fx.Truth(look, 32), prompt, 500, 2)).value()), 1e-4) << prompt;
  }
  // Another branch's truth is not this branch's.
  EXPECT_GT(MaxAbs(stage2->Score(fx.Request(fx.Truth(Look::kTexture, 32), fx.task->prompts.localization, 500, 2))
                       .value()),
            0.1);
}

TEST(OracleStage, ResidualIsThePointMassDenoisersError) {
  // eps_pred - eps = sqrt(abar / (1 - abar)) (x - x0*), whatever the noise; x = 2 image - 1.
  Fixture fx;
  auto stage = fx.Stage(1, 16);
  const ImageBatch truth = fx.Truth(Look::kTexture, 16);
  const ImageBatch gray(2, 3, 16, 16, 0.6f);
  const NoiseSchedule schedule = CosineSchedule();
  for (int t : {50, 500, 950}) {
    const ImageBatch r = stage->Score(fx.Request(gray, fx.task->prompts.texture, t)).value();
    const double k = schedule.SqrtAlpha(t) / schedule.SqrtSigma(t);
    double worst = 0;
    for (size_t i = 0; i < r.data.size(); ++i)
      worst = std::max(worst, std::fabs(r.data[i] - k * 2 * (gray.data[i] - truth.data[i])));
    EXPECT_LT(worst, 2e-4 * std::max(1.0, k)) << "t = " << t;
  }
}

// phases K: the posterior mean of the mixture of the K stripe shifts k/K, checked against the
// mixture computed here from the same noise.
TEST(OracleStage, PhasesIsTheMixtureOfShiftedTruthsPosteriorMean) {
  Fixture fx;
  constexpr int K = 4, R = 32;
  auto stage = fx.Stage(2, R, K);
  EXPECT_THAT(stage->info().model_id, HasSubstr("phases=4"));
  std::vector<ImageBatch> shifted;
  for (int k = 0; k < K; ++k) shifted.push_back(fx.Truth(Look::kTexture, R, float(k) / K));
  const NoiseSchedule schedule = CosineSchedule();
  const size_t n = 3 * R * R;
  const ImageBatch gray(2, 3, R, R, 0.6f);
  for (int t : {50, 400, 900}) {
    const ScoreRequest request = fx.Request(gray, fx.task->prompts.texture, t, 2);
    const ImageBatch r = stage->Score(request).value();
    const double a = schedule.SqrtAlpha(t), s = schedule.SqrtSigma(t);
    for (int b = 0; b < 2; ++b) {
      std::vector<float> x(n), eps(n), z(n);
      NoiseView(schedule, request.images.image(b), t, request.noise_seeds[b], kNoiseT, n, x.data(), eps.data(), z.data());
      std::vector<double> w(K);
      for (int k = 0; k < K; ++k)
        for (size_t i = 0; i < n; ++i) {
          const double d = z[i] - a * (2.0 * shifted[k].image(b)[i] - 1);
          w[k] -= d * d / (2 * s * s);
        }
      const double top = *std::max_element(w.begin(), w.end());
      double sum = 0;
      for (double& v : w) sum += (v = std::exp(v - top));
      double worst = 0;
      for (size_t i = 0; i < n; ++i) {
        double mean = 0;
        for (int k = 0; k < K; ++k) mean += w[k] / sum * (2.0 * shifted[k].image(b)[i] - 1);
        worst = std::max(worst, std::fabs(r.image(b)[i] - ((z[i] - a * mean) / s - eps[i])));
      }
      EXPECT_LT(worst, 1e-3 * std::max(1.0, a / s)) << "t = " << t << " view " << b;
    }
  }
  // Each shift is the data, so each is denoised to itself at low noise; the localization look
  // shows no pattern and stays the point mass.
  for (int k = 0; k < K; ++k)
    EXPECT_LT(MaxAbs(stage->Score(fx.Request(shifted[k], fx.task->prompts.texture, 20, 2)).value()), 1e-2) << k;
  EXPECT_LT(MaxAbs(stage->Score(fx.Request(fx.Truth(Look::kLocalization, R), fx.task->prompts.localization, 500, 2))
                       .value()),
            1e-4);
  // Between two shifts, neither: the point-mass oracle pulls shift 2/4 back to phase 0.
  EXPECT_GT(MaxAbs(fx.Stage(2, R)->Score(fx.Request(shifted[2], fx.task->prompts.texture, 20, 2)).value()), 0.5);
}

TEST(OracleStage, FollowsTheRecordedCameras) {
  Fixture fx;
  auto stage = fx.Stage(1, 16);
  const ImageBatch truth = fx.Truth(Look::kLocalization, 16);
  fx.cameras->Set(SampleCameras(CameraSampling{}, 99, 2));
  EXPECT_GT(MaxAbs(stage->Score(fx.Request(truth, fx.task->prompts.localization, 500)).value()), 0.1)
      << "other cameras, another truth";
  fx.cameras->Set({fx.views[0]});
  EXPECT_THAT(std::string(stage->Score(fx.Request(truth, fx.task->prompts.localization, 500)).status().message()),
              HasSubstr("2 views but the last render had 1 cameras"));
}

TEST(OracleStage, RefusesWhatItCannotKnow) {
  Fixture fx;
  auto stage = fx.Stage(1, 16);
  EXPECT_THAT(std::string(stage->Score(fx.Request(fx.Truth(Look::kTexture, 16), "a cow with a hat", 500)).status().message()),
              HasSubstr("prompt \"a cow with a hat\" is none of the task's"));
  StageConfig sc;
  sc.resolution = 12;
  EXPECT_THAT(std::string(CreateOracleStage(sc, fx.task, fx.cameras).status().message()),
              HasSubstr("does not divide the render resolution 32"));
  sc.resolution = 16;
  sc.params["guidance_scale"] = "7";
  EXPECT_THAT(std::string(CreateOracleStage(sc, fx.task, fx.cameras).status().message()), HasSubstr("only 'phases'"));
  sc.params = {{"phases", "0"}};
  EXPECT_THAT(std::string(CreateOracleStage(sc, fx.task, fx.cameras).status().message()), HasSubstr("[1, 64]"));
}

}  // namespace
}  // namespace pb
