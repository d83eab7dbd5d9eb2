#include "coordinator/edit_config.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/atomic_file.h"
#include "common/structured_text.h"

namespace pb {
namespace {

using Json = nlohmann::ordered_json;

template <typename E>
struct EnumName {
  E value;
  const char* name;
};

constexpr EnumName<OutputActivation> kActivations[] = {
    {OutputActivation::kSigmoid, "sigmoid"}, {OutputActivation::kClamp, "clamp"}, {OutputActivation::kTanh, "tanh"}};
constexpr EnumName<FieldEncoding> kEncodings[] = {{FieldEncoding::kFourier, "fourier"},
                                                 {FieldEncoding::kHashGrid, "hashgrid"}};
constexpr EnumName<SamplingMode> kSampling[] = {{SamplingMode::kSurface, "surface"}, {SamplingMode::kTexel, "texel"}};
constexpr EnumName<AtlasMode> kAtlas[] = {{AtlasMode::kAuto, "auto"}, {AtlasMode::kAlways, "always"}, {AtlasMode::kNever, "never"}};
constexpr EnumName<StageSelection> kStages[] = {
    {StageSelection::kCascade, "csd"}, {StageSelection::kStage1Only, "stage1"}, {StageSelection::kStage2Only, "stage2"}};
constexpr EnumName<Composition> kCompositions[] = {{Composition::kSimultaneous, "simultaneous"},
                                                   {Composition::kInSeries, "in_series"},
                                                   {Composition::kIndependent, "independent"}};
constexpr EnumName<TimestepWeighting> kWeightings[] = {{TimestepWeighting::kOneMinusAlphaBar, "1-alphas_cumprod"},
                                                       {TimestepWeighting::kUniform, "uniform"}};

template <typename E, size_t N>
const char* NameOf(const EnumName<E> (&table)[N], E v) {
  for (const auto& e : table)
    if (e.value == v) return e.name;
  return "?";
}

template <typename E, size_t N>
absl::Status ParseEnum(const EnumName<E> (&table)[N], const std::string& key, const std::string& text, E& out) {
  std::vector<std::string> names;
  for (const auto& e : table) {
    if (text == e.name) {
      out = e.value;
      return absl::OkStatus();
    }
    names.push_back(absl::StrCat("\"", e.name, "\""));
  }
  return absl::InvalidArgumentError(
      absl::StrCat(key, ": unknown value \"", text, "\"; expected one of ", absl::StrJoin(names, ", ")));
}

Json FieldToJson(const FieldConfig& f) {
  const HashGridConfig& h = f.hashgrid;
  return Json{{"encoding", NameOf(kEncodings, f.encoding)},
              {"fourier_features", f.fourier_features}, {"sigma", f.sigma}, {"width", f.width},
              {"depth", f.depth}, {"activation", NameOf(kActivations, f.activation)},
              {"hashgrid",
               {{"levels", h.levels}, {"log2_table_size", h.log2_table_size},
                {"features_per_level", h.features_per_level}, {"base_resolution", h.base_resolution},
                {"finest_resolution", h.finest_resolution}, {"width", h.width}, {"depth", h.depth}}}};
}

Json ToJson(const EditConfig& c) {
  Json lambdas = Json::array();
  for (const LambdaRamp& l : c.lambdas) lambdas.push_back({l.start, l.end});
  const ModelConfig& m = c.model;
  return Json{
      {"mesh", c.mesh},
      {"mesh_limits", {{"max_faces", c.mesh_limits.max_faces}, {"max_file_bytes", c.mesh_limits.max_file_bytes}}},
      {"object", c.prompt.object},
      {"edit", c.prompt.edit},
      {"style", c.prompt.style},
      {"prefix", c.prompt.prefix},
      {"prompts",
       {{"localization", c.prompt.localization}, {"texture", c.prompt.texture}, {"background", c.prompt.background}}},
      {"steps", c.steps},
      {"seed", c.seed},
      {"views", c.views},
      {"checkpoint_every", c.checkpoint_every},
      {"snapshots", c.snapshots},
      {"export", {{"resolution", c.export_resolution}, {"threshold", c.export_options.threshold},
                  {"dilate_texels", c.export_options.dilate_texels}, {"glb", c.export_options.write_glb}}},
      {"fields",
       {{"localization", FieldToJson(m.localization)}, {"texture", FieldToJson(m.texture)},
        {"background", FieldToJson(m.background)}}},
      {"render",
       {{"sampling", NameOf(kSampling, m.sampling)}, {"texture_resolution", m.texture_resolution},
        {"supersample", m.supersample}, {"chunk_points", m.chunk_points},
        {"shade_localization", m.shade_localization},
        {"highlight", {m.highlight.x, m.highlight.y, m.highlight.z}}, {"gray", {m.gray.x, m.gray.y, m.gray.z}},
        {"atlas", NameOf(kAtlas, m.atlas_mode)}, {"atlas_gutter_texels", m.atlas.gutter_texels},
        {"normalize", m.normalize.enabled}, {"normalize_scale", m.normalize.scale},
        {"normalize_offset", {m.normalize.offset.x, m.normalize.offset.y, m.normalize.offset.z}},
        {"threads", m.threads}}},
      {"cameras",
       {{"radius", {c.cameras.radius_min, c.cameras.radius_max}},
        {"elevation", {c.cameras.elevation_min, c.cameras.elevation_max}},
        {"azimuth", {c.cameras.azimuth_min, c.cameras.azimuth_max}},
        {"azimuth_offset", c.cameras.azimuth_offset},
        {"fov_y", c.cameras.fov_y_deg}}},
      {"optim", {{"learning_rate", m.learning_rate}}},
      {"guidance",
       {{"scorer", c.scorer}, {"stage_addresses", c.stage_addresses}, {"stage_types", c.stage_types},
        {"stage_params", c.stage_params},
        {"stage_resolutions", c.stage_resolutions},
        {"schedule", c.schedule}, {"stages", NameOf(kStages, c.stages)}, {"lambdas", lambdas},
        {"guidance_scale", c.guidance_scale},
        {"t_range", {c.distillation.t_min, c.distillation.t_max}},
        {"s_range", {c.distillation.s_min, c.distillation.s_max}},
        {"weighting", NameOf(kWeightings, c.distillation.weighting)},
        {"nan_to_num", c.distillation.nan_to_num}, {"grad_clip", c.distillation.grad_clip},
        {"anneal_after", c.distillation.anneal_after}, {"anneal_t_max", c.distillation.anneal_t_max},
        {"branch_weights", c.branch_weights}}},
      {"ablation",
       {{"composition", NameOf(kCompositions, c.composition)}, {"background_branch", m.background_branch},
        {"background_from_texture", m.background_from_texture}}},
  };
}

// FromJson's parts; each reads back a JSON whose shape was already checked against ToJson's.
absl::Status Vec3FromJson(const Json& a, const std::string& key, Vec3& out) {
  if (!a.is_array() || a.size() != 3) return absl::InvalidArgumentError(absl::StrCat(key, ": expected [x, y, z]"));
  out = {a[0], a[1], a[2]};
  return absl::OkStatus();
}

template <typename T>
absl::Status PairFromJson(const Json& a, const std::string& key, T& lo, T& hi) {
  if (!a.is_array() || a.size() != 2) return absl::InvalidArgumentError(absl::StrCat(key, ": expected [min, max]"));
  a[0].get_to(lo);
  a[1].get_to(hi);
  return absl::OkStatus();
}

// mesh, prompt, run length and export.
void JobFromJson(const Json& j, EditConfig& c) {
  c.mesh = j["mesh"];
  c.mesh_limits.max_faces = j["mesh_limits"]["max_faces"];
  c.mesh_limits.max_file_bytes = j["mesh_limits"]["max_file_bytes"];
  c.prompt.object = j["object"];
  c.prompt.edit = j["edit"];
  c.prompt.style = j["style"];
  c.prompt.prefix = j["prefix"];
  c.prompt.localization = j["prompts"]["localization"];
  c.prompt.texture = j["prompts"]["texture"];
  c.prompt.background = j["prompts"]["background"];
  c.steps = j["steps"];
  c.seed = j["seed"];
  c.views = j["views"];
  c.checkpoint_every = j["checkpoint_every"];
  c.snapshots = j["snapshots"];
  c.export_resolution = j["export"]["resolution"];
  c.export_options.threshold = j["export"]["threshold"];
  c.export_options.dilate_texels = j["export"]["dilate_texels"];
  c.export_options.write_glb = j["export"]["glb"];
}

absl::Status FieldFromJson(const Json& fj, const std::string& name, FieldConfig& f) {
  f.fourier_features = fj["fourier_features"];
  f.sigma = fj["sigma"];
  f.width = fj["width"];
  f.depth = fj["depth"];
  RETURN_IF_ERROR(ParseEnum(kActivations, absl::StrCat("fields.", name, ".activation"), fj["activation"], f.activation));
  RETURN_IF_ERROR(ParseEnum(kEncodings, absl::StrCat("fields.", name, ".encoding"), fj["encoding"], f.encoding));
  const Json& hj = fj["hashgrid"];
  HashGridConfig& h = f.hashgrid;
  h.levels = hj["levels"];
  h.log2_table_size = hj["log2_table_size"];
  h.features_per_level = hj["features_per_level"];
  h.base_resolution = hj["base_resolution"];
  h.finest_resolution = hj["finest_resolution"];
  h.width = hj["width"];
  h.depth = hj["depth"];
  return absl::OkStatus();
}

absl::Status RenderFromJson(const Json& r, ModelConfig& m) {
  RETURN_IF_ERROR(ParseEnum(kSampling, "render.sampling", r["sampling"], m.sampling));
  m.texture_resolution = r["texture_resolution"];
  m.supersample = r["supersample"];
  m.chunk_points = r["chunk_points"];
  m.shade_localization = r["shade_localization"];
  RETURN_IF_ERROR(Vec3FromJson(r["highlight"], "render.highlight", m.highlight));
  RETURN_IF_ERROR(Vec3FromJson(r["gray"], "render.gray", m.gray));
  RETURN_IF_ERROR(ParseEnum(kAtlas, "render.atlas", r["atlas"], m.atlas_mode));
  m.atlas.gutter_texels = r["atlas_gutter_texels"];
  m.normalize.enabled = r["normalize"];
  m.normalize.scale = r["normalize_scale"];
  RETURN_IF_ERROR(Vec3FromJson(r["normalize_offset"], "render.normalize_offset", m.normalize.offset));
  m.threads = r["threads"];
  return absl::OkStatus();
}

absl::Status CamerasFromJson(const Json& cam, CameraSampling& cameras) {
  RETURN_IF_ERROR(PairFromJson(cam["radius"], "cameras.radius", cameras.radius_min, cameras.radius_max));
  RETURN_IF_ERROR(PairFromJson(cam["elevation"], "cameras.elevation", cameras.elevation_min, cameras.elevation_max));
  RETURN_IF_ERROR(PairFromJson(cam["azimuth"], "cameras.azimuth", cameras.azimuth_min, cameras.azimuth_max));
  cameras.azimuth_offset = cam["azimuth_offset"];
  cameras.fov_y_deg = cam["fov_y"];
  return absl::OkStatus();
}

// The scorers, the cascade and score distillation's settings.
absl::Status GuidanceFromJson(const Json& g, EditConfig& c) {
  c.scorer = g["scorer"];
  c.stage_types = g["stage_types"].get<std::vector<std::string>>();
  c.stage_addresses = g["stage_addresses"].get<std::vector<std::string>>();
  c.stage_params.clear();
  for (size_t i = 0; i < g["stage_params"].size(); ++i) {
    std::map<std::string, std::string> params;
    for (const auto& [key, value] : g["stage_params"][i].items()) {
      if (value.is_object() || value.is_array() || value.is_null())
        return absl::InvalidArgumentError(
            absl::StrCat("guidance.stage_params[", i, "].", key, ": expected a string or a number"));
      params[key] = value.is_string() ? value.get<std::string>() : value.dump();
    }
    c.stage_params.push_back(std::move(params));
  }
  c.stage_resolutions = g["stage_resolutions"].get<std::vector<int>>();
  c.schedule = g["schedule"];
  RETURN_IF_ERROR(ParseEnum(kStages, "guidance.stages", g["stages"], c.stages));
  c.lambdas.clear();
  for (size_t i = 0; i < g["lambdas"].size(); ++i) {
    LambdaRamp l;
    RETURN_IF_ERROR(PairFromJson(g["lambdas"][i], absl::StrCat("guidance.lambdas[", i, "]"), l.start, l.end));
    c.lambdas.push_back(l);
  }
  c.guidance_scale = g["guidance_scale"];
  RETURN_IF_ERROR(PairFromJson(g["t_range"], "guidance.t_range", c.distillation.t_min, c.distillation.t_max));
  RETURN_IF_ERROR(PairFromJson(g["s_range"], "guidance.s_range", c.distillation.s_min, c.distillation.s_max));
  RETURN_IF_ERROR(ParseEnum(kWeightings, "guidance.weighting", g["weighting"], c.distillation.weighting));
  c.distillation.nan_to_num = g["nan_to_num"];
  c.distillation.grad_clip = g["grad_clip"];
  c.distillation.anneal_after = g["anneal_after"];
  c.distillation.anneal_t_max = g["anneal_t_max"];
  c.branch_weights.clear();
  for (size_t i = 0; i < g["branch_weights"].size(); ++i) {
    const Json& w = g["branch_weights"][i];
    if (w.size() != 3)
      return absl::InvalidArgumentError(absl::StrCat("guidance.branch_weights[", i, "]: expected 3 numbers (localization, texture, background), got ", w.size()));
    c.branch_weights.push_back({w[0].get<double>(), w[1].get<double>(), w[2].get<double>()});
  }
  return absl::OkStatus();
}

absl::Status FromJson(const Json& j, EditConfig& c) {
  ModelConfig& m = c.model;
  JobFromJson(j, c);
  const std::pair<const char*, FieldConfig*> fields[] = {
      {"localization", &m.localization}, {"texture", &m.texture}, {"background", &m.background}};
  for (const auto& [name, f] : fields) RETURN_IF_ERROR(FieldFromJson(j["fields"][name], name, *f));
  RETURN_IF_ERROR(RenderFromJson(j["render"], m));
  RETURN_IF_ERROR(CamerasFromJson(j["cameras"], c.cameras));
  m.learning_rate = j["optim"]["learning_rate"];
  RETURN_IF_ERROR(GuidanceFromJson(j["guidance"], c));
  const Json& a = j["ablation"];
  RETURN_IF_ERROR(ParseEnum(kCompositions, "ablation.composition", a["composition"], c.composition));
  m.background_branch = a["background_branch"];
  m.background_from_texture = a["background_from_texture"];
  return absl::OkStatus();
}

const char* TypeName(const Json& v) {
  if (v.is_boolean()) return "a boolean";
  if (v.is_number_integer()) return "an integer";
  if (v.is_number()) return "a number";
  if (v.is_string()) return "a string";
  if (v.is_array()) return "a list";
  if (v.is_object()) return "a mapping";
  return "null";
}

// Checks that `in` may replace a value shaped like `shape` (same kind, integers where integers
// are expected); list elements are checked one by one against the shape's first element.
absl::Status CheckShape(const Json& shape, const Json& in, const std::string& key) {
  auto mismatch = [&](const char* expected) {
    return absl::InvalidArgumentError(absl::StrCat(key, ": expected ", expected, ", got ", TypeName(in)));
  };
  if (shape.is_number_unsigned()) {
    if (in.is_number_unsigned()) return absl::OkStatus();
    if (!in.is_number_integer()) return mismatch("a non-negative integer");
    if (in.get<int64_t>() < 0)
      return absl::InvalidArgumentError(absl::StrCat(key, ": expected a non-negative integer, got ", in.dump()));
    return absl::OkStatus();
  }
  if (shape.is_number_integer()) {
    if (!in.is_number_integer()) return mismatch("an integer");
    // Every signed integer of EditConfig is an int.
    const bool fits = in.is_number_unsigned() ? in.get<uint64_t>() <= uint64_t(std::numeric_limits<int>::max())
                                              : in.get<int64_t>() >= std::numeric_limits<int>::min() &&
                                                    in.get<int64_t>() <= std::numeric_limits<int>::max();
    if (!fits) return absl::InvalidArgumentError(absl::StrCat(key, ": ", in.dump(), " is out of the integer range"));
    return absl::OkStatus();
  }
  if (shape.is_number()) return in.is_number() ? absl::OkStatus() : mismatch("a number");
  if (shape.is_array()) {
    if (!in.is_array()) return mismatch("a list");
    for (size_t i = 0; i < in.size() && !shape.empty(); ++i)
      RETURN_IF_ERROR(CheckShape(shape[0], in[i], absl::StrCat(key, "[", i, "]")));
    return absl::OkStatus();
  }
  return shape.type() == in.type() ? absl::OkStatus() : mismatch(TypeName(shape));
}

// Merges `in` into `def`, key by key; `shape` has the same keys as `def` and a non-empty
// example of every list, so the element types of lists that are empty in `def` are known.
absl::Status StrictMerge(Json& def, const Json& in, const Json& shape, const std::string& path) {
  if (!in.is_object())
    return absl::InvalidArgumentError(absl::StrCat(path.empty() ? "config" : path, ": expected a mapping"));
  for (auto it = in.begin(); it != in.end(); ++it) {
    const std::string key = path.empty() ? it.key() : absl::StrCat(path, ".", it.key());
    if (!shape.contains(it.key())) {
      std::vector<std::string> known;
      for (auto d = shape.begin(); d != shape.end(); ++d) known.push_back(d.key());
      return absl::InvalidArgumentError(
          absl::StrCat(key, ": unknown key; known keys here: ", absl::StrJoin(known, ", ")));
    }
    const Json& slot_shape = shape[it.key()];
    if (slot_shape.is_object()) {
      RETURN_IF_ERROR(StrictMerge(def[it.key()], it.value(), slot_shape, key));
    } else {
      RETURN_IF_ERROR(CheckShape(slot_shape, it.value(), key));
      def[it.key()] = it.value();
    }
  }
  return absl::OkStatus();
}

// The schema MergeEditConfig checks against: the defaults, with an example for each list that
// is empty by default.
const Json& ConfigShape() {
  static const Json* shape = [] {
    EditConfig example;
    example.stage_types = {"mock"};
    example.stage_params = {{}};
    example.stage_addresses = {"127.0.0.1:50051"};
    example.branch_weights = {{1.0, 1.0, 1.0}};
    return new Json(ToJson(example));
  }();
  return *shape;
}

}  // namespace

const char* StageSelectionName(StageSelection s) { return NameOf(kStages, s); }
const char* CompositionName(Composition c) { return NameOf(kCompositions, c); }

namespace {

// Hash-grid fields (Instant-NGP's 16 levels of 2 features, 2^16 entries a level, a 64-wide MLP of
// two hidden layers) from 16 to 2048 cells across the mesh's cube. Each field has 2.1M
// parameters, 5x the authors' Fourier field, and its finest cell is 1/2048 of the object where
// the authors' highest frequencies (sigma 24, 3 sd) resolve about 1/150.
void UseHashGridFields(EditConfig& c) {
  for (FieldConfig* f : {&c.model.localization, &c.model.texture, &c.model.background}) {
    f->encoding = FieldEncoding::kHashGrid;
    f->hashgrid = HashGridConfig{};
  }
  // Instant-NGP's rate: a table entry is touched by few points a step.
  c.model.learning_rate = 1e-2;
}

}  // namespace

absl::Status ApplyPreset(const std::string& name, EditConfig& c) {
  if (name == "paper") return absl::OkStatus();
  if (name == "paper-hashgrid") {
    UseHashGridFields(c);
    return absl::OkStatus();
  }
  if (name == "tiny-hashgrid") {
    RETURN_IF_ERROR(ApplyPreset("tiny", c));
    UseHashGridFields(c);
    // 64^2 renders: a 512-cell finest level and 2^14 entries a level (1.5M parameters in all).
    for (FieldConfig* f : {&c.model.localization, &c.model.texture, &c.model.background}) {
      f->hashgrid.log2_table_size = 14;
      f->hashgrid.finest_resolution = 512;
    }
    return absl::OkStatus();
  }
  if (name == "tiny") {
    // The fast fields against the project's own prior (scorer type tiny): 16^2 and 64^2 stages.
    RETURN_IF_ERROR(ApplyPreset("fast", c));
    c.scorer = "tiny";
    c.stage_resolutions = {16, 64};
    // Chosen on validation tasks apart from bench-edits (bench/validation_tasks.json) for the
    // committed v2 prior: 30 localized better than 99 on every task tried (docs/tiny-prior.md).
    c.guidance_scale = 30;
    // Its stage 2 learned to read the low-resolution image noised at s < 400 (prior.json augment_max).
    c.distillation.s_max = 380;
    // lambda_2 ramps 0 -> 0.2, not the paper's 0.8: a 64^2 stage-2 gradient reaches each surface
    // point with 16 times the weight of the 16^2 stage-1 one, and this small stage 2 is the noisier
    // of the two. Chosen on validation tasks apart from bench-edits (docs/benchmark.md).
    c.lambdas = {{1.0, 1.0}, {0.0, 0.2}};
    // The authors' anneal_t (t <= 500 from half the run on): with the v5 prior the masks stop
    // spilling off the body (validation, two seeds, docs/tiny-prior.md).
    c.distillation.anneal_after = 0.5;
    c.distillation.anneal_t_max = 500;
    c.steps = 400;
    c.checkpoint_every = 100;
    c.export_resolution = 256;
    return absl::OkStatus();
  }
  if (name != "fast")
    return absl::InvalidArgumentError(absl::StrCat("unknown preset \"", name, "\"; expected paper, paper-hashgrid, fast, tiny or tiny-hashgrid"));
  // Narrow fields and small renders: seconds per step on two CPU cores instead of minutes.
  // Lower Fourier frequencies too: with ~20k supervised points a step, sigma 12/24 fields stay
  // speckled for thousands of steps.
  for (FieldConfig* f : {&c.model.localization, &c.model.texture, &c.model.background}) {
    f->width = 64;
    f->fourier_features = 64;
    f->sigma = 6;
  }
  c.model.localization.sigma = 3;
  c.stage_resolutions = {32, 128};
  c.steps = 300;
  c.checkpoint_every = 50;
  c.export_resolution = 512;
  c.model.texture_resolution = 256;
  c.model.learning_rate = 1e-3;
  c.lambdas = {{1.0, 1.0}, {0.0, 0.8}};
  return absl::OkStatus();
}

// Never throws: strings are checked for UTF-8 at entry, and anything that slipped past is
// written with U+FFFD rather than aborting after an edit's whole optimization.
std::string EditConfigToJson(const EditConfig& config, int indent) {
  return ToJson(config).dump(indent, ' ', false, Json::error_handler_t::replace);
}

absl::Status MergeEditConfig(const std::string& text, const std::string& source, EditConfig& config) {
  ASSIGN_OR_RETURN(const Json in, ParseJsonOrYamlText(text, source));
  Json merged = ToJson(config);
  absl::Status st = StrictMerge(merged, in, ConfigShape(), "");
  if (!st.ok()) return absl::InvalidArgumentError(absl::StrCat(source, ": ", st.message()));
  // Into a copy, so a failed merge leaves `config` as it was.
  EditConfig result = config;
  try {
    st = FromJson(merged, result);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", e.what()));
  }
  if (!st.ok()) return absl::InvalidArgumentError(absl::StrCat(source, ": ", st.message()));
  config = std::move(result);
  return absl::OkStatus();
}

absl::Status LoadEditConfigFile(const std::string& path, EditConfig& config) {
  ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  return MergeEditConfig(text, path, config);
}

ModelConfig ModelConfigFor(const EditConfig& config, std::vector<int> stage_resolutions) {
  ModelConfig model = config.model;
  model.seed = config.seed;
  model.stage_resolutions = std::move(stage_resolutions);
  if (config.composition == Composition::kIndependent) model.texture_masking = TextureMasking::kUnmasked;
  return model;
}

absl::StatusOr<ModelSpec> DecodeModelSpec(const std::string& text, const std::string& source) {
  EditConfig config;
  RETURN_IF_ERROR(MergeEditConfig(text, source, config));
  if (absl::Status valid = ValidateEditConfig(config); !valid.ok())
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", valid.message()));
  ModelSpec spec;
  spec.mesh = config.mesh;
  spec.mesh_limits = config.mesh_limits;
  spec.model = ModelConfigFor(config, config.stage_resolutions);
  spec.views = config.views;
  return spec;
}

absl::Status CheckEditMemory(const EditConfig& config, int64_t budget_bytes, const std::string& budget_name) {
  // The process itself (torch, gRPC, the mesh) comes on top of the edit's own estimate.
  constexpr int64_t kProcessBytes = int64_t(512) << 20;
  const int64_t estimate =
      EstimateEditBytes(ModelConfigFor(config, config.stage_resolutions), config.views) + kProcessBytes;
  if (estimate <= budget_bytes) return absl::OkStatus();
  auto mib = [](int64_t b) { return (b + (1 << 20) - 1) >> 20; };
  return absl::ResourceExhaustedError(absl::StrCat(
      "this edit needs an estimated ", mib(estimate), " MiB (",
      config.model.texture.encoding == FieldEncoding::kHashGrid
          ? absl::StrCat("hash-grid fields of 2^", config.model.texture.hashgrid.log2_table_size, " entries a level")
          : absl::StrCat("Fourier fields ", config.model.texture.width, " wide"),
      ", ", ChunkPoints(ModelConfigFor(config, config.stage_resolutions)), " points a chunk, ",
      config.views, " views at ", config.stage_resolutions.back(), " px), over the memory budget of ",
      mib(budget_bytes), " MiB (", budget_name, "); use --preset tiny or paper-hashgrid, fewer views, smaller "
      "render.chunk_points, smaller fields or smaller stage resolutions"));
}

namespace {

template <typename... Parts>
absl::Status Bad(const Parts&... parts) {
  return absl::InvalidArgumentError(absl::StrCat(parts...));
}

absl::Status InRange(const std::string& key, int64_t v, Range r) {
  if (v < r.lo || v > r.hi) return Bad(key, ": must be in [", r.lo, ", ", r.hi, "], got ", v);
  return absl::OkStatus();
}

absl::Status InRange(const std::string& key, double v, double lo, double hi) {
  if (!(v >= lo && v <= hi)) return Bad(key, ": must be a number in [", lo, ", ", hi, "], got ", v);
  return absl::OkStatus();
}

absl::Status CheckField(const FieldConfig& f, const std::string& name) {
  const std::string key = absl::StrCat("fields.", name);
  RETURN_IF_ERROR(InRange(key + ".fourier_features", f.fourier_features, config_range::kFourierFeatures));
  RETURN_IF_ERROR(InRange(key + ".width", f.width, config_range::kFieldWidth));
  RETURN_IF_ERROR(InRange(key + ".depth", f.depth, config_range::kFieldDepth));
  RETURN_IF_ERROR(InRange(key + ".sigma", f.sigma, 1e-6, 1e4));
  const HashGridConfig& h = f.hashgrid;
  const std::string hk = key + ".hashgrid";
  RETURN_IF_ERROR(InRange(hk + ".levels", h.levels, config_range::kHashLevels));
  RETURN_IF_ERROR(InRange(hk + ".log2_table_size", h.log2_table_size, config_range::kHashLog2TableSize));
  RETURN_IF_ERROR(InRange(hk + ".features_per_level", h.features_per_level, config_range::kHashFeaturesPerLevel));
  if ((h.features_per_level & (h.features_per_level - 1)) != 0)
    return Bad(hk, ".features_per_level: must be 1, 2, 4 or 8, got ", h.features_per_level);
  RETURN_IF_ERROR(InRange(hk + ".base_resolution", h.base_resolution, config_range::kHashResolution));
  RETURN_IF_ERROR(InRange(hk + ".finest_resolution", h.finest_resolution, config_range::kHashResolution));
  if (h.finest_resolution < h.base_resolution)
    return Bad(hk, ".finest_resolution: must be >= base_resolution (", h.base_resolution, "), got ", h.finest_resolution);
  RETURN_IF_ERROR(InRange(hk + ".width", h.width, config_range::kFieldWidth));
  return InRange(hk + ".depth", h.depth, config_range::kFieldDepth);
}

absl::Status CheckColour(const std::string& key, const Vec3& v) {
  for (float x : {v.x, v.y, v.z})
    if (!(x >= 0 && x <= 1)) return Bad(key, ": each channel must be in [0, 1], got ", x);
  return absl::OkStatus();
}

// Every string of the config, by key: all must be UTF-8 (JSON and logs need it).
absl::Status CheckStrings(const EditConfig& c) {
  const std::pair<const char*, const std::string*> strings[] = {
      {"mesh", &c.mesh},
      {"object", &c.prompt.object},
      {"edit", &c.prompt.edit},
      {"style", &c.prompt.style},
      {"prefix", &c.prompt.prefix},
      {"prompts.localization", &c.prompt.localization},
      {"prompts.texture", &c.prompt.texture},
      {"prompts.background", &c.prompt.background},
      {"guidance.scorer", &c.scorer},
      {"guidance.schedule", &c.schedule}};
  for (const auto& [key, value] : strings) RETURN_IF_ERROR(CheckUtf8(*value, key));
  for (size_t i = 0; i < c.stage_types.size(); ++i)
    RETURN_IF_ERROR(CheckUtf8(c.stage_types[i], absl::StrCat("guidance.stage_types[", i, "]")));
  for (size_t i = 0; i < c.stage_addresses.size(); ++i)
    RETURN_IF_ERROR(CheckUtf8(c.stage_addresses[i], absl::StrCat("guidance.stage_addresses[", i, "]")));
  for (size_t i = 0; i < c.stage_params.size(); ++i)
    for (const auto& [k, v] : c.stage_params[i]) {
      RETURN_IF_ERROR(CheckUtf8(k, absl::StrCat("guidance.stage_params[", i, "]")));
      RETURN_IF_ERROR(CheckUtf8(v, absl::StrCat("guidance.stage_params[", i, "].", k)));
    }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateEditConfig(const EditConfig& c) {
  namespace r = config_range;
  RETURN_IF_ERROR(CheckStrings(c));
  if (c.mesh.empty()) return Bad("mesh: must name a file or builtin:NAME");
  RETURN_IF_ERROR(InRange("mesh_limits.max_faces", c.mesh_limits.max_faces, r::kMaxFaces));
  RETURN_IF_ERROR(InRange("mesh_limits.max_file_bytes", c.mesh_limits.max_file_bytes, r::kMaxFileBytes));
  RETURN_IF_ERROR(InRange("steps", c.steps, r::kSteps));
  RETURN_IF_ERROR(InRange("views", c.views, r::kViews));
  RETURN_IF_ERROR(InRange("checkpoint_every", c.checkpoint_every, r::kCheckpointEvery));
  RETURN_IF_ERROR(InRange("snapshots", c.snapshots, r::kSnapshots));
  RETURN_IF_ERROR(InRange("export.resolution", c.export_resolution, r::kExportResolution));
  RETURN_IF_ERROR(InRange("export.threshold", c.export_options.threshold, 0, 1));
  RETURN_IF_ERROR(InRange("export.dilate_texels", c.export_options.dilate_texels, r::kDilateTexels));
  const ModelConfig& m = c.model;
  RETURN_IF_ERROR(CheckField(m.localization, "localization"));
  RETURN_IF_ERROR(CheckField(m.texture, "texture"));
  RETURN_IF_ERROR(CheckField(m.background, "background"));
  RETURN_IF_ERROR(InRange("render.texture_resolution", m.texture_resolution, r::kTextureResolution));
  RETURN_IF_ERROR(InRange("render.supersample", m.supersample, r::kSupersample));
  if (m.chunk_points != 0) RETURN_IF_ERROR(InRange("render.chunk_points (0 = automatic)", m.chunk_points, r::kChunkPoints));
  RETURN_IF_ERROR(InRange("render.threads", m.threads, r::kThreads));
  RETURN_IF_ERROR(InRange("render.atlas_gutter_texels", m.atlas.gutter_texels, r::kGutterTexels));
  RETURN_IF_ERROR(CheckColour("render.highlight", m.highlight));
  RETURN_IF_ERROR(CheckColour("render.gray", m.gray));
  RETURN_IF_ERROR(InRange("render.normalize_scale", m.normalize.scale, 1e-6, 1e6));
  for (float x : {m.normalize.offset.x, m.normalize.offset.y, m.normalize.offset.z})
    RETURN_IF_ERROR(InRange("render.normalize_offset", x, -1e6, 1e6));
  RETURN_IF_ERROR(InRange("optim.learning_rate", m.learning_rate, 1e-12, 10));
  if (int64_t(c.stage_resolutions.size()) < config_range::kCascadeStages.lo ||
      int64_t(c.stage_resolutions.size()) > config_range::kCascadeStages.hi)
    return Bad("guidance.stage_resolutions: between ", config_range::kCascadeStages.lo, " and ",
               config_range::kCascadeStages.hi, " stages, got ", c.stage_resolutions.size());
  for (size_t i = 0; i < c.stage_resolutions.size(); ++i)
    RETURN_IF_ERROR(InRange(absl::StrCat("guidance.stage_resolutions[", i, "]"), c.stage_resolutions[i],
                            r::kStageResolution));
  for (size_t i = 0; i < c.stage_resolutions.size(); ++i) {
    const std::string key = absl::StrCat("guidance.stage_resolutions[", i, "]");
    // Each stage renders at a higher resolution than the one below it, and the lower ones are
    // area-downsampled from the highest.
    if (i > 0 && c.stage_resolutions[i] <= c.stage_resolutions[i - 1])
      return Bad("guidance.stage_resolutions: must ascend, got ", c.stage_resolutions[i - 1], " then ",
                 c.stage_resolutions[i]);
    if (c.stage_resolutions.back() % c.stage_resolutions[i] != 0)
      return Bad(key, ": ", c.stage_resolutions[i], " must divide the highest resolution ", c.stage_resolutions.back());
  }
  if (!c.stage_types.empty() && c.stage_types.size() != c.stage_resolutions.size())
    return Bad("guidance.stage_types: ", c.stage_types.size(), " types for ", c.stage_resolutions.size(), " stages");
  const bool remote = c.scorer == "grpc" ||
                      std::find(c.stage_types.begin(), c.stage_types.end(), "grpc") != c.stage_types.end();
  if (remote && c.stage_addresses.size() != c.stage_resolutions.size())
    return Bad("guidance.stage_addresses: scorer grpc needs one address list per stage (--stage1 ADDRS --stage2 ADDRS), got ",
               c.stage_addresses.size(), " for ", c.stage_resolutions.size(), " stages");
  for (size_t i = 0; i < c.stage_addresses.size(); ++i)
    if (remote && c.stage_addresses[i].empty()) return Bad("guidance.stage_addresses[", i, "]: empty");
  if (!c.stage_params.empty() && c.stage_params.size() != c.stage_resolutions.size())
    return Bad("guidance.stage_params: ", c.stage_params.size(), " entries for ", c.stage_resolutions.size(), " stages");
  if (c.lambdas.size() != c.stage_resolutions.size())
    return Bad("guidance.lambdas: ", c.lambdas.size(), " ramps for ", c.stage_resolutions.size(), " stages");
  for (size_t i = 0; i < c.lambdas.size(); ++i)
    for (double v : {c.lambdas[i].start, c.lambdas[i].end})
      RETURN_IF_ERROR(InRange(absl::StrCat("guidance.lambdas[", i, "]"), v, 0, 1e4));
  if (c.stages == StageSelection::kStage2Only && c.stage_resolutions.size() < 2)
    return Bad("guidance.stages = stage2 needs at least two stages");
  const auto& d = c.distillation;
  if (d.t_min < 0 || d.t_max < d.t_min || d.t_max > 999)
    return Bad("guidance.t_range: need 0 <= min <= max <= 999, got [", d.t_min, ", ", d.t_max, "]");
  if (d.s_min < 0 || d.s_max < d.s_min || d.s_max > 999)
    return Bad("guidance.s_range: need 0 <= min <= max <= 999, got [", d.s_min, ", ", d.s_max, "]");
  RETURN_IF_ERROR(InRange("guidance.grad_clip", d.grad_clip, 0, 1e9));
  RETURN_IF_ERROR(InRange("guidance.anneal_after", d.anneal_after, 0, 1));
  if (d.anneal_t_max < 0 || d.anneal_t_max > 999)
    return Bad("guidance.anneal_t_max: need 0 <= value <= 999, got ", d.anneal_t_max);
  if (!c.branch_weights.empty() && c.branch_weights.size() != c.stage_resolutions.size())
    return Bad("guidance.branch_weights: ", c.branch_weights.size(), " triples for ", c.stage_resolutions.size(), " stages");
  for (size_t i = 0; i < c.branch_weights.size(); ++i)
    for (double v : c.branch_weights[i]) RETURN_IF_ERROR(InRange(absl::StrCat("guidance.branch_weights[", i, "]"), v, 0, 1e4));
  RETURN_IF_ERROR(InRange("guidance.guidance_scale", c.guidance_scale, 0, 1e4));
  const auto& cam = c.cameras;
  RETURN_IF_ERROR(InRange("cameras.radius", cam.radius_min, 1e-3, 1e4));
  RETURN_IF_ERROR(InRange("cameras.radius", cam.radius_max, cam.radius_min, 1e4));
  RETURN_IF_ERROR(InRange("cameras.elevation", cam.elevation_min, -360, 360));
  RETURN_IF_ERROR(InRange("cameras.elevation", cam.elevation_max, cam.elevation_min, 360));
  RETURN_IF_ERROR(InRange("cameras.azimuth", cam.azimuth_min, -3600, 3600));
  RETURN_IF_ERROR(InRange("cameras.azimuth", cam.azimuth_max, cam.azimuth_min, 3600));
  RETURN_IF_ERROR(InRange("cameras.azimuth_offset", cam.azimuth_offset, -3600, 3600));
  if (!(cam.fov_y_deg > 1 && cam.fov_y_deg < 179)) return Bad("cameras.fov_y: must be in (1, 179) degrees, got ", cam.fov_y_deg);
  if (c.composition == Composition::kInSeries && c.steps < 2) return Bad("ablation.composition in_series needs >= 2 steps");
  if (!c.model.background_branch && c.model.background_from_texture)
    return Bad("ablation.background_from_texture needs background_branch");
  ASSIGN_OR_RETURN(BranchPrompts prompts, BuildPrompts(c.prompt));
  (void)prompts;
  return absl::OkStatus();
}

}  // namespace pb
