/** @file edit_config.h
 *  @brief Everything that defines one edit. One schema for flags, JSON and YAML files:
 *  defaults live here, unknown keys are rejected, `--print-config` shows the full set. */
#pragma once

#include <cstdint>
#include <array>
#include <map>
#include <string>
#include <vector>

#include "common/status.h"
#include "coordinator/prompts.h"
#include "coordinator/score_distillation.h"
#include "renderer/camera.h"
#include "renderer/edit_model.h"
#include "renderer/model_spec.h"

namespace pb {

/// An inclusive range of a bounded setting. Files, flags and Submit are checked against the
/// same ranges, and each error names the key and the range.
struct Range {
  int64_t lo, hi;
};
namespace config_range {
inline constexpr Range kSteps{1, 1'000'000};
inline constexpr Range kViews{1, 64};
inline constexpr Range kCheckpointEvery{0, 1'000'000};
inline constexpr Range kSnapshots{0, 64};
inline constexpr Range kExportResolution{8, 8192};
inline constexpr Range kDilateTexels{0, 64};
inline constexpr Range kFourierFeatures{1, 4096};
inline constexpr Range kFieldWidth{1, 4096};
inline constexpr Range kFieldDepth{0, 32};
inline constexpr Range kHashLevels{1, 32};
inline constexpr Range kHashLog2TableSize{4, 24};
inline constexpr Range kHashFeaturesPerLevel{1, 8};
inline constexpr Range kHashResolution{1, 1 << 20};
inline constexpr Range kChunkPoints{256, 1 << 26};
inline constexpr Range kTextureResolution{8, 8192};
inline constexpr Range kSupersample{1, 8};
inline constexpr Range kGutterTexels{0, 64};
inline constexpr Range kThreads{0, 256};  // 0 = every core
inline constexpr Range kStageResolution{kMinStageResolution, kMaxStageResolution};
inline constexpr Range kMaxFaces{1, 50'000'000};
inline constexpr Range kCascadeStages{1, 4};
inline constexpr Range kMaxFileBytes{1, int64_t(4) << 30};
}  // namespace config_range

/// Which cascade stages supervise the edit (the paper's CSD ablation).
enum class StageSelection { kCascade, kStage1Only, kStage2Only };
/// How localization and texture are optimized (the paper's Fig. "simultaneous").
enum class Composition { kSimultaneous, kInSeries, kIndependent };

struct EditConfig {
  std::string mesh = "builtin:creature";
  LoadOptions mesh_limits;  // meshes over these are refused at load
  PromptSpec prompt;
  int steps = 5000;
  uint64_t seed = 0;
  int views = 4;
  int checkpoint_every = 150;
  int snapshots = 8;  // rows of progress.png
  int export_resolution = 1024;
  ExportOptions export_options;

  ModelConfig model;  // stage_resolutions come from the scorer stages
  CameraSampling cameras;

  // Guidance.
  std::string scorer = "mock";                 // a backend type for every stage, or "grpc"
  /// scorer "grpc": per stage, "host:port[,host:port...]" (replicas) or "dns:///name:port".
  std::vector<std::string> stage_addresses;
  std::vector<std::string> stage_types;        // per stage; empty = `scorer` for each
  /// Per-stage backend settings, e.g. {"model": "/models/if-stage1"}; empty = none.
  std::vector<std::map<std::string, std::string>> stage_params;
  std::vector<int> stage_resolutions{64, 256};  // for in-process backends
  std::string schedule = "cosine";
  std::vector<LambdaRamp> lambdas{{1.0, 1.0}, {0.0, 0.8}};
  /// Classifier-free guidance of learned backends, one convention for all of them (the authors'
  /// and threestudio's): eps_hat = eps_text + g (eps_text - eps_uncond); g = 0 is the
  /// text-conditioned prediction alone. The paper: 20.
  double guidance_scale = 20;
  DistillationSettings distillation;
  /// Per stage, a factor on its lambda per branch (localization, texture, background): e.g.
  /// stage 2 on the texture branch only, since patterns are a texture matter. Empty = all 1.
  std::vector<std::array<double, 3>> branch_weights;
  StageSelection stages = StageSelection::kCascade;
  Composition composition = Composition::kSimultaneous;
};

/// The authors' settings (the defaults above), the same with hash-grid fields, or a CPU-friendly
/// set: "paper" | "paper-hashgrid" | "fast" | "tiny" | "tiny-hashgrid".
absl::Status ApplyPreset(const std::string& name, EditConfig& config);

/// Full config as JSON text (every key, every default).
std::string EditConfigToJson(const EditConfig& config, int indent = 2);
/// Merges a JSON or YAML document into `config`; unknown keys and wrong types are errors that
/// name the key path (e.g. "fields.texture.width: expected an integer").
absl::Status MergeEditConfig(const std::string& text, const std::string& source, EditConfig& config);
absl::Status LoadEditConfigFile(const std::string& path, EditConfig& config);

/// The renderer's model for an edit: its fields and render settings, its seed, the given stage
/// resolutions (reported by the scorers), and the texture masking its composition needs. One
/// place, so the in-process loop and the renderer service build the same model.
ModelConfig ModelConfigFor(const EditConfig& config, std::vector<int> stage_resolutions);

/// The renderer's part of a config document (a renderer's ModelSpecDecoder): merged over the
/// defaults and validated as a whole; errors name `source`.
absl::StatusOr<ModelSpec> DecodeModelSpec(const std::string& text, const std::string& source);

/// The memory the edit's fields and renders need (EstimateEditBytes) against `budget_bytes`:
/// ResourceExhausted with the estimate, the budget and `budget_name` (what sets it) when it
/// cannot fit, so it is refused before any work instead of killed halfway.
absl::Status CheckEditMemory(const EditConfig& config, int64_t budget_bytes, const std::string& budget_name);

/// Range and consistency checks run once before an edit starts.
absl::Status ValidateEditConfig(const EditConfig& config);

const char* StageSelectionName(StageSelection s);
const char* CompositionName(Composition c);

}  // namespace pb
