#include "scorer/torchscript_stage.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/rng.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scorer/cascade_stage.h"
#include "scorer/torch_placement.h"
#include "tests/support/run_command.h"
#include "tests/torchscript/torchscript_test_util.h"

namespace pb {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using Params = std::map<std::string, std::string>;

// Python and LibTorch run the same kernels on the same inputs (the residuals agree exactly on
// this machine); the slack allows for other kernel choices. Residuals are O(10) with g = 20.
constexpr double kTolerance = 1e-5;
// Batching changes the convolutions' blocking, a rounding difference of ~1e-6 in eps that CFG
// multiplies by 1 + g = 21.
constexpr double kBatchTolerance = 1e-4;

// A copy of a model folder that tests may break; removed with the object.
class ScratchFolder {
 public:
  ScratchFolder(const std::string& from, const std::string& name)
      : path_(fs::path(::testing::TempDir()) / absl::StrCat("torchscript-", name, "-", getpid())) {
    fs::remove_all(path_);
    fs::copy(from, path_);
  }
  ~ScratchFolder() {
    std::error_code error;
    fs::remove_all(path_, error);
  }
  std::string path() const { return path_.string(); }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

  // manifest.json from raw JSON values by key.
  void WriteManifest(const Params& values) const {
    std::vector<std::string> items;
    for (const auto& [key, value] : values)
      items.push_back(absl::StrCat("  \"", key, "\": ", value));
    std::ofstream(file("manifest.json")) << "{\n" << absl::StrJoin(items, ",\n") << "\n}\n";
  }

 private:
  fs::path path_;
};

// The stand-in stage-2 manifest, as raw JSON values (no z_s_order: IF's default).
Params StageTwoManifest() {
  return {{"stage", "2"},
          {"resolution", "256"},
          {"lower_resolution", "64"},
          {"schedule", "\"cosine\""},
          {"num_timesteps", "1000"},
          {"dtype", "\"float32\""},
          {"guidance_scale", "20"},
          {"text_dim", "32"},
          {"max_length", "77"},
          {"model_id", "\"standin-if-ii\""}};
}

// The stand-in stage-1 manifest, as raw JSON values.
Params StageOneManifest() {
  return {{"stage", "1"},
          {"resolution", "64"},
          {"lower_resolution", "0"},
          {"schedule", "\"cosine\""},
          {"num_timesteps", "1000"},
          {"dtype", "\"float32\""},
          {"guidance_scale", "20"},
          {"text_dim", "32"},
          {"max_length", "77"},
          {"model_id", "\"standin-if-i\""}};
}

// Views `views` of `from` with their own timesteps, seeds and prompt.
ScoreRequest SubRequest(const ScoreRequest& from, const std::vector<int>& views, std::vector<int> t,
                        std::vector<uint64_t> seeds, std::string prompt) {
  ScoreRequest request;
  request.stage = from.stage;
  request.prompt = std::move(prompt);
  request.t = std::move(t);
  request.noise_seeds = std::move(seeds);
  const int res = from.images.height;
  request.images = ImageBatch(int(views.size()), 3, res, res);
  for (size_t k = 0; k < views.size(); ++k) {
    std::copy_n(from.images.image(views[k]), from.images.image_size(), request.images.image(k));
  }
  return request;
}

class TorchScriptStageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    RegisterTorchScriptBackend();
    ASSERT_TRUE(Standins().ok()) << Standins().status();
    models_ = *Standins();
  }

  std::unique_ptr<CascadeStage> Make(const StageConfig& config) {
    absl::StatusOr<std::unique_ptr<CascadeStage>> stage = CreateStage(config);
    EXPECT_TRUE(stage.ok()) << stage.status();
    return stage.ok() ? std::move(*stage) : nullptr;
  }

  // The residual data of a request that must succeed.
  std::vector<float> Residual(CascadeStage& stage, const ScoreRequest& request) {
    absl::StatusOr<ImageBatch> residual = stage.Score(request);
    EXPECT_TRUE(residual.ok()) << residual.status();
    return residual.ok() ? residual->data : std::vector<float>();
  }

  void ExpectError(const StageConfig& config, absl::StatusCode code, const std::string& part) {
    absl::StatusOr<std::unique_ptr<CascadeStage>> stage = CreateStage(config);
    EXPECT_EQ(stage.status().code(), code) << stage.status();
    EXPECT_THAT(std::string(stage.status().message()), HasSubstr(part));
  }

  StandinModels models_;
};

