#include "scorer/cascade_stage.h"

#include "common/rng.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "scorer/colour_words.h"
#include "scorer/internal/mock_stages.h"

namespace pb {
namespace {

// Renders are in [0,1]; resampling and compositing may overshoot slightly.
constexpr float kPixelTolerance = 0.01f;
constexpr size_t kMaxPromptBytes = 1024;
constexpr int kMaxResolution = 4096;

std::string ShapeString(const ImageBatch& batch) {
  return absl::StrCat("[", batch.batch, ",", batch.channels, ",", batch.height, ",", batch.width,
                      "]");
}

// Shape [batch,3,resolution,resolution]; batch < 0 means "any B" (checked by the caller).
absl::Status CheckShape(const char* field, const ImageBatch& images, int batch, int resolution) {
  const bool batch_ok = batch < 0 ? images.batch >= 1 : images.batch == batch;
  if (!batch_ok || images.channels != 3 || images.height != resolution ||
      images.width != resolution) {
    const std::string expected_batch = batch < 0 ? "B" : absl::StrCat(batch);
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": expected [", expected_batch, ",3,", resolution, ",", resolution, "]",
                     batch < 0 ? " with B >= 1" : "", ", got ", ShapeString(images)));
  }
  const size_t expected = size_t(images.batch) * images.image_size();
  if (images.data.size() != expected) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": shape ", ShapeString(images),
                                                   " needs ", expected, " floats, data has ",
                                                   images.data.size()));
  }
  return absl::OkStatus();
}

absl::Status CheckPixels(const char* field, const ImageBatch& images) {
  for (size_t i = 0; i < images.data.size(); ++i) {
    const float v = images.data[i];
    if (std::isfinite(v) && v >= -kPixelTolerance && v <= 1.f + kPixelTolerance) continue;
    const size_t plane = size_t(images.height) * images.width;
    const size_t b = i / images.image_size(), c = i % images.image_size() / plane;
    const size_t y = i % plane / images.width, x = i % images.width;
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: pixel [b=%d,c=%d,y=%d,x=%d] (flat index %d) is %g, expected a finite value in "
        "[0,1] (tolerance %g)",
        field, b, c, y, x, i, v, kPixelTolerance));
  }
  return absl::OkStatus();
}

absl::Status CheckTimesteps(const char* field, const std::vector<int>& steps, int batch,
                            int num_timesteps) {
  if (int(steps.size()) != batch) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": expected ", batch, " values (one per view), got ", steps.size()));
  }
  for (size_t i = 0; i < steps.size(); ++i) {
    if (steps[i] < 0 || steps[i] >= num_timesteps) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "] = ", steps[i], " is outside [0, ", num_timesteps, ")"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckConfig(const StageConfig& config) {
  if (config.stage < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("stage: expected a 1-based cascade position, got ", config.stage));
  }
  if (config.resolution < 1 || config.resolution > kMaxResolution) {
    return absl::InvalidArgumentError(
        absl::StrCat("resolution: expected [1, ", kMaxResolution, "], got ", config.resolution));
  }
  if (config.stage == 1 && config.lower_resolution != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "lower_resolution: must be 0 for the base stage, got ", config.lower_resolution));
  }
  if (config.stage > 1 &&
      (config.lower_resolution < 1 || config.lower_resolution > config.resolution)) {
    return absl::InvalidArgumentError(absl::StrCat("lower_resolution: stage ", config.stage,
                                                   " needs [1, ", config.resolution, "], got ",
                                                   config.lower_resolution));
  }
  return absl::OkStatus();
}

std::map<std::string, StageFactory>& Registry() {
  static auto* registry = new std::map<std::string, StageFactory>();
  return *registry;
}

}  // namespace

absl::Status CheckPromptWords(const StageInfo& info, const std::vector<std::string>& prompts) {
  std::vector<std::string> unknown;
  const std::string* example = nullptr;  // the first prompt with an unknown word
  for (const std::string& prompt : prompts) {
    const std::vector<std::string> words = PromptWords(prompt);
    if (info.max_prompt_words > 0 && int(words.size()) > info.max_prompt_words)
      return absl::InvalidArgumentError(absl::StrCat("\"", prompt, "\" has ", words.size(), " words; ", info.model_id,
                                                     " reads only the first ", info.max_prompt_words));
    if (info.vocabulary.empty()) continue;
    for (const std::string& w : words) {
      if (std::find(info.vocabulary.begin(), info.vocabulary.end(), w) != info.vocabulary.end()) continue;
      if (example == nullptr) example = &prompt;
      if (std::find(unknown.begin(), unknown.end(), w) == unknown.end()) unknown.push_back(w);
    }
  }
  if (unknown.empty()) return absl::OkStatus();
  std::vector<std::string> known = info.vocabulary;
  std::sort(known.begin(), known.end());
  return absl::InvalidArgumentError(absl::StrCat(
      info.model_id, " does not know the word", unknown.size() > 1 ? "s \"" : " \"", absl::StrJoin(unknown, "\", \""),
      "\" (in \"", *example, "\"); the words it knows: ", absl::StrJoin(known, " ")));
}

void RegisterStageBackend(const std::string& type, StageFactory factory) { Registry()[type] = std::move(factory); }

