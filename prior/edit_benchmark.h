/** @file edit_benchmark.h
 *  @brief `paintbrush bench-edits`: held-out local-edit tasks on builtin:creature, run with plain
 *  SDS, CSD and the paper's ablations, scored against the ground-truth parts and patterns
 *  (metric definitions: docs/benchmark.md). */
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "prior/bench_tasks.h"
#include "coordinator/edit_config.h"

namespace pb {

/// A method is an EditConfig transformation: plain SDS (stage 1 only), CSD, and the ablations.
struct BenchMethod {
  std::string name;
  std::function<void(EditConfig&)> apply;
};
std::vector<BenchMethod> DefaultBenchMethods();

/// The scores of one finished edit (docs/benchmark.md).
struct EditScores {
  double iou = 0;             // area-weighted, localization > 0.5 vs the ground-truth part, on the outer surface
  double iou_seen = 0;        // the same over the surface the edit's cameras see (SeenFaces)
  double iou_all_faces = 0;   // the same over every face, those inside the mesh included
  double colour_error = 0;    // RGB distance of the painted colour inside the part to the prompt's
  double leakage = 0;         // mean |texture branch - gray| outside the part
  double pattern_score = -2;  // best-phase correlation with the prompted pattern (outer surface); -2 = solid task
  double pattern_seen = -2;   // the same over the part's seen surface
  double pattern_any_pose = -2;  // the same in the best pose: any rotation of the pattern (pattern_match.h)
  double pattern_any_scale = -2;  // the trained pose at the best period (pattern_match.h)
  double pattern_period = -2;     // that period, as a multiple of the trained one
  // Which way the IoU misses, on the outer surface: the share of the localized area inside the
  // part (precision; low = spills over) and of the part's area localized (recall; low = falls short).
  double precision = 0, recall = 0;
  double seconds = 0;
};

/// The fields of a finished edit at surface points of its normalized mesh (each point lies on
/// the face of the same index in `faces`).
using FieldFunction =
    std::function<EditModel::FieldSamples(const std::vector<Vec3>& points, const std::vector<int>& faces)>;
/// Which faces of `mesh` some view of the camera distribution sees: `views` cameras drawn from
/// `cameras` (a fixed seed), rasterized at `resolution`^2. The rest (the belly under a creature:
/// the authors' cameras never go below the horizon) no method can edit, only guess.
std::vector<char> SeenFaces(const Mesh& mesh, const CameraSampling& cameras, int views = 256, int resolution = 256);
inline constexpr uint64_t kSeenCamerasSeed = 0x5EE4;
/// The faces on the outside of `mesh`: those some view from anywhere around it sees (SeenFaces
/// over the whole sphere of directions). The rest lie inside the mesh (builtin:creature's
/// primitives overlap): no render shows them, so no edit is judged there.
std::vector<char> OuterFaces(const Mesh& mesh);

/// Which faces a score counts: `outer` for the plain scores, `seen` for the "seen" ones (empty:
/// every face).
struct FaceSets {
  std::vector<char> outer, seen;
};
/// Scores `fields` on `mesh` (normalized, labelled) for `task`: 7 area-weighted samples a face.
absl::StatusOr<EditScores> ScoreFields(const Mesh& mesh, const BenchTask& task, const FieldFunction& fields,
                                       const FaceSets& faces = {});
/// ScoreFields on an edit model's own mesh and fields, seen from the edit's `cameras`.
absl::StatusOr<EditScores> ScoreEdit(EditModel& model, const BenchTask& task, const CameraSampling& cameras);

/// BenchOptions::prior values: the committed tiny prior, or the task's oracle (the pipeline's
/// ceiling, prior/oracle_stage.h).
inline constexpr char kTinyPrior[] = "tiny";
inline constexpr char kOraclePrior[] = "oracle";

/// `base` with the task's mesh and prompt: --object creature --edit PART --style STYLE.
EditConfig TaskEditConfig(const EditConfig& base, const BenchTask& task);

class EditLoop;
/// The edit of `config` (its mesh and prompt set for `task`) against `task`'s oracle: its
/// stages see the cameras of each step's render (prior/oracle_stage.h). `phases` > 1: the
/// oracle that knows the pattern but not its phase (a mixture of that many shifts).
absl::StatusOr<std::unique_ptr<EditLoop>> OracleEditLoop(EditConfig config, const BenchTask& task, int phases = 1);

struct BenchOptions {
  std::string out;                 // table.md, table.csv, and one folder per (task, method)
  std::vector<BenchTask> tasks;
  std::vector<std::string> methods;  // names; empty = all
  std::vector<uint64_t> seeds;     // every (task, method) runs once per seed; empty = base.seed
  EditConfig base;                 // the edit settings every run starts from
  std::string prior = kTinyPrior;  // kTinyPrior (base's stages) or kOraclePrior
  int oracle_phases = 1;           // kOraclePrior: OracleEditLoop's phases
  bool keep_outputs = true;        // write each edit's files (result.glb, progress.png, ...)
  int jobs = 1;                    // edits run side by side, each with base.model.threads threads
  bool quiet = false;
};

/// Runs every (task, method), writes the tables and returns the Markdown table.
absl::StatusOr<std::string> RunEditBenchmark(const BenchOptions& options);

}  // namespace pb