TEST_F(TorchScriptStageTest, LoadsStandinFoldersWithTheirManifests) {
  absl::StatusOr<TorchScriptManifest> manifest = ReadTorchScriptManifest(models_.stage2);
  ASSERT_TRUE(manifest.ok()) << manifest.status();
  EXPECT_EQ(manifest->stage, 2);
  EXPECT_EQ(manifest->resolution, 256);
  EXPECT_EQ(manifest->lower_resolution, 64);
  EXPECT_EQ(manifest->schedule, "cosine");
  EXPECT_EQ(manifest->num_timesteps, 1000);
  EXPECT_EQ(manifest->dtype, "float32");
  EXPECT_EQ(manifest->guidance_scale, 20.0);
  EXPECT_EQ(manifest->text_dim, 32);
  EXPECT_EQ(manifest->max_length, 77);
  EXPECT_EQ(manifest->model_id, "standin-if-ii");

  for (int stage_index : {1, 2}) {
    const std::string folder = stage_index == 1 ? models_.stage1 : models_.stage2;
    std::unique_ptr<CascadeStage> stage = Make(TorchScriptConfig(folder, stage_index));
    ASSERT_NE(stage, nullptr);
    const StageInfo& info = stage->info();
    EXPECT_EQ(info.stage, stage_index);
    EXPECT_EQ(info.resolution, stage_index == 1 ? 64 : 256);
    EXPECT_EQ(info.lower_resolution, stage_index == 1 ? 0 : 64);
    EXPECT_EQ(info.schedule.name, "cosine");
    EXPECT_EQ(info.schedule.num_timesteps(), 1000);
    EXPECT_EQ(info.max_batch, 64);
    EXPECT_THAT(info.model_id, HasSubstr("torchscript:standin-if-i"));
    EXPECT_THAT(info.model_id, HasSubstr("guidance_scale=20"));
  }
}

// The reference is only independent if Python redraws the C++ noise exactly.
TEST_F(TorchScriptStageTest, PythonNoiseIsBitIdenticalToFillNormal) {
  const ScoreRequest request = ReferenceRequest(models_, 1);
  const std::vector<float> python = ReadFloats(models_, "stage1_eps_t.f32");
  ASSERT_EQ(python.size(), request.images.data.size());
  std::vector<float> eps(request.images.data.size());
  for (int b = 0; b < request.images.batch; ++b) {
    FillNormal(request.noise_seeds[b], kNoiseT, eps.data() + b * request.images.image_size(),
               request.images.image_size());
  }
  EXPECT_EQ(eps, python);
}

TEST_F(TorchScriptStageTest, StageOneResidualsMatchPython) {
  std::unique_ptr<CascadeStage> stage = Make(TorchScriptConfig(models_.stage1, 1));
  ASSERT_NE(stage, nullptr);
  const std::vector<float> residual = Residual(*stage, ReferenceRequest(models_, 1));
  EXPECT_LE(MaxAbsDiff(residual, ReadFloats(models_, "stage1_residual_g20.f32")), kTolerance);
}

TEST_F(TorchScriptStageTest, StageTwoResidualsMatchPython) {
  std::unique_ptr<CascadeStage> stage = Make(TorchScriptConfig(models_.stage2, 2));
  ASSERT_NE(stage, nullptr);
  const std::vector<float> residual = Residual(*stage, ReferenceRequest(models_, 2));
  EXPECT_LE(MaxAbsDiff(residual, ReadFloats(models_, "stage2_residual.f32")), kTolerance);
}

