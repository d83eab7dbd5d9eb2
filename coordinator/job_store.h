/** @file job_store.h
 *  @brief The coordinator's durable record of edit jobs, one SQLite file that survives restarts. */
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace pb {

enum class EditState { kQueued, kRunning, kSucceeded, kFailed, kCancelled };

/// "queued", "running", "succeeded", "failed" or "cancelled".
const char* EditStateName(EditState state);
/// The inverse of EditStateName; nullopt for any other text.
std::optional<EditState> ParseEditState(std::string_view name);
/// Succeeded, failed and cancelled jobs never run again.
bool IsTerminal(EditState state);

/// One edit job as the store keeps it.
struct JobRecord {
  std::string id;
  EditState state = EditState::kQueued;
  std::string config_json;  // the edit's validated EditConfig (opaque text to the store)
  std::string mesh_file;    // relative to the data folder; "" when the config names a builtin mesh
  std::string out_dir;      // relative to the data folder
  int step = 0;
  int total_steps = 0;
  std::string error;     // why it failed
  std::string renderer;  // address of the renderer it last ran on
  int attempts = 0;      // times it was (re)started on a renderer
  bool cancel_requested = false;
  int64_t created_ms = 0;  // unix ms, set by Insert
  int64_t updated_ms = 0;  // unix ms, set by every write
};

/// Thread-safe; every write is committed (and survives a killed process) when it returns OK.
class JobStore {
 public:
  /// Opens or creates the database at `path` (WAL, synchronous=NORMAL). A file that is not a
  /// SQLite database, or holds a newer or unknown schema, is an error naming the file.
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const std::string& path);
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  /// Adds a job; ALREADY_EXISTS when the id is taken. Sets both timestamps to now.
  absl::Status Insert(const JobRecord& record);
  /// NOT_FOUND naming the id.
  absl::StatusOr<JobRecord> Get(const std::string& id) const;
  /// Replaces every field of the job with `record.id` but created_ms; NOT_FOUND when absent.
  absl::Status Update(const JobRecord& record);
  /// Sets only the step (cheap enough for every step of the loop); NOT_FOUND when absent.
  absl::Status UpdateProgress(const std::string& id, int step);
  /// Newest first, optionally only jobs in `state`, at most `limit` (> 0) of them. A non-empty
  /// `before_id` pages on: only jobs submitted before that one (NOT_FOUND when it is unknown).
  absl::StatusOr<std::vector<JobRecord>> List(std::optional<EditState> state, int limit,
                                              const std::string& before_id = "") const;
  /// Queued and running jobs in submission order: what a restarted coordinator resumes.
  absl::StatusOr<std::vector<JobRecord>> Unfinished() const;
  /// Number of jobs in each state, every state present (zero when none), for metrics.
  absl::StatusOr<std::map<EditState, int>> CountByState() const;

 private:
  struct Impl;
  explicit JobStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
