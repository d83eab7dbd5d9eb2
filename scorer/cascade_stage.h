/** @file cascade_stage.h
 *  @brief One stage of a cascaded diffusion model, seen from score distillation: it takes
 *  renders and returns noise residuals eps_pred - eps. In-process backends and the gRPC client
 *  implement the same interface. */
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "scorer/noise_schedule.h"

namespace pb {

struct ScoreRequest {
  int stage = 1;                 // 1-based position in the cascade
  ImageBatch images;             // [B,3,R,R] renders in [0,1] at this stage's resolution
  ImageBatch lower_images;       // [B,3,r,r] renders of stage-1 (required when stage > 1)
  std::vector<int> t;            // per view, in [0, T)
  std::vector<int> s;            // per view, noise level of the lower image (stage > 1)
  std::string prompt;
  std::vector<uint64_t> noise_seeds;  // per view; eps is redrawn from these (see rng.h)
};

struct StageInfo {
  int stage = 1;
  int resolution = 64;
  int lower_resolution = 0;  // 0 for the base stage
  NoiseSchedule schedule;
  std::string model_id;      // backend type and parameters, e.g. "mock:gaussian"
  int max_batch = 64;
  /// A closed vocabulary (the words of PromptWords() the text encoder knows) and how many words
  /// it reads; empty and 0 for any text (T5, the analytic mocks).
  std::vector<std::string> vocabulary;
  int max_prompt_words = 0;
};

/// OK when `info` reads every word of every prompt; else InvalidArgument naming the words it
/// does not know (or the word limit) and the words it knows.
absl::Status CheckPromptWords(const StageInfo& info, const std::vector<std::string>& prompts);

/// Streams of FillNormal() used for the two noises of a request.
enum NoiseStream : uint64_t { kNoiseT = 1, kNoiseS = 2 };

class CascadeStage {
 public:
  virtual ~CascadeStage() = default;
  virtual const StageInfo& info() const = 0;
  /// Residuals eps_pred - eps, [B,3,R,R], for x = 2 * image - 1 noised at t with the view's seed.
  virtual absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) = 0;
  /// Several requests in one pass (dynamic batching). The default scores them one by one;
  /// backends with a batched forward pass override it. Results must equal Score()'s, request
  /// by request, up to floating-point reassociation.
  virtual std::vector<absl::StatusOr<ImageBatch>> ScoreMany(const std::vector<const ScoreRequest*>& requests);
  /// True for a backend that computes on this process's cores, false for one that waits on a
  /// service. The edit loop overlaps only the stages that wait: two in-process stages side by
  /// side would split the same cores between two thread pools.
  virtual bool ComputesHere() const { return true; }
};

/// Selects a backend by type string ("zero", "gaussian", "region", ...). `params` holds
/// backend-specific settings; unknown keys are an error.
struct StageConfig {
  std::string type = "gaussian";
  int stage = 1;
  int resolution = 64;
  int lower_resolution = 0;
  std::string schedule = "cosine";
  std::map<std::string, std::string> params;
};
absl::StatusOr<std::unique_ptr<CascadeStage>> CreateStage(const StageConfig& config);

/// Backends outside pb_scorer (e.g. the LibTorch `torchscript` one) register a factory for
/// their type string; CreateStage consults the registry after the built-in mocks.
using StageFactory = std::function<absl::StatusOr<std::unique_ptr<CascadeStage>>(const StageConfig&)>;
void RegisterStageBackend(const std::string& type, StageFactory factory);

/// What learned backends share: validate each request, then score the valid ones in groups of
/// at most info.max_batch views, one `forward` call per group (its residuals in request order);
/// an invalid request, or a group whose forward fails, fails alone.
using GroupForward =
    std::function<absl::StatusOr<std::vector<ImageBatch>>(const std::vector<const ScoreRequest*>&)>;
std::vector<absl::StatusOr<ImageBatch>> ScoreInGroups(const StageInfo& info,
                                                      const std::vector<const ScoreRequest*>& requests,
                                                      const GroupForward& forward);

/// The noised view every backend scores: x = 2 image - 1 (n values), eps from (seed, stream),
/// z = sqrt(abar_t) x + sqrt(1 - abar_t) eps. `x` is scratch space of n values.
void NoiseView(const NoiseSchedule& schedule, const float* image, int step, uint64_t seed, NoiseStream stream,
               size_t n, float* x, float* eps, float* z);

/// Checks shapes, value ranges (finite pixels, t and s in range), seeds and prompt against `info`.
/// The message names the offending field and the expected shape.
absl::Status ValidateScoreRequest(const StageInfo& info, const ScoreRequest& request);

}  // namespace pb