// The key keeps the order the project used before IF's, bit for bit what Python computes for it.
TEST_F(TorchScriptStageTest, NoiseThenUpsampleKeyKeepsTheLowResolutionNoise) {
  const ScratchFolder folder(models_.stage2, "noise-first");
  Params manifest = StageTwoManifest();
  manifest["z_s_order"] = "\"noise_then_upsample\"";
  folder.WriteManifest(manifest);
  std::unique_ptr<CascadeStage> stage = Make(TorchScriptConfig(folder.path(), 2));
  ASSERT_NE(stage, nullptr);
  EXPECT_THAT(stage->info().model_id, HasSubstr("z_s_order=noise_then_upsample"));
  const std::vector<float> residual = Residual(*stage, ReferenceRequest(models_, 2));
  EXPECT_LE(MaxAbsDiff(residual,
                       ReadFloats(models_, "stage2_residual_noise_then_upsample.f32")),
            kTolerance);
  // The two orders really feed the UNet different inputs.
  EXPECT_GT(MaxAbsDiff(residual, ReadFloats(models_, "stage2_residual.f32")), 1e-2);
  manifest["z_s_order"] = "\"noise_first\"";
  folder.WriteManifest(manifest);
  ExpectError(TorchScriptConfig(folder.path(), 2), absl::StatusCode::kInvalidArgument,
              "'z_s_order' must be one of \"upsample_then_noise\", \"noise_then_upsample\"");
}

// An IF folder without the key gets IF's order, checked against tests/torchscript/
// if_sr_reference.py: the stage-2 input exactly as diffusers' IFSuperResolutionPipeline makes it
// (bilinear align_corners=True to 256^2, then DDPMScheduler.add_noise at noise_level s with
// diffusers' float32 schedule), and the CSD residual with it.
TEST_F(TorchScriptStageTest, StageTwoInputIsDiffusersIfSuperResolutionInput) {
  const std::string root = fs::path(models_.stage2).parent_path().string();
  const std::string out =
      (fs::path(::testing::TempDir()) / absl::StrCat("if-sr-reference-", getpid())).string();
  const std::string script = (fs::path(PB_SOURCE_DIR) / "tests/torchscript/if_sr_reference.py").string();
  int status = -1;
  const std::string output = test_support::RunCommand(
      absl::StrCat("/usr/bin/python3 '", script, "' '", root, "' '", out, "'"), &status);
  ASSERT_EQ(status, 0) << output;
  StandinModels reference = models_;
  reference.reference = out;

  const ScoreRequest request = ReferenceRequest(models_, 2);
  std::unique_ptr<CascadeStage> stage = Make(TorchScriptConfig(models_.stage2, 2));
  ASSERT_NE(stage, nullptr);
  EXPECT_THAT(stage->info().model_id, HasSubstr("z_s_order=upsample_then_noise"));
  const std::vector<float> z_s = ZsOfRequest(stage->info(), ZsOrder::kUpsampleThenNoise, request);
  const std::vector<float> python_z_s = ReadFloats(reference, "z_s.f32");
  ASSERT_EQ(z_s.size(), size_t(2 * 3 * 256 * 256));
  // Only the schedule's arithmetic differs: diffusers' abar is a float32 cumprod, ours double.
  // At s = 20 sqrt(1 - abar) differs by 6.9e-7, times |eps_s| up to ~4.6: 3.2e-6 measured.
  const double z_s_diff = MaxAbsDiff(z_s, python_z_s);
  EXPECT_LE(z_s_diff, 1e-5);
  const double residual_diff = MaxAbsDiff(Residual(*stage, request), ReadFloats(reference, "residual.f32"));
  EXPECT_LE(residual_diff, kBatchTolerance);
  std::printf("IF-II input vs diffusers' order: max |z_s diff| %.3g, max |residual diff| %.3g\n",
              z_s_diff, residual_diff);
  std::error_code error;
  fs::remove_all(out, error);
}

