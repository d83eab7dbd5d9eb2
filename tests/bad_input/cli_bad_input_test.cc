// Bad input to the `paintbrush` command line: configs, flags, meshes, checkpoints of
// `edit --resume`, `preview` and `submit`. Every case is the real binary in a folder of its own;
// a refused case must exit with its code, name what is wrong, and leave the folder exactly as it
// was (no output folder, no half-written file). The good cases prove the fixtures themselves are
// sound. Exit codes follow the CLI's convention: 2 for a bad flag or config (refused before
// anything runs), 1 for input that fails while running (meshes, checkpoints, the coordinator).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "tests/bad_input/bad_input_util.h"
#include "tests/cli/cli_test_util.h"

namespace pb::bad_input {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using Make = std::function<std::string()>;

// A case that is not refused may start a real edit; it gets this long and this much memory.
constexpr absl::Duration kCaseDeadline = absl::Seconds(60);
constexpr int64_t kCaseMemory = int64_t(2) << 30;
constexpr int kParallel = 3;  // cases at once: most of a case is loading the binary's libraries

// The finished tiny run (cli_test::SharedTinyEdit) that resume cases copy: 6 steps.
constexpr char kModelFile[] = "model-6.pt";

// What a case leaves behind.
enum class Leaves {
  kNothing,      // its folder is as prepared: nothing written, removed or changed
  kEditOutputs,  // {out} holds every output of an edit
  kResumed,      // {dir}/run holds every output of an edit (a resume)
  kPreview,      // {dir}/preview.png
};

struct CliCase {
  std::string name;
  // Writes the case's inputs into its folder ({dir}); `base_run` is the finished tiny run.
  std::function<void(const std::string& dir, const std::string& base_run)> prepare;
  std::vector<std::string> args;  // after `paintbrush`; {dir}, {out} and {port} are replaced
  Want want;
  Leaves leaves = Leaves::kNothing;
};

void PrintTo(const CliCase& c, std::ostream* os) { *os << c.name; }

void WriteFile(const std::string& path, const std::string& bytes) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream(path, std::ios::binary) << bytes;
}

// Files by name (relative to the case folder), made when the case runs.
using FileList = std::vector<std::pair<std::string, Make>>;

std::function<void(const std::string&, const std::string&)> Writes(FileList files) {
  return [files](const std::string& dir, const std::string&) {
    for (const auto& [name, make] : files) {
      if (!name.empty() && name.back() == '/') {
        fs::create_directories(fs::path(dir) / name);
      } else {
        WriteFile((fs::path(dir) / name).string(), make());
      }
    }
  };
}

Make Text(std::string text) {
  return [text] { return text; };
}

// The config file every edit case but the config ones reads: small fields and stages, so a
// case that is (wrongly) not refused finishes in seconds.
constexpr char kTinyConfig[] = R"({"guidance": {"stage_resolutions": [16, 32]},
  "fields": {"localization": {"width": 16, "fourier_features": 16},
             "texture": {"width": 16, "fourier_features": 16},
             "background": {"width": 16, "fourier_features": 16}}, "snapshots": 1})";

// The same as YAML block lines, to put in front of a YAML case.
constexpr char kTinyYaml[] =
    "guidance: {stage_resolutions: [16, 32]}\n"
    "fields: {localization: {width: 16}, texture: {width: 16}, background: {width: 16}}\n";

// `edit` of a tiny local run (mock scorer) into {out}; `extra` comes last, so its flags win.
// Flags named in `drop` are left out: a config file under test sets them, and a flag would
// override its value.
std::vector<std::string> EditArgs(const std::vector<std::string>& extra,
                                  const std::set<std::string>& drop = {}) {
  const std::vector<std::pair<std::string, std::string>> tiny = {
      {"--preset", "fast"},        {"--steps", "2"},  {"--views", "1"}, {"--export-res", "16"},
      {"--checkpoint-every", "0"}, {"--out", "{out}"}};
  std::vector<std::string> args = {"edit", "--quiet"};
  for (const auto& [flag, value] : tiny)
    if (drop.count(flag) == 0) args.insert(args.end(), {flag, value});
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}

// A config file `file` with `contents` (a key path and a bad value, a syntax error, ...): exit 2.
CliCase Config(const std::string& name, const std::string& file, Make contents,
               std::vector<std::string> words, const std::set<std::string>& drop = {},
               std::vector<std::string> forbidden = {}) {
  return {name,
          Writes({{file, std::move(contents)}}),
          EditArgs({"--config", "{dir}/" + file}, drop),
          {2, std::move(words), std::move(forbidden)}};
}

CliCase Config(const std::string& name, const std::string& file, const std::string& contents,
               std::vector<std::string> words, const std::set<std::string>& drop = {}) {
  return Config(name, file, Text(contents), std::move(words), drop);
}

// The tiny config with the setting at `path` (dotted) replaced by the literal `value`, as YAML
// (flow style, so .nan and 1e999 read as YAML reads them): exit 2. The flags that would override
// that setting are left out.
CliCase Setting(const std::string& name, const std::string& path, const std::string& value,
                std::vector<std::string> words, std::vector<std::string> forbidden = {}) {
  static const std::map<std::string, std::string> kFlagOf = {
      {"steps", "--steps"},
      {"views", "--views"},
      {"export.resolution", "--export-res"},
      {"checkpoint_every", "--checkpoint-every"}};
  constexpr char kSlot[] = "@@value@@";
  Json config = Json::parse(kTinyConfig);
  config[Json::json_pointer("/" + absl::StrReplaceAll(path, {{".", "/"}}))] = kSlot;
  std::string text = absl::StrCat("# YAML\n", config.dump(), "\n");
  absl::StrReplaceAll({{absl::StrCat("\"", kSlot, "\""), value}}, &text);
  std::set<std::string> drop;
  if (const auto it = kFlagOf.find(path); it != kFlagOf.end()) drop.insert(it->second);
  return Config(name, "c.yaml", Text(text), std::move(words), drop, std::move(forbidden));
}

