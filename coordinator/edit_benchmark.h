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
#include "coordinator/bench_tasks.h"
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

struct BenchOptions {
  std::string out;                 // table.md, table.csv, and one folder per (task, method)
  std::vector<BenchTask> tasks;
  std::vector<std::string> methods;  // names; empty = all
  EditConfig base;                 // the edit settings every run starts from
  bool keep_outputs = true;        // write each edit's files (result.glb, progress.png, ...)
  int jobs = 1;                    // edits run side by side, each with base.model.threads threads
  bool quiet = false;
};

/// Runs every (task, method), writes the tables and returns the Markdown table.
absl::StatusOr<std::string> RunEditBenchmark(const BenchOptions& options);

}  // namespace pb