// Why the order matters: IF's z_s carries noise of variance 1 - abar_s at every pixel, as the
// noise-level embedding promises; noise drawn at 64^2 and upsampled 4x is blurred, its
// neighbour differences far smaller.
TEST_F(TorchScriptStageTest, IfOrderNoisesEveryFrequencyFully) {
  std::unique_ptr<CascadeStage> stage = Make(TorchScriptConfig(models_.stage2, 2));
  ASSERT_NE(stage, nullptr);
  ScoreRequest request = ReferenceRequest(models_, 2);
  for (float& v : request.lower_images.data) v = 0.5f;  // x_low = 0: z_s is pure scaled noise
  request.s = {980, 980};
  const double sigma2 = 1.0 - stage->info().schedule.alphas_cumprod[980];
  auto neighbour_variance = [&](ZsOrder order) {
    const std::vector<float> z = ZsOfRequest(stage->info(), order, request);
    double sum = 0;
    size_t count = 0;
    for (size_t row = 0; row < z.size() / 256; ++row) {
      for (size_t x = 0; x + 1 < 256; ++x, ++count) {
        const double d = double(z[row * 256 + x + 1]) - z[row * 256 + x];
        sum += d * d;
      }
    }
    return sum / double(count);
  };
  const double if_order = neighbour_variance(ZsOrder::kUpsampleThenNoise);
  const double noise_first = neighbour_variance(ZsOrder::kNoiseThenUpsample);
  EXPECT_NEAR(if_order, 2 * sigma2, 0.02 * 2 * sigma2);  // independent pixels: 2 sigma^2
  EXPECT_LT(noise_first, 0.25 * 2 * sigma2);
}

// Debian's LibTorch is CPU-only: a GPU is refused at stage creation, saying how to get one.
TEST_F(TorchScriptStageTest, DeviceAndDtypeParams) {
  std::unique_ptr<CascadeStage> cpu =
      Make(TorchScriptConfig(models_.stage1, 1, {{"device", "cpu"}, {"dtype", "fp32"}}));
  ASSERT_NE(cpu, nullptr);
  EXPECT_THAT(cpu->info().model_id, HasSubstr("device=cpu dtype=fp32"));
  EXPECT_LE(MaxAbsDiff(Residual(*cpu, ReferenceRequest(models_, 1)),
                       ReadFloats(models_, "stage1_residual_g20.f32")),
            kTolerance);
  if (!LibTorchHasCuda()) {
    for (const char* device : {"cuda:0", "cuda:3"}) {
      ExpectError(TorchScriptConfig(models_.stage2, 2, {{"device", device}}),
                  absl::StatusCode::kFailedPrecondition,
                  absl::StrCat("params.device=", device,
                               ": this paintbrush is linked against a LibTorch built without CUDA"));
    }
    ExpectError(TorchScriptConfig(models_.stage1, 1, {{"device", "cuda:0"}}),
                absl::StatusCode::kFailedPrecondition, "docker build --target runtime-cuda");
  }
  for (const char* device : {"gpu", "cuda", "cuda:", "cuda:x", "cuda:01", "CPU"}) {
    ExpectError(TorchScriptConfig(models_.stage1, 1, {{"device", device}}),
                absl::StatusCode::kInvalidArgument, "params.device: expected cpu or cuda:N");
  }
  ExpectError(TorchScriptConfig(models_.stage1_fp16, 1, {{"dtype", "fp16"}}),
              absl::StatusCode::kFailedPrecondition, "params.dtype=fp16 needs device=cuda:N");
  ExpectError(TorchScriptConfig(models_.stage1, 1, {{"dtype", "bf16"}}),
              absl::StatusCode::kInvalidArgument, "params.dtype: expected fp32 or fp16");
  // A graph traced in float16 runs on a GPU only.
  const ScratchFolder folder(models_.stage1_fp16, "compute-fp16");
  Params manifest = StageOneManifest();
  manifest["dtype"] = "\"float16\"";
  manifest["compute_dtype"] = "\"float16\"";
  folder.WriteManifest(manifest);
  ExpectError(TorchScriptConfig(folder.path(), 1), absl::StatusCode::kFailedPrecondition,
              "a float16 graph runs on a GPU only");
}