// Bad flags on the tiny edit: exit 2.
CliCase Flags(const std::string& name, std::vector<std::string> flags,
              std::vector<std::string> words, std::vector<std::string> forbidden = {}) {
  flags.insert(flags.begin(), {"--config", "{dir}/tiny.json"});
  return {name,
          Writes({{"tiny.json", Text(kTinyConfig)}}),
          EditArgs(flags),
          {2, std::move(words), std::move(forbidden)}};
}

// The tiny edit of the mesh `file` with `contents`: exit 1 (the mesh loads when the edit starts).
CliCase Mesh(const std::string& name, const std::string& file, Make contents,
             std::vector<std::string> words, std::vector<std::string> forbidden = {}) {
  FileList files = {{"tiny.json", Text(kTinyConfig)}};
  if (contents) files.push_back({file, std::move(contents)});
  return {name,
          Writes(files),
          EditArgs({"--config", "{dir}/tiny.json", "--mesh", "{dir}/" + file}),
          {1, std::move(words), std::move(forbidden)}};
}

// `edit --resume {dir}/run` of a copy of the finished tiny run that `damage` broke: exit 1.
CliCase Resume(const std::string& name, std::function<void(const std::string& run)> damage,
               std::vector<std::string> words) {
  auto prepare = [damage](const std::string& dir, const std::string& base_run) {
    const fs::path run = fs::path(dir) / "run";
    fs::create_directories(run);
    fs::copy(fs::path(base_run) / "checkpoint", run / "checkpoint", fs::copy_options::recursive);
    if (damage) damage(run.string());
  };
  return {name, prepare, {"edit", "--resume", "{dir}/run", "--quiet"}, {1, std::move(words)}};
}

// `c` as a case that succeeds and leaves `leaves`.
CliCase Good(CliCase c, Leaves leaves) {
  c.want = {0, {}};
  c.leaves = leaves;
  return c;
}

// Rewrites the run's state.json with `edit` applied to it.
std::function<void(const std::string&)> State(std::function<void(Json&)> edit) {
  return [edit](const std::string& run) {
    const std::string path = run + "/checkpoint/state.json";
    Json state = Json::parse(cli_test::ReadBytes(path));
    edit(state);
    WriteFile(path, state.dump(1));
  };
}

// Replaces `from` by `to` in the text of the run's state.json (for documents too deep to edit
// as JSON in this process).
std::function<void(const std::string&)> StateText(const std::string& from, Make to) {
  return [from, to](const std::string& run) {
    const std::string path = run + "/checkpoint/state.json";
    std::string text = cli_test::ReadBytes(path);
    absl::StrReplaceAll({{from, to()}}, &text);
    WriteFile(path, text);
  };
}

// Replaces a file of the run (relative to it) by `bytes`, or removes it when `bytes` is null.
std::function<void(const std::string&)> RunFile(const std::string& name, const char* bytes) {
  return [name, bytes](const std::string& run) {
    const fs::path path = fs::path(run) / name;
    if (bytes == nullptr)
      fs::remove(path);
    else
      WriteFile(path.string(), bytes);
  };
}

// `preview` into {dir}/preview.png.
CliCase Preview(const std::string& name, FileList files, std::vector<std::string> flags, Want want,
                Leaves leaves = Leaves::kNothing) {
  std::vector<std::string> args = {"preview", "--views",          "1", "--size", "32",
                                   "--out",   "{dir}/preview.png"};
  args.insert(args.end(), flags.begin(), flags.end());
  return {name, Writes(std::move(files)), args, std::move(want), leaves};
}

// `submit` to {port}, where nothing listens: refused input must be refused before any call.
CliCase Submit(const std::string& name, FileList files, std::vector<std::string> flags, Want want) {
  std::vector<std::string> args = {
      "submit", "--coordinator", "127.0.0.1:{port}", "--timeout-seconds", "3", "--quiet"};
  args.insert(args.end(), flags.begin(), flags.end());
  return {name, Writes(std::move(files)), args, std::move(want)};
}

// The bytes of a deeply nested or large document, made when the case runs.
Make DeepYaml(int depth) {
  return [depth] { return absl::StrCat("steps: ", Nested("[", "1", "]", depth), "\n"); };
}
Make DeepJson(int depth) {
  return [depth] { return absl::StrCat(R"({"steps": )", Nested("[", "1", "]", depth), "}"); };
}
Make DeepYamlMapping(int depth) {
  return [depth] {
    std::string text = "fields:\n";
    for (int i = 1; i <= depth; ++i) absl::StrAppend(&text, std::string(2 * i, ' '), "a:\n");
    return absl::StrCat(text, std::string(2 * depth + 2, ' '), "b: 1\n");
  };
}
// The tiny config padded to `bytes` with spaces (JSON) or comment lines (YAML).
Make HugeJson(size_t bytes) {
  return [bytes] { return std::string(kTinyConfig).insert(1, std::string(bytes, ' ')); };
}
Make HugeYaml(size_t bytes) {
  return [bytes] {
    return absl::StrCat(kTinyYaml, Repeat("# padding padding padding\n", bytes / 26));
  };
}

const std::string kLongX = Repeat("x", 120);  // must not come back in a message

