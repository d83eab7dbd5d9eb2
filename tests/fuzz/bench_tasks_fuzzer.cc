// A bench-edits task list (JSON): ParseBenchTasks. Checks: errors are InvalidArgument and name
// the source; accepted tasks have non-empty, distinct, folder-safe names.
#include <cctype>
#include <set>

#include "prior/bench_tasks.h"
#include "tests/fuzz/fuzz_support.h"

using pb::fuzz::Require;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::StatusOr<std::vector<pb::BenchTask>> tasks = pb::ParseBenchTasks(pb::fuzz::AsString(data, size), "tasks.json");
  if (!tasks.ok()) {
    Require(tasks.status().code() == absl::StatusCode::kInvalidArgument, "ParseBenchTasks: not InvalidArgument");
    Require(tasks.status().message().find("tasks.json") != std::string::npos, "an error does not name the file");
    return 0;
  }
  Require(!tasks->empty(), "an accepted list has no task");
  std::set<std::string> names;
  for (const pb::BenchTask& task : *tasks) {
    Require(!task.name.empty() && names.insert(task.name).second, "task names are empty or repeated");
    for (char c : task.name)
      Require(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_', "a task name is not folder-safe");
  }
  return 0;
}
