#include "coordinator/internal/checkpoint_state.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/structured_text.h"

namespace pb {
namespace {

using Json = nlohmann::ordered_json;

// Reads one key at a time, so each error names the key it is about.
class StateReader {
 public:
  StateReader(const Json& root, std::string source) : root_(root), source_(std::move(source)) {}

  absl::Status Missing(const std::string& key) const { return Lost(key, "missing"); }
  absl::Status Lost(const std::string& key, const std::string& why) const {
    return absl::DataLossError(absl::StrCat(source_, ": ", key, ": ", why));
  }

  absl::StatusOr<const Json*> Get(const Json& parent, const std::string& name, const std::string& key) const {
    if (!parent.is_object() || !parent.contains(name)) return Missing(key);
    return &parent[name];
  }

  absl::StatusOr<double> Number(const Json& v, const std::string& key) const {
    if (!v.is_number()) return Lost(key, absl::StrCat("expected a number, got ", v.type_name()));
    const double d = v.get<double>();
    if (!std::isfinite(d) || d < 0) return Lost(key, absl::StrCat("expected a finite number >= 0, got ", v.dump()));
    return d;
  }

  absl::StatusOr<double> Number(const Json& parent, const std::string& name, const std::string& key) const {
    ASSIGN_OR_RETURN(const Json* v, Get(parent, name, key));
    return Number(*v, key);
  }

  absl::StatusOr<int> Integer(const Json& parent, const std::string& name, const std::string& key, int lo,
                              int hi) const {
    ASSIGN_OR_RETURN(const Json* v, Get(parent, name, key));
    if (!v->is_number_integer()) return Lost(key, absl::StrCat("expected an integer, got ", v->dump()));
    const bool fits = v->is_number_unsigned() ? v->get<uint64_t>() <= uint64_t(hi)
                                              : v->get<int64_t>() >= lo && v->get<int64_t>() <= hi;
    if (!fits) return Lost(key, absl::StrCat("expected an integer in [", lo, ", ", hi, "], got ", v->dump()));
    return v->get<int>();
  }

  const Json& root() const { return root_; }

