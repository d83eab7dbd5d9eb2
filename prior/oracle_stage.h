/** @file oracle_stage.h
 *  @brief The `oracle` prior of bench-edits: the ceiling of the pipeline (fields, sampling,
 *  renders, CSD weighting, Adam) with a prior that is never wrong.
 *
 *  Why it exists: a learned prior's edit scores mix what the prior knows with what the
 *  pipeline can do with it. For each request the oracle is the exact denoiser of a data
 *  distribution concentrated on the task's ground truth, rendered from the request's own
 *  camera, so its residual pulls every render straight towards the truth, and the benchmark's
 *  scores then measure the pipeline alone. It knows the task and the cameras through the bench
 *  harness (a CameraLog the renderer fills), not through the Score contract, so it runs in
 *  process only. */
#pragma once

#include <memory>
#include <mutex>
#include <vector>

#include "common/status.h"
#include "coordinator/prompts.h"
#include "renderer/camera.h"
#include "renderer/edit_renderer.h"
#include "renderer/mesh.h"
#include "scorer/cascade_stage.h"

namespace pb {

/// The cameras of the last Render, for stages that score its images.
class CameraLog {
 public:
  void Set(const std::vector<Camera>& cameras);
  std::vector<Camera> Get() const;

 private:
  mutable std::mutex mu_;
  std::vector<Camera> cameras_;
};

/// `renderer`, recording the cameras of every Render into `log`.
std::unique_ptr<EditRenderer> RecordCameras(std::unique_ptr<EditRenderer> renderer, std::shared_ptr<CameraLog> log);

/// What the oracle's truth is: the task on its mesh, and how the edit renders.
struct OracleTask {
  Mesh mesh;               // the edit's normalized, labelled mesh (EditModel::mesh())
  uint64_t mesh_seed = 0;  // builtin:creature's seed (the background look's base colour)
  std::string part, style;
  BranchPrompts prompts;   // the edit's prompts: which branch (look) a request is for
  int render_resolution = 64;  // the edit's top stage resolution times its supersampling
};

/// Stage `config.stage` of the oracle. For each view: the truth x0* of the request's branch
/// (RenderPainted's look, rendered at render_resolution from the camera and area-downsampled to
/// the stage's resolution, as the edit renders), z_t from the request's seed,
/// eps_pred = (z_t - sqrt(abar_t) x0*) / sqrt(1 - abar_t), residual eps_pred - eps.
/// The lower-resolution image is ignored: it tells nothing about a point mass.
///
/// config.params {"phases": K} (K > 1, a patterned task) makes the data distribution instead
/// the uniform mixture of K truths whose pattern is shifted by K fixed phases (stripes evenly
/// over a period, lattices drawn from a fixed seed), and x0* its posterior mean given z_t:
/// a prior that knows the pattern perfectly but not where it starts, as a learned one would.
/// Whether an edit then paints the pattern tells whether its symmetry can be broken at all.
inline constexpr char kOraclePhasesParam[] = "phases";
absl::StatusOr<std::unique_ptr<CascadeStage>> CreateOracleStage(const StageConfig& config,
                                                              std::shared_ptr<const OracleTask> task,
                                                              std::shared_ptr<const CameraLog> cameras);

}  // namespace pb
