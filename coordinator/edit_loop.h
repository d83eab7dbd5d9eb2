/** @file edit_loop.h
 *  @brief The score-distillation loop of one edit: cameras, renders, per-stage scoring,
 *  lambda_i * w(t) weighting, Apply; checkpoints, resume, progress and the output folder. */
#pragma once

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "coordinator/edit_config.h"
#include "renderer/edit_model.h"
#include "renderer/edit_renderer.h"
#include "scorer/cascade_stage.h"
#include "scorer/scorer_client.h"

namespace pb {

/// Seconds spent per part of the loop, summed over all steps (including resumed ones).
struct EditTimings {
  double render = 0;               // rasterize + field forward + compositing
  std::vector<double> stage;       // scoring, per cascade stage
  double apply = 0;                // backward + Adam
  double checkpoint = 0, snapshot = 0, export_ = 0;
};

struct StepReport {
  int step = 0;  // steps done
  int total = 0;
  /// losses[stage][branch] of this step (the authors' surrogate loss; 0 where not scored).
  std::vector<std::array<double, kNumBranches>> losses;
  double grad_norm = 0;
};

struct RunOptions {
  std::string out_dir;
  bool progress_bar = true;
  /// Stop (after writing a checkpoint) once this many steps are done: an interrupted run, for tests.
  int stop_after = -1;
  /// Asked after every step; true stops the run as stop_after does (cancel, shutdown).
  std::function<bool()> should_stop;
  std::function<void(const StepReport&)> on_step;
};

struct EditResult {
  int steps_done = 0;
  bool finished = false;  // false when stopped by RunOptions::stop_after or should_stop
  StepReport last;
  EditTimings timings;
};

/// Creates the in-process stages the config names (mock backends, ...), one per stage.
/// Stages of type "grpc" connect to their pools with `remote` (deadlines, retries, TLS).
absl::StatusOr<std::vector<std::unique_ptr<CascadeStage>>> CreateLocalStages(const EditConfig& config,
                                                                         const ClientOptions& remote = {});

/// Refuses prompts a stage's model cannot read (CheckPromptWords): a word outside a closed
/// vocabulary reaches it as <unk>, which it never saw in training, so the edit would follow
/// nothing it was asked. InvalidArgument naming the stage, the words, and the words it knows.
absl::Status CheckStageReadsPrompts(int stage, const StageInfo& info, const BranchPrompts& prompts);

class EditLoop {
 public:
  /// Loads the mesh, builds prompts and the model; `stages` must match config.stage_resolutions.
  static absl::StatusOr<std::unique_ptr<EditLoop>> Create(const EditConfig& config,
                                                          std::vector<std::unique_ptr<CascadeStage>> stages);
  /// The same loop over a model that lives elsewhere (a renderer service), opened by the caller
  /// with ModelConfigFor(config, stage resolutions).
  static absl::StatusOr<std::unique_ptr<EditLoop>> Create(const EditConfig& config,
                                                          std::vector<std::unique_ptr<CascadeStage>> stages,
                                                          std::unique_ptr<EditRenderer> renderer);
  /// Reads `<dir>/checkpoint`: the config it was started with and the state after its last step.
  static absl::StatusOr<EditConfig> ReadCheckpointConfig(const std::string& dir);
  absl::Status Resume(const std::string& dir);

  /// Runs to config.steps (or options.stop_after), then exports into options.out_dir.
  absl::StatusOr<EditResult> Run(const RunOptions& options);

  /// One optimization step: render, score every (stage, branch) in parallel, apply.
  absl::StatusOr<StepReport> Step();
  int step() const;
  const EditTimings& timings() const;
  EditRenderer& renderer();
  /// The in-process model, or nullptr when the model is on a renderer service.
  EditModel* local_model();
  ~EditLoop();

 private:
  struct State;
  explicit EditLoop(std::unique_ptr<State> state);
  std::unique_ptr<State> s_;
};

/// Convenience: CreateLocalStages + Create (+ Resume) + Run.
absl::StatusOr<EditResult> RunLocalEdit(const EditConfig& config, const RunOptions& options,
                                        const std::string& resume_dir = "", const ClientOptions& remote = {});

}  // namespace pb