 private:
  const Json& root_;
  const std::string source_;
};

}  // namespace

absl::StatusOr<CheckpointState> ParseCheckpointState(const std::string& text, const std::string& source) {
  auto parsed = ParseJsonText(text, source);
  if (!parsed.ok()) return absl::DataLossError(parsed.status().message());
  const Json& j = *parsed;
  StateReader r(j, source);
  if (!j.is_object()) return r.Lost("state", "expected a JSON object");
  CheckpointState s;
  ASSIGN_OR_RETURN(s.step, r.Integer(j, "step", "step", 0, std::numeric_limits<int>::max()));

  ASSIGN_OR_RETURN(const Json* model, r.Get(j, "model", "model"));
  const std::string expected_model = absl::StrCat("model-", s.step, ".pt");
  // Only the name WriteCheckpoint gives: nothing outside checkpoint/ can be named.
  if (!model->is_string() || model->get<std::string>() != expected_model)
    return r.Lost("model", absl::StrCat("expected \"", expected_model, "\" (the model file of step ", s.step, "), got ",
                                        model->dump(-1, ' ', false, Json::error_handler_t::replace)));
  s.model_file = expected_model;

  ASSIGN_OR_RETURN(const Json* losses, r.Get(j, "losses", "losses"));
  if (!losses->is_array() || losses->empty() || losses->size() > 8)
    return r.Lost("losses", "expected a list of 1 to 8 stages");
  for (size_t i = 0; i < losses->size(); ++i) {
    const std::string key = absl::StrCat("losses[", i, "]");
    const Json& l = (*losses)[i];
    if (!l.is_array() || l.size() != 3)
      return r.Lost(key, absl::StrCat("expected 3 numbers (localization, texture, background), got ",
                                      l.is_array() ? absl::StrCat(l.size()) : std::string(l.type_name())));
    std::array<double, 3> v{};
    for (size_t b = 0; b < 3; ++b) {
      if (l[b].is_null()) continue;  // a NaN loss is written as null: reporting only, read as 0
      if (!l[b].is_number() || !std::isfinite(l[b].get<double>()))
        return r.Lost(absl::StrCat(key, "[", b, "]"), absl::StrCat("expected a finite number, got ", l[b].dump()));
      v[b] = l[b].get<double>();
    }
    s.losses.push_back(v);
  }
  ASSIGN_OR_RETURN(const Json* grad_norm, r.Get(j, "grad_norm", "grad_norm"));
  if (!grad_norm->is_null()) {  // null: a NaN norm, reporting only
    ASSIGN_OR_RETURN(s.grad_norm, r.Number(*grad_norm, "grad_norm"));
  }

  ASSIGN_OR_RETURN(const Json* timings, r.Get(j, "timings", "timings"));
  ASSIGN_OR_RETURN(s.render_seconds, r.Number(*timings, "render", "timings.render"));
  ASSIGN_OR_RETURN(s.apply_seconds, r.Number(*timings, "apply", "timings.apply"));
  ASSIGN_OR_RETURN(s.checkpoint_seconds, r.Number(*timings, "checkpoint", "timings.checkpoint"));
  ASSIGN_OR_RETURN(s.snapshot_seconds, r.Number(*timings, "snapshot", "timings.snapshot"));
  ASSIGN_OR_RETURN(const Json* stage, r.Get(*timings, "stage", "timings.stage"));
  if (!stage->is_array() || stage->empty() || stage->size() > 8)
    return r.Lost("timings.stage", "expected a list of 1 to 8 numbers, one per stage");
  if (stage->size() != s.losses.size())
    return r.Lost("timings.stage", absl::StrCat(stage->size(), " numbers, but losses has ", s.losses.size(),
                                                " stages (one time per stage)"));
  for (size_t i = 0; i < stage->size(); ++i) {
    ASSIGN_OR_RETURN(const double v, r.Number((*stage)[i], absl::StrCat("timings.stage[", i, "]")));
    s.stage_seconds.push_back(v);
  }
  ASSIGN_OR_RETURN(s.snapshot_rows, r.Integer(j, "snapshot_rows", "snapshot_rows", 0, kMaxSnapshotRows));
  ASSIGN_OR_RETURN(const Json* config, r.Get(j, "config", "config"));
  if (!config->is_object()) return r.Lost("config", "expected the edit's config (a JSON object)");
  s.config_json = config->dump();
  return s;
}

absl::Status CheckCheckpointFitsEdit(const CheckpointState& state, int stages, int total_steps,
                                     const std::string& source) {
  if (int(state.losses.size()) != stages)
    return absl::DataLossError(absl::StrCat(source, ": losses: ", state.losses.size(), " stages, but the edit has ",
                                            stages));
  if (int(state.stage_seconds.size()) != stages)
    return absl::DataLossError(absl::StrCat(source, ": timings.stage: ", state.stage_seconds.size(),
                                            " stages, but the edit has ", stages));
  if (state.step > total_steps)
    return absl::DataLossError(
        absl::StrCat(source, ": step: ", state.step, " is past the edit's ", total_steps, " steps"));
  return absl::OkStatus();
}

std::string CheckpointStateToJson(const CheckpointState& s) {
  Json losses = Json::array();
  for (const auto& l : s.losses) losses.push_back({l[0], l[1], l[2]});
  Json config = Json::parse(s.config_json.empty() ? "{}" : s.config_json);
  Json j{{"step", s.step},
         {"losses", losses},
         {"grad_norm", s.grad_norm},
         {"timings",
          {{"render", s.render_seconds},
           {"stage", s.stage_seconds},
           {"apply", s.apply_seconds},
           {"checkpoint", s.checkpoint_seconds},
           {"snapshot", s.snapshot_seconds}}},
         {"snapshot_rows", s.snapshot_rows},
         {"model", s.model_file},
         {"config", config}};
  return j.dump(2, ' ', false, Json::error_handler_t::replace);
}

}  // namespace pb
