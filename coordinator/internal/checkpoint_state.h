/** @file checkpoint_state.h
 *  @brief checkpoint/state.json, the commit point of an edit's checkpoint: what it holds and
 *  the field-by-field check made before any of it is used (`edit --resume`, a coordinator
 *  resuming after a restart). Torch-free. */
#pragma once

#include <array>
#include <string>
#include <vector>

#include "common/status.h"

namespace pb {

struct CheckpointState {
  int step = 0;
  std::string model_file;  // "model-<step>.pt", beside state.json
  /// Per cascade stage: the last step's losses of the localization, texture, background branches.
  std::vector<std::array<double, 3>> losses;
  double grad_norm = 0;
  double render_seconds = 0, apply_seconds = 0, checkpoint_seconds = 0, snapshot_seconds = 0;
  std::vector<double> stage_seconds;  // per cascade stage
  int snapshot_rows = 0;              // snapshot-<r>.png files beside state.json
  std::string config_json;            // the edit's full config
};

/// The most progress rows a checkpoint may name (an edit's `snapshots` is at most 64; one more
/// for the final row).
inline constexpr int kMaxSnapshotRows = 65;

/// Parses and checks state.json's text. Every error is DataLoss naming `source` and the key
/// (e.g. "…/state.json: losses[1]: expected 3 numbers, got 0").
absl::StatusOr<CheckpointState> ParseCheckpointState(const std::string& text, const std::string& source);

/// The checks that need the edit: as many stages as it has, a step within its steps.
absl::Status CheckCheckpointFitsEdit(const CheckpointState& state, int stages, int total_steps,
                                     const std::string& source);

/// What WriteCheckpoint stores (`config_json` is embedded as a JSON object).
std::string CheckpointStateToJson(const CheckpointState& state);

}  // namespace pb
