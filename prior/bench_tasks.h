/** @file bench_tasks.h
 *  @brief The held-out local-edit tasks of `paintbrush bench-edits` and the parser of their
 *  JSON list (apart from the benchmark runner so that it builds and fuzzes without torch). */
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"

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

}  // namespace pb
