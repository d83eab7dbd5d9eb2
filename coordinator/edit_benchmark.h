/** @file edit_benchmark.h
 *  @brief `paintbrush bench-edits`: held-out local-edit tasks on builtin:creature, run with plain
 *  SDS, CSD and the paper's ablations, scored against the ground-truth parts and patterns
 *  (metric definitions: docs/benchmark.md). */
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/status.h"
#include "coordinator/edit_config.h"

namespace pb {

/// One task: paint `style` ("blue", "blue striped") on `part` of builtin:creature?seed=mesh_seed.
struct BenchTask {
  std::string name;
  uint64_t mesh_seed = 0;
  std::string part;
  std::string style;
};

/// The default held-out list (mesh seeds >= kHeldOutMeshSeedBase; texture prompts the prior
/// never saw) as JSON text, and the parser of that format:
///   {"tasks": [{"name": "tail-red", "mesh_seed": 1000001, "part": "tail", "style": "red"}, ...]}
const std::string& DefaultBenchTasksJson();
absl::StatusOr<std::vector<BenchTask>> ParseBenchTasks(const std::string& json_text, const std::string& source);
/// The texture-branch prompt of a task ("a 3d render of a gray creature with blue striped tail").
std::string TaskTexturePrompt(const BenchTask& task);

/// A method is an EditConfig transformation: plain SDS (stage 1 only), CSD, and the ablations.
struct BenchMethod {
  std::string name;
  std::function<void(EditConfig&)> apply;
};
std::vector<BenchMethod> DefaultBenchMethods();

/// The scores of one finished edit (docs/benchmark.md).
struct EditScores {
  double iou = 0;             // area-weighted, localization > 0.5 vs the ground-truth part
  double colour_error = 0;    // RGB distance of the painted colour inside the part to the prompt's
  double leakage = 0;         // mean |texture branch - gray| outside the part
  double pattern_score = -2;  // best-phase correlation with the prompted pattern; -2 = solid task
  double seconds = 0;
};

/// The fields of a finished edit at surface points of its normalized mesh (each point lies on
/// the face of the same index in `faces`).
using FieldFunction =
    std::function<EditModel::FieldSamples(const std::vector<Vec3>& points, const std::vector<int>& faces)>;
/// Scores `fields` on `mesh` (normalized, labelled) for `task`: 7 area-weighted samples a face.
absl::StatusOr<EditScores> ScoreFields(const Mesh& mesh, const BenchTask& task, const FieldFunction& fields);
/// ScoreFields on an edit model's own mesh and fields.
absl::StatusOr<EditScores> ScoreEdit(EditModel& model, const BenchTask& task);

/// BenchOptions::prior values: the committed tiny prior, or the task's oracle (the pipeline's
/// ceiling, coordinator/oracle_stage.h).
inline constexpr char kTinyPrior[] = "tiny";
inline constexpr char kOraclePrior[] = "oracle";

struct BenchOptions {
  std::string out;                 // table.md, table.csv, and one folder per (task, method)
  std::vector<BenchTask> tasks;
  std::vector<std::string> methods;  // names; empty = all
  std::vector<uint64_t> seeds;     // every (task, method) runs once per seed; empty = base.seed
  EditConfig base;                 // the edit settings every run starts from
  std::string prior = kTinyPrior;  // kTinyPrior (base's stages) or kOraclePrior
  bool keep_outputs = true;        // write each edit's files (result.glb, progress.png, ...)
  int jobs = 1;                    // edits run side by side, each with base.model.threads threads
  bool quiet = false;
};

/// Runs every (task, method), writes the tables and returns the Markdown table.
absl::StatusOr<std::string> RunEditBenchmark(const BenchOptions& options);

}  // namespace pb
