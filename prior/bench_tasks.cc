#include "prior/bench_tasks.h"

#include <algorithm>
#include <cctype>
#include <set>

#include "absl/strings/str_cat.h"
#include "common/structured_text.h"
#include "nlohmann/json.hpp"
#include "prior/prior_dataset.h"

namespace pb {
namespace {

using Json = nlohmann::json;

}  // namespace

const std::string& DefaultBenchTasksJson() {
  // Unseen creatures (seeds >= 1000000) and texture prompts held out of the prior's training.
  static const std::string text = R"({
  "tasks": [
    {"name": "tail-red",         "mesh_seed": 1000001, "part": "tail", "style": "red"},
    {"name": "head-blue",        "mesh_seed": 1000002, "part": "head", "style": "blue"},
    {"name": "legs-green",       "mesh_seed": 1000003, "part": "legs", "style": "green"},
    {"name": "body-purple-stripes", "mesh_seed": 1000004, "part": "body", "style": "purple striped"},
    {"name": "body-orange-dots", "mesh_seed": 1000005, "part": "body", "style": "orange dotted"},
    {"name": "body-blue-checker", "mesh_seed": 1000006, "part": "body", "style": "blue checkered"},
    {"name": "legs-red-stripes", "mesh_seed": 1000007, "part": "legs", "style": "red striped"},
    {"name": "head-black-checker", "mesh_seed": 1000008, "part": "head", "style": "black checkered"}
  ]
}
)";
  return text;
}

absl::StatusOr<std::vector<BenchTask>> ParseBenchTasks(const std::string& json_text, const std::string& source) {
  ASSIGN_OR_RETURN(const Json j, ParseJsonTextSorted(json_text, source));
  if (!j.is_object() || !j.contains("tasks") || !j["tasks"].is_array() || j["tasks"].empty())
    return absl::InvalidArgumentError(absl::StrCat(source, ": expected {\"tasks\": [ ... ]} with at least one task"));
  std::vector<BenchTask> tasks;
  std::set<std::string> names;
  const auto& parts = SemanticPartNames();
  for (size_t i = 0; i < j["tasks"].size(); ++i) {
    const Json& t = j["tasks"][i];
    const std::string where = absl::StrCat(source, ": tasks[", i, "]");
    if (!t.is_object()) return absl::InvalidArgumentError(absl::StrCat(where, ": expected an object"));
    for (const auto& [key, value] : t.items())
      if (key != "name" && key != "mesh_seed" && key != "part" && key != "style")
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": unknown key \"", key, "\" (valid: name, mesh_seed, part, style)"));
    BenchTask task;
    if (!t.contains("name") || !t["name"].is_string() || t["name"].get<std::string>().empty())
      return absl::InvalidArgumentError(absl::StrCat(where, ".name: expected a non-empty string"));
    task.name = t["name"].get<std::string>();
    for (char c : task.name)
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_'))
        return absl::InvalidArgumentError(absl::StrCat(where, ".name: only letters, digits, - and _ (a folder name)"));
    if (!names.insert(task.name).second)
      return absl::InvalidArgumentError(absl::StrCat(where, ".name: \"", task.name, "\" appears twice"));
    if (!t.contains("mesh_seed") || !t["mesh_seed"].is_number_unsigned())
      return absl::InvalidArgumentError(absl::StrCat(where, ".mesh_seed: expected an integer >= 0"));
    task.mesh_seed = t["mesh_seed"].get<uint64_t>();
    if (!t.contains("part") || !t["part"].is_string() ||
        std::find(parts.begin(), parts.end(), t["part"].get<std::string>()) == parts.end())
      return absl::InvalidArgumentError(absl::StrCat(where, ".part: expected one of body, head, legs, tail"));
    task.part = t["part"].get<std::string>();
    if (!t.contains("style") || !t["style"].is_string())
      return absl::InvalidArgumentError(absl::StrCat(where, ".style: expected a string such as \"blue striped\""));
    task.style = t["style"].get<std::string>();
    std::string colour;
    Pattern pattern;
    if (absl::Status st = ParseStyle(task.style, &colour, &pattern); !st.ok())
      return absl::InvalidArgumentError(absl::StrCat(where, ".", st.message()));
    tasks.push_back(task);
  }
  return tasks;
}

std::string TaskTexturePrompt(const BenchTask& task) {
  return absl::StrCat("a 3d render of a gray creature with ", task.style, " ", task.part);
}

}  // namespace pb
