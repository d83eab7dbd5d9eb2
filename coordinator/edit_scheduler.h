/** @file edit_scheduler.h
 *  @brief The coordinator's job engine: validates and stores submitted edits (SQLite records,
 *  mesh and checkpoints in the data folder), runs up to max_running of them at once, each on a
 *  renderer from the pool and against the shared scorer pools, moves an edit to another
 *  renderer from its checkpoint when one fails, and resumes every unfinished edit on restart. */
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "common/status.h"
#include "coordinator/job_store.h"
#include "renderer/remote_renderer.h"
#include "scorer/cascade_stage.h"

namespace pb {

/// What one client may ask for, checked at Submit.
struct EditLimits {
  int max_steps = 20000;
  int max_views = 16;
  int max_texture_resolution = 4096;  // texel-mode map
  int max_export_resolution = 4096;
  int64_t max_mesh_bytes = int64_t(256) << 20;
  int max_mesh_faces = 2'000'000;
};

struct SchedulerOptions {
  std::string data_dir;
  /// Renderer targets ("host:port" or dns:///name:port); see RendererPool.
  std::vector<std::string> renderers;
  /// One pool per cascade stage, shared by every edit (thread-safe CascadeStages, e.g. ConnectScorer's).
  std::vector<std::shared_ptr<CascadeStage>> stages;
  int max_running = 8;
  /// Starts of one edit (first run plus renderer failovers and retries) before it FAILs.
  int max_attempts = 6;
  absl::Duration renderer_down_time = absl::Seconds(5);
  /// In-memory views of ended edits kept for Get/Watch/List; older ones are read from the store.
  int keep_ended_views = 256;
  RendererClientOptions renderer_options;
  EditLimits limits;
  // Metrics hooks (optional).
  std::function<void(double seconds)> on_step;
  std::function<void(int stage, double seconds)> on_fanout;
  std::function<void()> on_failover;
  std::function<void()> on_submit;  // a new edit accepted (not a repeated Submit)
};

struct SubmitSpec {
  std::string edit_id;      // "" = generated
  std::string config_json;  // merged over the EditConfig defaults
  std::string mesh_bytes;   // "" = the config's builtin:* mesh
  std::string mesh_name;    // extension names the format: .obj, .glb, .gltf
  /// Optional: also copy the results to <data>/outputs/<output_name>/ (a relative path inside it).
  std::string output_name;
};

/// An edit as clients see it.
struct EditView {
  JobRecord record;
  std::vector<double> losses;  // last step, per stage
  double steps_per_second = 0;
  double eta_seconds = -1;
  int queue_position = 0;  // 1-based while queued
  std::string prompt;
  uint64_t version = 0;  // grows with every change
};

class EditScheduler {
 public:
  /// Opens (or creates) the data folder and its job store, queues every unfinished edit, and
  /// starts the workers.
  static absl::StatusOr<std::unique_ptr<EditScheduler>> Create(SchedulerOptions options);
  ~EditScheduler();  // Shutdown()

  /// Validates the spec (config keys and ranges, limits, mesh parse, stage resolutions vs the
  /// pools) and queues it. INVALID_ARGUMENT names the field; nothing is kept on error. A
  /// repeated Submit of the same id and spec returns the existing edit; another spec under a
  /// taken id is ALREADY_EXISTS.
  absl::StatusOr<EditView> Submit(const SubmitSpec& spec);
  absl::StatusOr<EditView> Get(const std::string& id) const;
  /// Blocks until the edit's version exceeds `after_version` or `timeout` passes; returns it.
  absl::StatusOr<EditView> WaitForChange(const std::string& id, uint64_t after_version, absl::Duration timeout) const;
  /// Queued: cancelled at once. Running: stops after its current step. Ended: unchanged.
  absl::StatusOr<EditView> Cancel(const std::string& id);
  absl::StatusOr<std::vector<EditView>> List(std::optional<EditState> state, int limit,
                                             const std::string& before_id) const;
  /// The output files of a SUCCEEDED edit (file name -> bytes).
  absl::StatusOr<std::map<std::string, std::string>> Files(const std::string& id) const;

  int queue_length() const;
  int running() const;
  std::map<EditState, int> CountByState() const;

  /// Stops the workers; running edits write a checkpoint and stay unfinished, to resume on
  /// the next start. Idempotent.
  void Shutdown();

 private:
  struct Impl;
  explicit EditScheduler(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// "e-" + 16 hex digits, or a client id checked against [a-z0-9][a-z0-9-]{0,62}.
absl::Status ValidateEditId(const std::string& id);

}  // namespace pb