std::vector<absl::StatusOr<ImageBatch>> CascadeStage::ScoreMany(const std::vector<const ScoreRequest*>& requests) {
  std::vector<absl::StatusOr<ImageBatch>> out;
  out.reserve(requests.size());
  for (const ScoreRequest* r : requests) out.push_back(Score(*r));
  return out;
}

std::vector<absl::StatusOr<ImageBatch>> ScoreInGroups(const StageInfo& info,
                                                      const std::vector<const ScoreRequest*>& requests,
                                                      const GroupForward& forward) {
  std::vector<absl::StatusOr<ImageBatch>> results(requests.size(), absl::InternalError("not scored"));
  std::vector<size_t> group;
  int views = 0;
  auto flush = [&] {
    if (group.empty()) return;
    std::vector<const ScoreRequest*> batch;
    for (size_t i : group) batch.push_back(requests[i]);
    absl::StatusOr<std::vector<ImageBatch>> residuals = forward(batch);
    for (size_t k = 0; k < group.size(); ++k)
      results[group[k]] = residuals.ok() ? absl::StatusOr<ImageBatch>(std::move((*residuals)[k]))
                                         : absl::StatusOr<ImageBatch>(residuals.status());
    group.clear();
    views = 0;
  };
  for (size_t i = 0; i < requests.size(); ++i) {
    if (absl::Status status = ValidateScoreRequest(info, *requests[i]); !status.ok()) {
      results[i] = std::move(status);
      continue;
    }
    if (views + requests[i]->images.batch > info.max_batch) flush();
    group.push_back(i);
    views += requests[i]->images.batch;
  }
  flush();
  return results;
}

void NoiseView(const NoiseSchedule& schedule, const float* image, int step, uint64_t seed, NoiseStream stream,
               size_t n, float* x, float* eps, float* z) {
  for (size_t i = 0; i < n; ++i) x[i] = 2.f * image[i] - 1.f;
  FillNormal(seed, stream, eps, n);
  AddNoise(schedule, step, x, eps, z, n);
}

absl::StatusOr<std::unique_ptr<CascadeStage>> CreateStage(const StageConfig& config) {
  RETURN_IF_ERROR(CheckConfig(config));
  StageInfo info;
  info.stage = config.stage;
  info.resolution = config.resolution;
  info.lower_resolution = config.lower_resolution;
  ASSIGN_OR_RETURN(info.schedule, MakeSchedule(config.schedule));
  if (config.type == "zero") return CreateZeroStage(std::move(info), config.params);
  if (config.type == "gaussian") return CreateGaussianStage(std::move(info), config.params);
  // "mock" is the default analytic stage: the one with a localized optimum.
  if (config.type == "region" || config.type == "mock") {
    return CreateRegionStage(std::move(info), config.params);
  }
  if (const auto it = Registry().find(config.type); it != Registry().end()) return it->second(config);
  std::string valid = "zero, gaussian, region, mock";
  for (const auto& [name, factory] : Registry()) absl::StrAppend(&valid, ", ", name);
  return absl::InvalidArgumentError(
      absl::StrCat("type: unknown stage backend '", config.type, "' (valid: ", valid, ")"));
}

// Stage-1 requests must not carry lower_images or s: a base stage has no lower stage, and a
// request that has them was built for another stage (or wastes a quarter more bytes).
absl::Status ValidateScoreRequest(const StageInfo& info, const ScoreRequest& request) {
  if (request.stage != info.stage) {
    return absl::InvalidArgumentError(absl::StrCat("stage: request is for stage ", request.stage,
                                                   ", this backend serves stage ", info.stage));
  }
  RETURN_IF_ERROR(CheckShape("images", request.images, -1, info.resolution));
  const int batch = request.images.batch;
  if (batch > info.max_batch) {
    return absl::ResourceExhaustedError(absl::StrCat("images: batch ", batch, " exceeds max_batch ",
                                                     info.max_batch, "; split the request"));
  }
  RETURN_IF_ERROR(CheckPixels("images", request.images));
  const int num_timesteps = info.schedule.num_timesteps();
  RETURN_IF_ERROR(CheckTimesteps("t", request.t, batch, num_timesteps));
  if (int(request.noise_seeds.size()) != batch) {
    return absl::InvalidArgumentError(absl::StrCat("noise_seeds: expected ", batch,
                                                   " values (one per view), got ",
                                                   request.noise_seeds.size()));
  }
  if (request.prompt.empty() || request.prompt.size() > kMaxPromptBytes) {
    return absl::InvalidArgumentError(absl::StrCat("prompt: expected 1 to ", kMaxPromptBytes,
                                                   " bytes, got ", request.prompt.size()));
  }
  if (info.stage == 1) {
    if (!request.lower_images.data.empty() || request.lower_images.batch != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("lower_images: must be empty for the base stage, got ",
                       ShapeString(request.lower_images)));
    }
    if (!request.s.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("s: must be empty for the base stage, got ", request.s.size(), " values"));
    }
    return absl::OkStatus();
  }
  if (request.lower_images.batch == 0 && request.lower_images.data.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("lower_images: required for stage ", info.stage, ": expected [", batch, ",3,",
                     info.lower_resolution, ",", info.lower_resolution, "], got none"));
  }
  RETURN_IF_ERROR(CheckShape("lower_images", request.lower_images, batch, info.lower_resolution));
  RETURN_IF_ERROR(CheckPixels("lower_images", request.lower_images));
  return CheckTimesteps("s", request.s, batch, num_timesteps);
}

}  // namespace pb