std::vector<CliCase> Cases() {
  std::vector<CliCase> cases = {
      // --- The fixtures are sound: these succeed. ---
      {"GoodTinyEdit",
       Writes({{"tiny.json", Text(kTinyConfig)}}),
       EditArgs({"--config", "{dir}/tiny.json"}),
       {0, {}},
       Leaves::kEditOutputs},
      Good(Resume("GoodResume", nullptr, {}), Leaves::kResumed),
      Preview("GoodPreviewObj", {{"tri.obj", Text(TriangleObj())}}, {"--mesh", "{dir}/tri.obj"},
              {0, {}}, Leaves::kPreview),
      Preview("GoodPreviewGltf", {{"tri.gltf", TriangleGltf}}, {"--mesh", "{dir}/tri.gltf"},
              {0, {}}, Leaves::kPreview),
      Preview("GoodPreviewGlb", {{"tri.glb", TriangleGlb}}, {"--mesh", "{dir}/tri.glb"}, {0, {}},
              Leaves::kPreview),

      // --- Config syntax. ---
      Config("JsonTrailingComma", "c.json", R"({"steps": 3,})", {"c.json", "line"}),
      Config("JsonTruncated", "c.json", R"({"fields": {"texture": )", {"c.json"}),
      Config("JsonTopLevelList", "c.json", "[1, 2]", {"c.json", "mapping|object"}),
      Config("YamlUnclosedList", "c.yaml", "steps: [1, 2\n", {"c.yaml", "line"}),
      Config("YamlBadIndent", "c.yaml", "fields:\n  texture:\n width: 16\n", {"c.yaml", "line"}),
      Config("YamlTopLevelScalar", "c.yaml", "just words\n", {"c.yaml", "mapping|object"}),
      Config("BinaryGarbage", "c.yaml", std::string("\x00\x01\xfe\xff{[\x00\x7f]}", 10),
             {"c.yaml"}),
      // --- Unknown keys. ---
      Setting("UnknownTopKey", "stpes", "3", {"stpes"}),
      Setting("UnknownNestedKey", "fields.texture.widht", "16", {"fields.texture.widht"}),
      Setting("UnknownRenderKey", "render.thread", "2", {"render.thread"}),
      // --- Wrong types. ---
      Setting("StepsString", "steps", R"("ten")", {"steps"}),
      Setting("WidthFraction", "fields.texture.width", "16.5", {"fields.texture.width"}),
      Setting("ViewsBoolean", "views", "true", {"views"}),
      Setting("StageResolutionsString", "guidance.stage_resolutions", R"("16,32")",
              {"guidance.stage_resolutions"}),
      Setting("RadiusOneValue", "cameras.radius", "[1.5]", {"cameras.radius"}),
      Setting("HighlightTwoValues", "render.highlight", "[1, 2]", {"render.highlight"}),
      Setting("SeedNegative", "seed", "-1", {"seed"}),
      Setting("StepsOverInt", "steps", "99999999999", {"steps"}),
      Setting("StepsNull", "steps", "null", {"steps"}),
      Setting("LambdaString", "guidance.lambdas", R"([[1, "a"], [0, 1]])", {"guidance.lambdas"}),
      Setting("ActivationUnknown", "fields.texture.activation", R"("relu")",
              {"fields.texture.activation", "relu"}),
      // --- Duplicate keys: the second must not silently win. ---
      Config("YamlDuplicateKey", "c.yaml", absl::StrCat(kTinyYaml, "steps: 3\nsteps: 4\n"),
             {"steps", "duplicate"}, {"--steps"}),
      Config("YamlDuplicateNestedKey", "c.yaml",
             "fields:\n  texture:\n    width: 16\n    width: 32\n  localization: {width: 16}\n"
             "  background: {width: 16}\nguidance: {stage_resolutions: [16, 32]}\n",
             {"width", "duplicate"}),
      Config("JsonDuplicateKey", "c.json",
             R"({"guidance": {"stage_resolutions": [16, 32]}, "views": 1, "views": 2})",
             {"views", "duplicate"}, {"--views"}),
      // --- YAML aliases: cycles and bombs. ---
      Config("YamlAliasCycleList", "c.yaml", "steps: &a [*a]\n",
             {"c.yaml", "alias|anchor|recurs|cycl"}, {"--steps"}),
      Config("YamlAliasCycleMapping", "c.yaml", "fields: &f\n  texture: *f\n",
             {"c.yaml", "alias|anchor|recurs|cycl"}),
      Config("YamlAliasBombBillion", "c.yaml", Text(AliasBomb("steps", 9, 10)),
             {"c.yaml", "alias|expan|nodes|too large|too many"}, {"--steps"}),
      Config("YamlAliasBombTenMillion", "c.yaml", Text(AliasBomb("guidance", 7, 10)),
             {"c.yaml", "alias|expan|nodes|too large|too many"}),
      // --- Deep nesting and huge documents. ---
      Config("YamlDeepList", "c.yaml", DeepYaml(100000), {"c.yaml", "depth|nest|deep"},
             {"--steps"}),
      Config("JsonDeepList", "c.json", DeepJson(100000), {"steps"}, {"--steps"}),
      Config("YamlDeepMapping", "c.yaml", DeepYamlMapping(1500), {"fields.a|depth|nest|deep"}),
      Config("JsonHugeDocument", "c.json", HugeJson(size_t(32) << 20),
             {"c.json", "bytes|large|size|limit"}),
      Config("YamlHugeDocument", "c.yaml", HugeYaml(size_t(32) << 20),
             {"c.yaml", "bytes|large|size|limit"}),
      Setting("PromptHuge", "style", absl::StrCat("\"", Repeat("x", 1 << 20), "\""),
              {"style", "512"}, {kLongX}),
      // --- Strings that are not UTF-8. ---
      Config("YamlStyleNotUtf8", "c.yaml", absl::StrCat(kTinyYaml, "style: bl\xff\xfeue\n"),
             {"style", "UTF-8"}),
      Config("YamlObjectSurrogate", "c.yaml", absl::StrCat(kTinyYaml, "object: \"cat\\ud800\"\n"),
             {"object", "UTF-8"}),
      Config("YamlTexturePromptOverlong", "c.yaml",
             absl::StrCat(kTinyYaml, "prompts:\n  texture: \"a \xc0\xaf brush\"\n"),
             {"prompts.texture", "UTF-8"}),
      Config("JsonStyleNotUtf8", "c.json", "{\"style\": \"bl\xff\"}", {"c.json", "UTF-8"}),
      Config("YamlPrefixNotUtf8", "c.yaml", absl::StrCat(kTinyYaml, "prefix: \"\xe2\x28\xa1\"\n"),
             {"prefix", "UTF-8"}),
      // --- Numbers out of range, for every bounded setting (.nan and 1e999 as YAML reads them).
      // ---
      Setting("TextureWidthZero", "fields.texture.width", "0", {"fields.texture.width"}),
      Setting("LocalizationWidthHuge", "fields.localization.width", "100000",
              {"fields.localization.width", "100000"}),
      Setting("BackgroundDepthNegative", "fields.background.depth", "-1",
              {"fields.background.depth"}),
      Setting("TextureDepthHuge", "fields.texture.depth", "1000", {"fields.texture.depth", "1000"}),
      Setting("TextureFourierNegative", "fields.texture.fourier_features", "-5",
              {"fields.texture.fourier_features"}),
      Setting("LocalizationFourierHuge", "fields.localization.fourier_features", "10000000",
              {"fields.localization.fourier_features", "10000000"}),
      Setting("TextureSigmaNan", "fields.texture.sigma", ".nan", {"fields.texture.sigma"}),
      Setting("TextureSigmaInfinite", "fields.texture.sigma", "1e999", {"fields.texture.sigma"}),
      Setting("TextureSigmaNegative", "fields.texture.sigma", "-1", {"fields.texture.sigma"}),
      Setting("TextureResolutionZero", "render.texture_resolution", "0",
              {"render.texture_resolution"}),
      Setting("TextureResolutionHuge", "render.texture_resolution", "1000000",
              {"render.texture_resolution", "1000000"}),
      Setting("SupersampleZero", "render.supersample", "0", {"render.supersample"}),
      Setting("SupersampleHuge", "render.supersample", "1000", {"render.supersample", "1000"}),
      Setting("ThreadsNegative", "render.threads", "-4", {"render.threads", "-4"}),
      Setting("ThreadsHuge", "render.threads", "100000", {"render.threads", "100000"}),
      Setting("AtlasGutterNegative", "render.atlas_gutter_texels", "-1",
              {"render.atlas_gutter_texels"}),
      Setting("NormalizeScaleZero", "render.normalize_scale", "0", {"render.normalize_scale"}),
      Setting("NormalizeScaleInfinite", "render.normalize_scale", "1e999",
              {"render.normalize_scale"}),
      Setting("HighlightInfinite", "render.highlight", "[1e999, 0, 0]", {"render.highlight"}),
      Setting("StageResolutionZero", "guidance.stage_resolutions", "[0, 32]",
              {"guidance.stage_resolutions"}),
      Setting("StageResolutionHuge", "guidance.stage_resolutions", "[16, 100000]",
              {"guidance.stage_resolutions", "100000"}),
      Setting("StageResolutionsDescending", "guidance.stage_resolutions", "[64, 16]",
              {"guidance.stage_resolutions"}),
      Setting("ExportResolutionTiny", "export.resolution", "4", {"export.resolution"}),
      Setting("ExportDilateNegative", "export.dilate_texels", "-1", {"export.dilate_texels"}),
      Setting("ExportThresholdOver", "export.threshold", "2", {"export.threshold"}),
      Setting("ViewsZero", "views", "0", {"views"}),
      Setting("ViewsOverLimit", "views", "65", {"views", "64"}),
      Setting("StepsZero", "steps", "0", {"steps"}),
      Setting("StepsNegative", "steps", "-5", {"steps"}),
      Setting("SnapshotsOverLimit", "snapshots", "1000", {"snapshots"}),
      Setting("CheckpointEveryNegative", "checkpoint_every", "-1", {"checkpoint_every"}),
      Setting("LambdaNegative", "guidance.lambdas", "[[-1, 1], [0, 0.8]]", {"guidance.lambdas[0]"}),
      Setting("LambdaNan", "guidance.lambdas", "[[1, 1], [.nan, 0.8]]", {"guidance.lambdas[1]"}),
      Setting("LambdaInfinite", "guidance.lambdas", "[[1, 1e999], [0, 0.8]]",
              {"guidance.lambdas[0]"}),
      Config("JsonLambdaOverflow", "c.json", R"({"guidance": {"lambdas": [[1, 1e999], [0, 0.8]]}})",
             {"c.json", "guidance.lambdas|line"}),
      Setting("TRangeReversed", "guidance.t_range", "[500, 100]", {"guidance.t_range"}),
      Setting("TRangeOver", "guidance.t_range", "[0, 1000]", {"guidance.t_range", "999"}),
      Setting("SRangeNegative", "guidance.s_range", "[-1, 10]", {"guidance.s_range"}),
      Setting("GuidanceScaleInfinite", "guidance.guidance_scale", "1e999",
              {"guidance.guidance_scale"}),
      Setting("GradClipNegative", "guidance.grad_clip", "-1", {"guidance.grad_clip"}),
      Setting("LearningRateInfinite", "optim.learning_rate", "1e999", {"optim.learning_rate"}),
      Setting("LearningRateNegative", "optim.learning_rate", "-0.01", {"optim.learning_rate"}),
      Setting("LearningRateNan", "optim.learning_rate", ".nan", {"optim.learning_rate"}),
      Setting("RadiusInfinite", "cameras.radius", "[1e999, 1e999]", {"cameras.radius"}),
      Setting("ElevationOutOfRange", "cameras.elevation", "[-1000, 1000]", {"cameras.elevation"}),
      Setting("FovZero", "cameras.fov_y", "0", {"cameras.fov_y"}),
      Setting("MaxFacesZero", "mesh_limits.max_faces", "0", {"mesh_limits"}),

      // --- Bad flags: each reported under the flag's own name. ---
      Flags("TextureResZero", {"--texture-res", "0"}, {"--texture-res"}),
      Flags("TextureResNegative", {"--texture-res", "-16"}, {"--texture-res"}),
      Flags("TextureResTwo", {"--texture-res", "2"}, {"--texture-res"}),
      Flags("TextureResHuge", {"--texture-res", "100000"}, {"--texture-res", "100000"}),
      Flags("TextureResText", {"--texture-res", "abc"}, {"--texture-res", "abc"}),
      Flags("TextureResFraction", {"--texture-res", "16.5"}, {"--texture-res"}),
      Flags("TextureResEmpty", {"--texture-res", ""}, {"--texture-res"}),
      Flags("TextureResOverInt", {"--texture-res", "99999999999"}, {"--texture-res"}),
      Flags("ViewsFlagZero", {"--views", "0"}, {"--views"}),
      Flags("ViewsFlagHuge", {"--views", "1000"}, {"--views", "1000"}),
      Flags("StepsFlagZero", {"--steps", "0"}, {"--steps"}),
      Flags("StepsFlagText", {"--steps", "many"}, {"--steps", "many"}),
      Flags("ExportResFlagTiny", {"--export-res", "4"}, {"--export-res"}),
      Flags("ThreadsFlagNegative", {"--threads", "-4"}, {"--threads", "-4"}),
      Flags("CheckpointEveryFlagNegative", {"--checkpoint-every", "-1"}, {"--checkpoint-every"}),
      Flags("Lambda1FlagNegative", {"--lambda1", "-1"}, {"--lambda1"}),
      Flags("Lambda2FlagNan", {"--lambda2", "nan"}, {"--lambda2"}),
      Flags("Lambda2FlagInfiniteEnd", {"--lambda2", "0,inf"}, {"--lambda2"}),
      Flags("GuidanceFlagInfinite", {"--guidance", "inf"}, {"--guidance"}),
      Flags("GuidanceFlagNegative", {"--guidance", "-5"}, {"--guidance"}),
      Flags("SeedFlagNegative", {"--seed", "-1"}, {"--seed"}),
      Flags("PresetUnknown", {"--preset", "huge"}, {"--preset", "huge"}),
      Flags("SamplingUnknown", {"--sampling", "volume"}, {"--sampling"}),
      Flags("StagesUnknown", {"--stages", "stage3"}, {"--stages", "stage3"}),
      Flags("UnknownFlag", {"--colour", "red"}, {"--colour"}),
      Flags("FlagWithoutValue", {"--steps"}, {"--steps"}),
      Flags("StageParamWithoutKey", {"--stage-param", "=x"}, {"--stage-param"}),
      Flags("StyleFlagTooLong", {"--style", Repeat("x", 600)}, {"style", "512"}, {kLongX}),
      Flags("StyleFlagNotUtf8", {"--style", "bl\xff\xfeue"}, {"style", "UTF-8"}),
      Flags("ObjectFlagSurrogate", {"--object", "cat\xed\xa0\x80"}, {"object", "UTF-8"}),
      Flags("ConfigMissing", {"--config", "{dir}/none.yaml"}, {"none.yaml"}),
      {"ConfigIsAFolder",
       Writes({{"config.yaml/", nullptr}}),
       EditArgs({"--config", "{dir}/config.yaml"}),
       {2, {"config.yaml"}}},
      Flags("ResumeWithAnEditFlag", {"--resume", "{dir}", "--steps", "3"}, {"--resume"}),
      Flags("TlsCaMissing", {"--tls-ca", "{dir}/none.pem"}, {"--tls-ca"}),

      // --- Meshes. ---
      Mesh("MeshMissing", "none.obj", nullptr, {"none.obj"}),
      {"MeshIsAFolder",
       Writes({{"tiny.json", Text(kTinyConfig)}, {"folder.obj/", nullptr}}),
       EditArgs({"--config", "{dir}/tiny.json", "--mesh", "{dir}/folder.obj"}),
       {1, {"folder.obj", "directory|not a file|is a folder|not a regular"}}},
      Mesh("MeshEmptyObj", "empty.obj", Text(""), {"empty.obj"}),
      Mesh("MeshEmptyGlb", "empty.glb", Text(""), {"empty.glb"}),
      Mesh("MeshUnknownExtension", "mesh.stl", Text("solid x\n"), {"mesh.stl", ".stl"}),
      Mesh("ObjGarbage", "garbage.obj",
           Text(std::string("\x7f"
                            "ELF\x02\x01\x01\x00\xff\xfe v f\n",
                            16)),
           {"garbage.obj"}),
      Mesh("ObjTruncated", "trunc.obj", Text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2"),
           {"trunc.obj", "line 4|:4"}),
      Mesh("ObjIndexZero", "zero.obj", Text(TriangleObj("f 1 2 0\n")), {"zero.obj", "line 5|:5"}),
      Mesh("ObjIndexPastEnd", "past.obj", Text(TriangleObj("f 1 2 99\n")),
           {"past.obj", "line 5|:5"}),
      Mesh("ObjRelativeIndexPastStart", "rel.obj", Text(TriangleObj("f -1 -2 -99\n")),
           {"rel.obj", "line 5|:5"}),
      Mesh("ObjIndexInt64Min", "min.obj", Text(TriangleObj("f 1 2 -9223372036854775808\n")),
           {"min.obj", "line 5|:5", "-9223372036854775808"}),
      Mesh("ObjIndexInt64Max", "max.obj", Text(TriangleObj("f 1 2 9223372036854775807\n")),
           {"max.obj", "line 5|:5"}),
      Mesh("ObjIndexOverflow", "over.obj", Text(TriangleObj("f 1 2 99999999999999999999\n")),
           {"over.obj", "line 5|:5"}),
      Mesh("ObjUvIndexPastEnd", "uv.obj",
           Text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/9 3/1\n"), {"uv.obj", "line 5|:5"}),
      Mesh("ObjNanCoordinate", "nan.obj", Text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n"),
           {"nan.obj", "line 2|:2"}),
      Mesh("ObjInfiniteCoordinate", "inf.obj", Text("v 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n"),
           {"inf.obj", "line 2|:2"}),
      Mesh("ObjCoordinateOverFloat", "big.obj", Text("v 0 0 0\nv 1 0 1e39\nv 0 1 0\nf 1 2 3\n"),
           {"big.obj", "line 2|:2"}),
      Mesh("ObjVertexTwoCoordinates", "two.obj", Text("v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n"),
           {"two.obj", "line 2|:2"}),
      Mesh("ObjFaceTwoCorners", "corners.obj", Text(TriangleObj("f 1 2\n")),
           {"corners.obj", "line 5|:5"}),
      Mesh("GlbGarbage", "garbage.glb",
           Text(std::string("glTF\x02\x00\x00\x00\xff\xff\x00\x00garbage", 19)), {"garbage.glb"}),
      Mesh("GlbTruncated", "trunc.glb",
           [] {
             const std::string glb = TriangleGlb();
             return glb.substr(0, glb.size() / 2);
           },
           {"trunc.glb"}),
      Mesh("GlbLengthPastEnd", "length.glb",
           [] {
             std::string glb = TriangleGlb();
             glb.replace(8, 4, std::string("\xf0\xff\xff\xff", 4));
             return glb;
           },
           {"length.glb"}),
      Mesh("GltfNotJson", "bad.gltf", Text("{\"asset\": {\"version\": \"2.0\"}, "), {"bad.gltf"}),
      Mesh("GltfNanPosition", "nan.gltf", NanTriangleGltf, {"nan.gltf", "nan|finite"}),
      Mesh("GltfIndexPastEnd", "index.gltf", BadIndexTriangleGltf, {"index.gltf", "indices|index"}),
      Mesh("GltfAccessorPastEnd", "accessor.gltf",
           [] { return GltfReplacing(R"("POSITION":0)", R"("POSITION":7)"); },
           {"accessor.gltf", "accessor"}),
      Mesh("GltfAccessorCountHuge", "count.gltf",
           [] {
             return GltfReplacing(R"("count":3,"type":"VEC3")",
                                  R"("count":1000000000,"type":"VEC3")");
           },
           {"count.gltf", "accessor"}),
      Mesh("GltfRequiresDraco", "draco.gltf",
           [] { return GltfRequiring("KHR_draco_mesh_compression"); },
           {"draco.gltf", "KHR_draco_mesh_compression"}),
      Mesh("GltfRequiresMeshopt", "meshopt.gltf",
           [] { return GltfRequiring("EXT_meshopt_compression"); },
           {"meshopt.gltf", "EXT_meshopt_compression"}),
      Mesh("GltfRequiresUnknownExtension", "unknown.gltf",
           [] { return GltfRequiring("EXT_paintbrush_made_up"); },
           {"unknown.gltf", "EXT_paintbrush_made_up"}),
      Mesh("GltfHugeBadDataUri", "datauri.gltf",
           [] {
             return GltfWithBufferUri("data:application/octet-stream;base64," +
                                      Repeat("!", 1 << 20));
           },
           {"datauri.gltf"}, {Repeat("!", 64)}),

      // --- Checkpoints of `edit --resume`. ---
      Resume("StateMissing", RunFile("checkpoint/state.json", nullptr), {"state.json"}),
      Resume("StateEmpty", RunFile("checkpoint/state.json", ""), {"state.json"}),
      Resume("StateNotJson", RunFile("checkpoint/state.json", "{\"step\": 6,"), {"state.json"}),
      Resume("StateStepString", State([](Json& s) { s["step"] = "six"; }), {"state.json", "step"}),
      Resume("StateStepNegative", State([](Json& s) { s["step"] = -3; }), {"state.json", "step"}),
      Resume("StateStepHuge", State([](Json& s) { s["step"] = 1000000; }), {"state.json", "step"}),
      Resume("StateLossesEmptyLists", State([](Json& s) { s["losses"] = Json::parse("[[],[]]"); }),
             {"state.json", "losses"}),
      Resume("StateLossesShortLists",
             State([](Json& s) { s["losses"] = Json::parse("[[1.0],[2.0]]"); }),
             {"state.json", "losses"}),
      Resume("StateLossesString", State([](Json& s) { s["losses"] = "low"; }),
             {"state.json", "losses"}),
      Resume("StateStageCountWrong", State([](Json& s) {
               s["timings"]["stage"] = {0.1, 0.1, 0.1};
             }),
             {"state.json", "stage"}),
      Resume("StateLossesStageCountWrong",
             State([](Json& s) { s["losses"] = Json::parse("[[1,2,3]]"); }),
             {"state.json", "losses"}),
      Resume("StateTimingsMissing", State([](Json& s) { s.erase("timings"); }),
             {"state.json", "timings"}),
      Resume("StateSnapshotRowsHuge", State([](Json& s) { s["snapshot_rows"] = 1000; }),
             {"snapshot"}),
      Resume("StateSnapshotRowsNegative", State([](Json& s) { s["snapshot_rows"] = -1; }),
             {"state.json", "snapshot_rows"}),
      Resume("StateConfigUnknownKey", State([](Json& s) { s["config"]["bogus"] = 1; }),
             {"state.json", "bogus"}),
      Resume(
          "StateConfigDeep",
          StateText("\"config\": {",
                    [] { return "\"config\": {\"deep\": " + Nested("[", "1", "]", 100000) + ","; }),
          {"state.json", "deep|depth|nest"}),
      Resume("StateModelPathEscapes",
             State([](Json& s) { s["model"] = "../../../../../../etc/hostname"; }),
             {"state.json", "model"}),
      Resume("ModelFileMissing", RunFile(std::string("checkpoint/") + kModelFile, nullptr),
             {kModelFile}),
      Resume("ModelFileGarbage",
             RunFile(std::string("checkpoint/") + kModelFile, "PK\x03\x04 not a model"),
             {kModelFile}),
      Resume("ModelFileEmpty", RunFile(std::string("checkpoint/") + kModelFile, ""), {kModelFile}),
      {"ResumeFolderMissing",
       Writes({}),
       {"edit", "--resume", "{dir}/none", "--quiet"},
       {1, {"none"}}},

      // --- preview. ---
      Preview("PreviewMeshMissing", {}, {"--mesh", "{dir}/none.obj"}, {1, {"none.obj"}}),
      Preview("PreviewMeshEmpty", {{"empty.obj", Text("")}}, {"--mesh", "{dir}/empty.obj"},
              {1, {"empty.obj"}}),
      Preview("PreviewGlbGarbage", {{"bad.glb", Text("glTF garbage garbage")}},
              {"--mesh", "{dir}/bad.glb"}, {1, {"bad.glb"}}),
      Preview("PreviewObjIndexInt64Min",
              {{"min.obj", Text(TriangleObj("f 1 2 -9223372036854775808\n"))}},
              {"--mesh", "{dir}/min.obj"}, {1, {"min.obj", "line 5|:5", "-9223372036854775808"}}),
      Preview("PreviewViewsZero", {}, {"--views", "0"}, {2, {"--views"}}),
      Preview("PreviewSizeHuge", {}, {"--size", "100000"}, {2, {"--size"}}),
      Preview("PreviewSizeText", {}, {"--size", "big"}, {2, {"--size", "big"}}),
      Preview("PreviewElevationNan", {}, {"--elevation", "nan"}, {2, {"--elevation"}}),
      Preview("PreviewBeforeMissing", {}, {"--before", "{dir}/none.glb"},
              {1, {"--before", "none.glb"}}),

      // --- submit: refused before calling, or naming the address nobody listens on. ---
      Submit("SubmitClosedPort", {}, {}, {1, {"127.0.0.1:{port}", "listen|refused|connect"}}),
      Submit("SubmitClosedPortWaitOut", {}, {"--wait", "--out", "{out}"},
             {1, {"127.0.0.1:{port}", "listen|refused|connect"}}),
      {"SubmitUnresolvableHost",
       Writes({}),
       {"submit", "--coordinator", "nohost.invalid:50050", "--timeout-seconds", "3"},
       {1, {"nohost.invalid", "resolve|dns|unknown host|not found|no such host"}}},
      {"SubmitBadCoordinatorPort",
       Writes({}),
       {"submit", "--coordinator", "127.0.0.1:99999", "--timeout-seconds", "3"},
       {2, {"--coordinator|99999"}}},
      Submit("SubmitMeshMissing", {}, {"--mesh", "{dir}/none.obj"}, {2, {"none.obj"}}),
      Submit("SubmitMeshIsAFolder", {{"folder.glb/", nullptr}}, {"--mesh", "{dir}/folder.glb"},
             {2, {"folder.glb"}}),
      Submit("SubmitTextureResZero", {}, {"--texture-res", "0"}, {2, {"--texture-res"}}),
      Submit("SubmitConfigSyntax", {{"c.yaml", Text("steps: [1\n")}}, {"--config", "{dir}/c.yaml"},
             {2, {"c.yaml"}}),
      Submit("SubmitConfigThreadsNegative", {{"c.yaml", Text("render:\n  threads: -4\n")}},
             {"--config", "{dir}/c.yaml"}, {2, {"render.threads"}}),
      Submit("SubmitOutWithoutWait", {}, {"--out", "{out}"}, {2, {"--out", "--wait"}}),
      Submit("SubmitTimeoutZero", {}, {"--timeout-seconds", "0"}, {2, {"--timeout-seconds"}}),
  };
  return cases;
}

struct CliResult {
  cli_test::CommandResult command;
  bool timed_out = false;
  absl::Duration took;
  std::string leftovers;  // what the case wrote where it should not have, or what is missing
};

std::string Expand(std::string text, const std::string& dir, int port) {
  absl::StrReplaceAll({{"{dir}", dir}, {"{out}", dir + "/out"}, {"{port}", std::to_string(port)}},
                      &text);
  return text;
}

std::string Missing(const std::string& folder, const std::vector<std::string>& names) {
  std::string missing;
  for (const std::string& name : names)
    if (!fs::exists(fs::path(folder) / name)) absl::StrAppend(&missing, " ", name);
  return missing.empty() ? "" : absl::StrCat("missing in ", folder, ":", missing);
}

CliResult RunCase(const CliCase& c, const std::string& dir, const std::string& base_run, int port) {
  fs::create_directories(dir);
  c.prepare(dir, base_run);
  const auto before = Snapshot(dir);
  std::vector<std::string> argv = CappedPrefix(kCaseMemory);
  argv.push_back(cli_test::PaintbrushPath());
  for (const std::string& arg : c.args) argv.push_back(Expand(arg, dir, port));
  CliResult result;
  cli_test::Subprocess child(argv);
  const absl::Time start = absl::Now();
  while (child.running() && absl::Now() < start + kCaseDeadline)
    absl::SleepFor(absl::Milliseconds(20));
  if (child.running()) {
    result.timed_out = true;
    child.Kill();
  }
  result.command = child.Wait();
  result.took = absl::Now() - start;
  switch (c.leaves) {
    case Leaves::kNothing:
      result.leftovers = SnapshotDiff(before, Snapshot(dir));
      break;
    case Leaves::kEditOutputs:
      result.leftovers = Missing(dir + "/out", cli_test::EditOutputFiles());
      break;
    case Leaves::kResumed:
      result.leftovers = Missing(dir + "/run", cli_test::EditOutputFiles());
      break;
    case Leaves::kPreview:
      result.leftovers = Missing(dir, {"preview.png"});
      break;
  }
  return result;
}

const std::vector<CliCase>& AllCases() {
  static const auto* cases = new std::vector<CliCase>(Cases());
  return *cases;
}

// The case's folder under `root`, named by its position: paths in messages must not carry the
// case's name, whose words (e.g. "Losses") would meet its expectations by themselves.
std::string CaseDir(const test_support::ScratchDir& root, const std::string& name) {
  const auto& cases = AllCases();
  const auto it =
      std::find_if(cases.begin(), cases.end(), [&](const CliCase& c) { return c.name == name; });
  return root / absl::StrCat("case-", it - cases.begin());
}

// stderr without what `edit` prints about a run that starts (mesh, steps, seed, folder; the
// mock scorer's note): those words are no answer to a bad input.
std::string ErrorText(const std::string& err) {
  std::string text;
  for (absl::string_view line : absl::StrSplit(err, '\n')) {
    if (absl::StartsWith(line, "NOTE:") || absl::StartsWith(line, "      ") ||
        (absl::StrContains(line, " steps, seed ") && absl::StrContains(line, " -> ")))
      continue;
    absl::StrAppend(&text, text.empty() ? "" : "\n", line);
  }
  return text;
}

class CliBadInput : public ::testing::TestWithParam<CliCase> {
 protected:
  // Runs every selected case, kParallel at a time; the tests then read their results.
  static void SetUpTestSuite() {
    dir_ = new test_support::ScratchDir();
    port_ = new ClosedPort();
    base_run_ = cli_test::SharedTinyEdit(7);
    results_ = new std::map<std::string, CliResult>;
    std::set<std::string> selected;
    const ::testing::TestSuite* suite = ::testing::UnitTest::GetInstance()->current_test_suite();
    for (int i = 0; suite != nullptr && i < suite->total_test_count(); ++i)
      if (suite->GetTestInfo(i)->should_run()) selected.insert(suite->GetTestInfo(i)->name());
    std::vector<const CliCase*> todo;
    for (const CliCase& c : AllCases())
      if (selected.count(absl::StrCat("Refused/", c.name)) > 0) todo.push_back(&c);
    std::mutex mutex;
    std::atomic<size_t> next{0};
    std::vector<std::thread> workers;
    for (int w = 0; w < kParallel; ++w)
      workers.emplace_back([&] {
        for (size_t i = next++; i < todo.size(); i = next++) {
          CliResult r = RunCase(*todo[i], CaseDir(*dir_, todo[i]->name), base_run_, port_->port());
          std::lock_guard<std::mutex> lock(mutex);
          (*results_)[todo[i]->name] = std::move(r);
        }
      });
    for (std::thread& t : workers) t.join();
  }

  static void TearDownTestSuite() {
    delete results_;
    delete port_;
    delete dir_;
  }

  static test_support::ScratchDir* dir_;
  static ClosedPort* port_;
  static std::string base_run_;
  static std::map<std::string, CliResult>* results_;
};

test_support::ScratchDir* CliBadInput::dir_ = nullptr;
ClosedPort* CliBadInput::port_ = nullptr;
std::string CliBadInput::base_run_;
std::map<std::string, CliResult>* CliBadInput::results_ = nullptr;

TEST_P(CliBadInput, Refused) {
  const CliCase& c = GetParam();
  ASSERT_FALSE(base_run_.empty()) << "the tiny run that resume cases copy failed";
  ASSERT_TRUE(fs::exists(fs::path(base_run_) / "checkpoint" / kModelFile)) << base_run_;
  const std::string dir = CaseDir(*dir_, c.name);
  auto it = results_->find(c.name);
  if (it == results_->end())
    it = results_->emplace(c.name, RunCase(c, dir, base_run_, port_->port())).first;
  const CliResult& r = it->second;
  Want want = c.want;
  for (std::string& word : want.words) word = Expand(word, dir, port_->port());
  std::string message = ErrorText(r.command.err);
  if (r.timed_out)
    message = absl::StrCat("(killed after ", absl::FormatDuration(kCaseDeadline), ") ", message);
  if (r.command.signal != 0)
    message = absl::StrCat("(died of signal ", r.command.signal, ") ", message);
  const int code = r.command.signal != 0 || r.timed_out ? -1 : r.command.exit_code;
  const std::string verdict =
      Verdict(c.name, want, Codes::kExit, code, want.code == 0 && code == 0 ? "ok" : message);
  // A refusal takes about a second; a case that took much longer ran instead.
  EXPECT_EQ(verdict, "") << "after " << absl::FormatDuration(absl::Trunc(r.took, absl::Seconds(1)));
  EXPECT_EQ(r.leftovers, "") << "BADINPUT " << c.name << ": left in its folder";
}

INSTANTIATE_TEST_SUITE_P(Cli, CliBadInput, ::testing::ValuesIn(AllCases()),
                         [](const ::testing::TestParamInfo<CliCase>& info) {
                           return info.param.name;
                         });

}  // namespace
}  // namespace pb::bad_input