// CPU LibTorch has no half kernels: the fp16 weights run in float32.
TEST_F(TorchScriptStageTest, Float16FolderRunsItsRoundedWeightsInFloat32) {
  std::unique_ptr<CascadeStage> stage = Make(TorchScriptConfig(models_.stage1_fp16, 1));
  ASSERT_NE(stage, nullptr);
  const std::vector<float> residual = Residual(*stage, ReferenceRequest(models_, 1));
  EXPECT_LE(MaxAbsDiff(residual, ReadFloats(models_, "stage1_fp16_residual.f32")), kTolerance);
  // The rounded weights are really the ones used: the float32 model's residual differs.
  EXPECT_GT(MaxAbsDiff(residual, ReadFloats(models_, "stage1_residual_g20.f32")), 1e-4);
}

TEST_F(TorchScriptStageTest, GuidanceScaleZeroIsTheTextConditionedPrediction) {
  const ScoreRequest request = ReferenceRequest(models_, 1);
  std::unique_ptr<CascadeStage> g0 =
      Make(TorchScriptConfig(models_.stage1, 1, {{"guidance_scale", "0"}}));
  std::unique_ptr<CascadeStage> g10 =
      Make(TorchScriptConfig(models_.stage1, 1, {{"guidance_scale", "10"}}));
  ASSERT_NE(g0, nullptr);
  ASSERT_NE(g10, nullptr);
  EXPECT_THAT(g0->info().model_id, HasSubstr("guidance_scale=0"));
  const std::vector<float> r0 = Residual(*g0, request);
  EXPECT_LE(MaxAbsDiff(r0, ReadFloats(models_, "stage1_residual_g0.f32")), kTolerance);
  // eps_text + g (eps_text - eps_uncond) is affine in g: r(10) is the midpoint of r(0), r(20).
  const std::vector<float> r20 = ReadFloats(models_, "stage1_residual_g20.f32");
  std::vector<float> midpoint(r0.size());
  for (size_t i = 0; i < r0.size(); ++i) midpoint[i] = 0.5f * (r0[i] + r20[i]);
  EXPECT_LE(MaxAbsDiff(Residual(*g10, request), midpoint), 1e-4);
}

TEST_F(TorchScriptStageTest, ScoreManyEqualsSeparateScores) {
  const ScoreRequest reference = ReferenceRequest(models_, 1);
  const ScoreRequest one =
      SubRequest(reference, {1}, {20}, {5}, "a 3d render of a cow with yellow hat");
  const ScoreRequest three = SubRequest(reference, {0, 1, 0}, {979, 100, 650}, {1, 2, 3},
                                        "a 3d render of a gray horse with a red scarf");
  ScoreRequest bad = one;
  bad.t = {1000};
  // max_batch 3 splits the four requests into forwards {reference, one} and {three}.
  for (const char* max_batch : {"64", "3"}) {
    SCOPED_TRACE(absl::StrCat("max_batch ", max_batch));
    std::unique_ptr<CascadeStage> stage =
        Make(TorchScriptConfig(models_.stage1, 1, {{"max_batch", max_batch}}));
    ASSERT_NE(stage, nullptr);
    const std::vector<const ScoreRequest*> requests = {&reference, &one, &bad, &three};
    std::vector<absl::StatusOr<ImageBatch>> many = stage->ScoreMany(requests);
    ASSERT_EQ(many.size(), requests.size());
    EXPECT_EQ(many[2].status(), ValidateScoreRequest(stage->info(), bad));
    for (size_t i : {0, 1, 3}) {
      ASSERT_TRUE(many[i].ok()) << many[i].status();
      EXPECT_EQ(many[i]->batch, requests[i]->images.batch);
      EXPECT_LE(MaxAbsDiff(many[i]->data, Residual(*stage, *requests[i])), kBatchTolerance);
    }
  }
}

TEST_F(TorchScriptStageTest, ConcurrentScoresMatchASerialScore) {
  std::unique_ptr<CascadeStage> stage = Make(TorchScriptConfig(models_.stage1, 1));
  ASSERT_NE(stage, nullptr);
  const ScoreRequest request = ReferenceRequest(models_, 1);
  const std::vector<float> serial = Residual(*stage, request);
  std::vector<std::vector<float>> results(4);
  std::vector<std::thread> threads;
  for (auto& result : results) {
    threads.emplace_back([&] {
      absl::StatusOr<ImageBatch> residual = stage->Score(request);
      if (residual.ok()) result = residual->data;
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (const auto& result : results) EXPECT_LE(MaxAbsDiff(result, serial), 1e-6);
}

TEST_F(TorchScriptStageTest, RejectsBadRequestsAsValidateScoreRequestDoes) {
  std::unique_ptr<CascadeStage> stage1 = Make(TorchScriptConfig(models_.stage1, 1));
  std::unique_ptr<CascadeStage> stage2 = Make(TorchScriptConfig(models_.stage2, 2));
  ASSERT_NE(stage1, nullptr);
  ASSERT_NE(stage2, nullptr);
  std::vector<std::pair<ScoreRequest, CascadeStage*>> cases;
  auto add = [&](int stage, auto mutate) {
    ScoreRequest request = ReferenceRequest(models_, stage);
    mutate(request);
    cases.emplace_back(std::move(request), stage == 1 ? stage1.get() : stage2.get());
  };
  add(1, [](ScoreRequest& r) { r.stage = 2; });
  add(1, [](ScoreRequest& r) { r.images = ImageBatch(2, 3, 32, 32, 0.5f); });
  add(1, [](ScoreRequest& r) { r.images.data[17] = std::nanf(""); });
  add(1, [](ScoreRequest& r) { r.t[1] = 1000; });
  add(1, [](ScoreRequest& r) { r.noise_seeds.pop_back(); });
  add(1, [](ScoreRequest& r) { r.prompt.clear(); });
  add(1, [](ScoreRequest& r) { r.s = {20, 20}; });
  add(2, [](ScoreRequest& r) { r.lower_images = ImageBatch(); });
  add(2, [](ScoreRequest& r) { r.s = {-1, 20}; });
  for (const auto& [request, stage] : cases) {
    const absl::Status expected = ValidateScoreRequest(stage->info(), request);
    ASSERT_FALSE(expected.ok());
    EXPECT_EQ(stage->Score(request).status(), expected);
  }
}

TEST_F(TorchScriptStageTest, RejectsBadParams) {
  ExpectError(TorchScriptConfig(models_.stage1, 1, {{"colour", "gold"}}),
              absl::StatusCode::kInvalidArgument, "params: unknown key 'colour'");
  StageConfig no_model = TorchScriptConfig(models_.stage1, 1);
  no_model.params.erase("model");
  ExpectError(no_model, absl::StatusCode::kInvalidArgument, "params.model: required");
  ExpectError(TorchScriptConfig(models_.stage1, 1, {{"guidance_scale", "-1"}}),
              absl::StatusCode::kInvalidArgument, "params.guidance_scale");
  ExpectError(TorchScriptConfig(models_.stage1, 1, {{"max_batch", "0"}}),
              absl::StatusCode::kInvalidArgument, "params.max_batch");
  ExpectError(TorchScriptConfig("/nonexistent/model", 1), absl::StatusCode::kNotFound,
              "'/nonexistent/model' is not a directory");
  // The manifest decides the stage layout; a config that disagrees is refused.
  ExpectError(TorchScriptConfig(models_.stage1, 2), absl::StatusCode::kInvalidArgument,
              "stage: the config asks for 2");
  StageConfig resolution = TorchScriptConfig(models_.stage1, 1);
  resolution.resolution = 128;
  ExpectError(resolution, absl::StatusCode::kInvalidArgument,
              "resolution: the config asks for 128");
  StageConfig schedule = TorchScriptConfig(models_.stage1, 1);
  schedule.schedule = "linear";
  ExpectError(schedule, absl::StatusCode::kInvalidArgument, "schedule: the config asks for linear");
}

TEST_F(TorchScriptStageTest, RejectsBadManifests) {
  const ScratchFolder folder(models_.stage1, "manifest");
  const StageConfig config = TorchScriptConfig(folder.path(), 1);
  const std::string manifest = folder.file("manifest.json");
  auto expect_manifest_error = [&](const Params& values, const std::string& part) {
    folder.WriteManifest(values);
    ExpectError(config, absl::StatusCode::kInvalidArgument, absl::StrCat(manifest, ": ", part));
  };
  Params values = StageOneManifest();
  values["colour"] = "\"gold\"";
  expect_manifest_error(values, "unknown key 'colour'");
  values = StageOneManifest();
  values.erase("text_dim");
  expect_manifest_error(values, "missing key 'text_dim'");
  values = StageOneManifest();
  values["stage"] = "\"1\"";
  expect_manifest_error(values, "'stage' must be an integer in [1, 2], got \"1\"");
  values = StageOneManifest();
  values["dtype"] = "\"bfloat16\"";
  expect_manifest_error(values, "'dtype' must be one of \"float32\", \"float16\"");
  values = StageOneManifest();
  values["lower_resolution"] = "64";
  expect_manifest_error(values, "'lower_resolution' must be 0 for stage 1");
  values = StageOneManifest();
  values["schedule"] = "\"sigmoid\"";
  expect_manifest_error(values, "schedule: unknown noise schedule 'sigmoid'");
  std::ofstream(manifest) << "{\"stage\": 1,\n \"resolution\" 64}\n";
  ExpectError(config, absl::StatusCode::kInvalidArgument, "parse error at line 2");
  // The manifest's text_dim must be the encoder's width.
  values = StageOneManifest();
  values["text_dim"] = "16";
  folder.WriteManifest(values);
  ExpectError(config, absl::StatusCode::kInvalidArgument, "expected [1,77,16]");
}

TEST_F(TorchScriptStageTest, RejectsMissingAndBrokenModelFiles) {
  {
    const ScratchFolder folder(models_.stage1, "missing");
    fs::remove(folder.file("unet.pt"));
    fs::remove(folder.file("tokenizer.model"));
    ExpectError(TorchScriptConfig(folder.path(), 1), absl::StatusCode::kNotFound,
                absl::StrCat(folder.path(), ": missing unet.pt, tokenizer.model"));
  }
  {
    const ScratchFolder folder(models_.stage1, "corrupt");
    std::ofstream(folder.file("unet.pt")) << "not a zip archive";
    ExpectError(TorchScriptConfig(folder.path(), 1), absl::StatusCode::kInvalidArgument,
                absl::StrCat(folder.file("unet.pt"), ": cannot load the TorchScript UNet"));
    std::ofstream(folder.file("tokenizer.model")) << "not a model";
    ExpectError(TorchScriptConfig(folder.path(), 1), absl::StatusCode::kInvalidArgument,
                absl::StrCat(folder.file("tokenizer.model"), ": not a sentencepiece model"));
  }
  {
    // A stage-1 UNet in a stage-2 folder lacks the class_labels input.
    const ScratchFolder folder(models_.stage2, "signature");
    fs::copy_file(fs::path(models_.stage1) / "unet.pt", folder.file("unet.pt"),
                  fs::copy_options::overwrite_existing);
    ExpectError(TorchScriptConfig(folder.path(), 2), absl::StatusCode::kInvalidArgument,
                "forward(sample, timestep, encoder_hidden_states) takes 3 inputs; stage 2 needs 4");
  }
}

TEST_F(TorchScriptStageTest, RegistrationAddsTheTypeToCreateStage) {
  StageConfig config;
  config.type = "no-such-backend";
  ExpectError(config, absl::StatusCode::kInvalidArgument, "torchscript");
}

}  // namespace
}  // namespace pb
