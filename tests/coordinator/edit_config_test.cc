#include "coordinator/edit_config.h"

#include <cmath>
#include <cstdint>
#include <functional>
#include <tuple>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace pb {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using Json = nlohmann::ordered_json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A config in which every serialized value differs from the defaults (checked below).
EditConfig EveryFieldChanged() {
  EditConfig c;
  c.mesh = "meshes/spot.obj";
  c.mesh_limits.max_faces = 1234;
  c.stage_params = {{{"model", "/m1"}}, {{"model", "/m2"}, {"sigma", "0.2"}}};
  c.stage_addresses = {"127.0.0.1:1,127.0.0.1:2", "dns:///scorer-s2:50051"};
  c.mesh_limits.max_file_bytes = 5678;
  c.prompt.object = "cow";
  c.prompt.edit = "necklace";
  c.prompt.style = "gold chain link";
  c.prompt.prefix = "a";
  c.prompt.localization = "L prompt";
  c.prompt.texture = "T prompt";
  c.prompt.background = "B prompt";
  c.steps = 77;
  c.seed = std::numeric_limits<uint64_t>::max();
  c.views = 3;
  c.checkpoint_every = 11;
  c.snapshots = 5;
  c.export_resolution = 96;
  c.export_options.threshold = 0.25f;
  c.export_options.dilate_texels = 3;
  c.export_options.write_glb = false;
  const OutputActivation activations[] = {OutputActivation::kClamp, OutputActivation::kTanh,
                                          OutputActivation::kClamp};
  FieldConfig* fields[] = {&c.model.localization, &c.model.texture, &c.model.background};
  for (int i = 0; i < 3; ++i) {
    fields[i]->fourier_features = 10 + i;
    fields[i]->sigma = 1.5f + i;
    fields[i]->width = 20 + i;
    fields[i]->depth = 2;
    fields[i]->activation = activations[i];
    fields[i]->encoding = FieldEncoding::kHashGrid;
    HashGridConfig& h = fields[i]->hashgrid;
    h.levels = 8 + i;
    h.log2_table_size = 12 + i;
    h.features_per_level = 4;
    h.base_resolution = 8 + i;
    h.finest_resolution = 300 + i;
    h.width = 32 + i;
    h.depth = 2 + i;
  }
  ModelConfig& m = c.model;
  m.sampling = SamplingMode::kTexel;
  m.texture_resolution = 128;
  m.supersample = 2;
  m.chunk_points = 4096;
  m.shade_localization = false;
  m.highlight = {0.1f, 0.2f, 0.3f};
  m.gray = {0.4f, 0.5f, 0.6f};
  m.atlas_mode = AtlasMode::kAlways;
  m.atlas.gutter_texels = 7;
  m.normalize.enabled = false;
  m.normalize.scale = 0.9f;
  m.normalize.offset = {0.1f, -0.2f, 0.3f};
  m.threads = 3;
  m.learning_rate = 3e-3;
  m.background_branch = false;
  m.background_from_texture = true;
  c.cameras.radius_min = 1.2f;
  c.cameras.radius_max = 2.5f;
  c.cameras.elevation_min = 10;
  c.cameras.elevation_max = 80;
  c.cameras.azimuth_min = 5;
  c.cameras.azimuth_max = 300;
  c.cameras.azimuth_offset = 45;
  c.cameras.fov_y_deg = 40;
  c.scorer = "region";
  c.stage_types = {"gaussian", "zero", "mock"};
  c.stage_resolutions = {16, 64, 128};
  c.schedule = "linear";
  c.lambdas = {{0.5, 0.25}, {0.1, 0.2}, {0.3, 0.4}};
  c.guidance_scale = 7.5;
  c.distillation.t_min = 50;
  c.distillation.t_max = 900;
  c.distillation.s_min = 30;
  c.distillation.s_max = 700;
  c.distillation.weighting = TimestepWeighting::kUniform;
  c.distillation.nan_to_num = false;
  c.distillation.grad_clip = 2.5;
  c.distillation.anneal_after = 0.5;
  c.distillation.anneal_t_max = 400;
  c.branch_weights = {{1, 1, 1}, {0, 1, 0}, {0.5, 2, 0.5}};
  c.stages = StageSelection::kStage2Only;
  c.composition = Composition::kInSeries;
  return c;
}

// Every leaf (scalar or list) of `a` differs from the same key's value in `b`.
void ExpectEveryLeafDiffers(const Json& a, const Json& b, const std::string& path) {
  for (auto it = a.begin(); it != a.end(); ++it) {
    const std::string key = path.empty() ? it.key() : path + "." + it.key();
    ASSERT_TRUE(b.contains(it.key())) << key;
    if (it->is_object()) {
      ExpectEveryLeafDiffers(*it, b[it.key()], key);
    } else {
      EXPECT_NE(*it, b[it.key()]) << key << " is not covered by EveryFieldChanged()";
    }
  }
}

absl::Status Merge(const std::string& text, EditConfig& config) {
  return MergeEditConfig(text, "test.cfg", config);
}

void ExpectMergeFails(const std::string& text, const std::vector<std::string>& parts) {
  EditConfig config;
  const absl::Status st = Merge(text, config);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << text << "\n" << st;
  EXPECT_THAT(std::string(st.message()), HasSubstr("test.cfg")) << st;
  for (const std::string& part : parts)
    EXPECT_THAT(std::string(st.message()), HasSubstr(part)) << text;
}

// Validation of the defaults after `change` fails naming `field`.
void ExpectInvalid(const std::function<void(EditConfig&)>& change, const std::string& field) {
  EditConfig config;
  change(config);
  const absl::Status st = ValidateEditConfig(config);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << "accepted: " << field;
  EXPECT_THAT(std::string(st.message()), HasSubstr(field)) << st;
}

TEST(EditConfigJsonTest, MutatedConfigCoversEveryKey) {
  ExpectEveryLeafDiffers(Json::parse(EditConfigToJson(EveryFieldChanged())),
                         Json::parse(EditConfigToJson(EditConfig())), "");
}

TEST(EditConfigJsonTest, JsonRoundTripPreservesEveryField) {
  const EditConfig changed = EveryFieldChanged();
  const std::string text = EditConfigToJson(changed);
  EditConfig read;
  ASSERT_TRUE(Merge(text, read).ok()) << Merge(text, read);
  EXPECT_EQ(EditConfigToJson(read), text);
  EXPECT_EQ(read.seed, changed.seed);
  EXPECT_EQ(read.model.sampling, SamplingMode::kTexel);
  EXPECT_EQ(read.composition, Composition::kInSeries);
}

// JSON's flow syntax is YAML too: a leading comment sends the same text through the YAML reader.
TEST(EditConfigJsonTest, YamlRoundTripPreservesEveryField) {
  const std::string text = EditConfigToJson(EveryFieldChanged());
  EditConfig read;
  const absl::Status st = Merge("# yaml\n" + text, read);
  ASSERT_TRUE(st.ok()) << st;
  EXPECT_EQ(EditConfigToJson(read), text);
}

TEST(EditConfigJsonTest, JsonHoldsEveryDefault) {
  const EditConfig d;
  const Json j = Json::parse(EditConfigToJson(d));
  EXPECT_EQ(j["steps"], d.steps);
  EXPECT_EQ(j["views"], d.views);
  EXPECT_EQ(j["object"], d.prompt.object);
  EXPECT_EQ(j["fields"]["texture"]["width"], d.model.texture.width);
  EXPECT_EQ(j["guidance"]["stage_resolutions"], Json(d.stage_resolutions));
  EXPECT_EQ(j["guidance"]["lambdas"][1], Json({d.lambdas[1].start, d.lambdas[1].end}));
  EXPECT_EQ(j["guidance"]["t_range"], Json({d.distillation.t_min, d.distillation.t_max}));
  EXPECT_EQ(j["ablation"]["composition"], "simultaneous");
  EXPECT_EQ(j["guidance"]["stages"], "csd");
}

TEST(MergeEditConfigTest, YamlAndJsonGiveTheSameConfig) {
  const std::string yaml = R"(# a partial edit config
steps: 12
seed: 42
style: "123"
prefix: 'a'
fields:
  texture: {width: 16, fourier_features: 8}
  localization:
    activation: clamp
guidance:
  stage_resolutions: [16, 32]
  lambdas:
    - [1, 0.5]
    - [0, .8]
  guidance_scale: 7
ablation:
  background_branch: false
)";
  const std::string json = R"({"steps": 12, "seed": 42, "style": "123", "prefix": "a",
    "fields": {"texture": {"width": 16, "fourier_features": 8}, "localization": {"activation": "clamp"}},
    "guidance": {"stage_resolutions": [16, 32], "lambdas": [[1, 0.5], [0, 0.8]], "guidance_scale": 7},
    "ablation": {"background_branch": false}})";
  EditConfig from_yaml, from_json;
  ASSERT_TRUE(Merge(yaml, from_yaml).ok()) << Merge(yaml, from_yaml);
  ASSERT_TRUE(Merge(json, from_json).ok()) << Merge(json, from_json);
  EXPECT_EQ(EditConfigToJson(from_yaml), EditConfigToJson(from_json));
  EXPECT_EQ(from_yaml.steps, 12);
  EXPECT_EQ(from_yaml.seed, 42u);
  EXPECT_EQ(from_yaml.prompt.style, "123");  // quoted: a string, not a number
  EXPECT_EQ(from_yaml.model.texture.width, 16);
  EXPECT_EQ(from_yaml.model.localization.activation, OutputActivation::kClamp);
  EXPECT_DOUBLE_EQ(from_yaml.lambdas[1].end, 0.8);
  EXPECT_DOUBLE_EQ(from_yaml.guidance_scale, 7);  // an integer is fine where a number goes
  EXPECT_FALSE(from_yaml.model.background_branch);
  // Keys not mentioned keep their values.
  EXPECT_EQ(from_yaml.views, EditConfig().views);
  EXPECT_EQ(from_yaml.model.background.width, EditConfig().model.background.width);
}

TEST(MergeEditConfigTest, EmptyDocumentChangesNothing) {
  for (const std::string text : {"", "# nothing\n", "{}"}) {
    EditConfig config = EveryFieldChanged();
    ASSERT_TRUE(Merge(text, config).ok()) << text;
    EXPECT_EQ(EditConfigToJson(config), EditConfigToJson(EveryFieldChanged()));
  }
}

TEST(MergeEditConfigTest, RejectsUnknownKeysWithTheirFullPath) {
  ExpectMergeFails("fields:\n  texture:\n    widht: 8\n", {"fields.texture.widht", "width"});
  ExpectMergeFails(R"({"fields": {"texture": {"widht": 8}}})", {"fields.texture.widht"});
  ExpectMergeFails("stepz: 3\n", {"stepz", "steps"});
  ExpectMergeFails(R"({"guidance": {"lamdas": []}})", {"guidance.lamdas", "lambdas"});
  ExpectMergeFails("cameras:\n  fov: 40\n", {"cameras.fov"});
}

TEST(MergeEditConfigTest, RejectsWrongTypesNamingKeyAndTypes) {
  ExpectMergeFails("steps: many\n", {"steps: expected an integer, got a string"});
  ExpectMergeFails(R"({"steps": "4"})", {"steps: expected an integer, got a string"});
  ExpectMergeFails("steps: '4'\n", {"steps: expected an integer, got a string"});
  ExpectMergeFails("steps: 2.5\n", {"steps: expected an integer, got a number"});
  ExpectMergeFails("steps:\n", {"steps: expected an integer, got null"});
  ExpectMergeFails("object: 5\n", {"object: expected a string, got an integer"});
  ExpectMergeFails("render:\n  shade_localization: 1\n",
                   {"render.shade_localization: expected a boolean, got an integer"});
  ExpectMergeFails("fields: 3\n", {"fields: expected a mapping"});
  ExpectMergeFails("guidance:\n  stage_resolutions: 64\n",
                   {"guidance.stage_resolutions: expected a list, got an integer"});
  ExpectMergeFails("- 1\n- 2\n", {"expected a mapping"});
  ExpectMergeFails("steps: 99999999999\n", {"steps", "out of the integer range"});
  ExpectMergeFails("guidance:\n  guidance_scale: nan\n",
                   {"guidance.guidance_scale: expected a number, got a string"});
}

TEST(MergeEditConfigTest, RejectsWrongListElementsNamingTheElement) {
  ExpectMergeFails(R"({"guidance": {"stage_resolutions": [16, "a"]}})",
                   {"guidance.stage_resolutions[1]: expected an integer, got a string"});
  ExpectMergeFails(R"({"guidance": {"stage_types": ["mock", 1]}})",
                   {"guidance.stage_types[1]: expected a string, got an integer"});
  ExpectMergeFails(R"({"guidance": {"lambdas": [[1, 1], ["a", 1]]}})",
                   {"guidance.lambdas[1][0]: expected a number, got a string"});
  ExpectMergeFails(R"({"render": {"highlight": [1, "x", 0]}})",
                   {"render.highlight[1]: expected a number, got a string"});
  ExpectMergeFails(R"({"render": {"highlight": [1, 0]}})", {"render.highlight", "[x, y, z]"});
  ExpectMergeFails(R"({"guidance": {"t_range": [1, 2, 3]}})", {"guidance.t_range", "[min, max]"});
  ExpectMergeFails(R"({"guidance": {"lambdas": [[1, 1], [1]]}})",
                   {"guidance.lambdas[1]", "[min, max]"});
}

TEST(MergeEditConfigTest, SeedMustBeANonNegativeInteger) {
  ExpectMergeFails(R"({"seed": -1})", {"seed", "non-negative integer"});
  ExpectMergeFails("seed: -1\n", {"seed", "non-negative integer"});
  EditConfig config;
  ASSERT_TRUE(Merge("seed: 18446744073709551615\n", config).ok());
  EXPECT_EQ(config.seed, std::numeric_limits<uint64_t>::max());
}

TEST(MergeEditConfigTest, ValidatesEnumsListingTheChoices) {
  struct Case {
    std::string yaml, key;
    std::vector<std::string> choices;
  };
  const Case cases[] = {
      {"render:\n  sampling: bogus\n", "render.sampling", {"surface", "texel"}},
      {"render:\n  atlas: bogus\n", "render.atlas", {"auto", "always", "never"}},
      {"guidance:\n  stages: bogus\n", "guidance.stages", {"csd", "stage1", "stage2"}},
      {"guidance:\n  weighting: bogus\n", "guidance.weighting", {"1-alphas_cumprod", "uniform"}},
      {"ablation:\n  composition: bogus\n",
       "ablation.composition",
       {"simultaneous", "in_series", "independent"}},
      {"fields:\n  texture:\n    activation: bogus\n",
       "fields.texture.activation",
       {"sigmoid", "clamp", "tanh"}},
  };
  for (const Case& c : cases) {
    std::vector<std::string> parts{c.key, "\"bogus\""};
    for (const std::string& choice : c.choices) parts.push_back("\"" + choice + "\"");
    ExpectMergeFails(c.yaml, parts);
  }
}

TEST(MergeEditConfigTest, ParsesEveryEnumChoice) {
  EditConfig config;
  ASSERT_TRUE(
      Merge("guidance: {stages: stage1, weighting: uniform}\n"
            "ablation: {composition: independent}\nrender: {sampling: texel, atlas: never}\n",
            config)
          .ok());
  EXPECT_EQ(config.stages, StageSelection::kStage1Only);
  EXPECT_EQ(config.distillation.weighting, TimestepWeighting::kUniform);
  EXPECT_EQ(config.composition, Composition::kIndependent);
  EXPECT_EQ(config.model.sampling, SamplingMode::kTexel);
  EXPECT_EQ(config.model.atlas_mode, AtlasMode::kNever);
  EXPECT_STREQ(StageSelectionName(config.stages), "stage1");
  EXPECT_STREQ(CompositionName(config.composition), "independent");
}

TEST(MergeEditConfigTest, RejectsMalformedText) {
  ExpectMergeFails("{\"steps\": 3", {});
  ExpectMergeFails("steps: [1\n", {});
}

TEST(MergeEditConfigTest, FailedMergeLeavesNoPartialChange) {
  EditConfig config;
  const std::string before = EditConfigToJson(config);
  EXPECT_FALSE(Merge("steps: 3\nfields:\n  texture:\n    widht: 8\n", config).ok());
  EXPECT_EQ(EditConfigToJson(config), before);
  EXPECT_FALSE(Merge("steps: 3\nrender:\n  sampling: bogus\n", config).ok());
  EXPECT_EQ(EditConfigToJson(config), before);
}

TEST(ApplyPresetTest, PaperIsTheDefaults) {
  EditConfig config;
  ASSERT_TRUE(ApplyPreset("paper", config).ok());
  EXPECT_EQ(EditConfigToJson(config), EditConfigToJson(EditConfig()));
}

TEST(ApplyPresetTest, FastIsSmallerEverywhereAndValid) {
  const EditConfig paper;
  EditConfig fast;
  ASSERT_TRUE(ApplyPreset("fast", fast).ok());
  EXPECT_TRUE(ValidateEditConfig(fast).ok()) << ValidateEditConfig(fast);
  EXPECT_LT(fast.steps, paper.steps);
  EXPECT_LT(fast.export_resolution, paper.export_resolution);
  EXPECT_LT(fast.model.texture_resolution, paper.model.texture_resolution);
  EXPECT_LT(fast.stage_resolutions.back(), paper.stage_resolutions.back());
  EXPECT_EQ(fast.stage_resolutions.size(), paper.stage_resolutions.size());
  EXPECT_LT(fast.model.localization.width, paper.model.localization.width);
  EXPECT_LT(fast.model.texture.width, paper.model.texture.width);
  EXPECT_LT(fast.model.background.width, paper.model.background.width);
  // The prompt and the cascade's weighting are the paper's.
  EXPECT_EQ(fast.prompt.object, paper.prompt.object);
  EXPECT_DOUBLE_EQ(fast.lambdas[1].end, paper.lambdas[1].end);
}

// Chosen on the validation tasks for the v5 prior: the authors' anneal_t from half the run on.
TEST(ApplyPresetTest, TinyAnnealsTheUpperTimestepFromHalfTheRun) {
  EditConfig tiny;
  ASSERT_TRUE(ApplyPreset("tiny", tiny).ok());
  EXPECT_TRUE(ValidateEditConfig(tiny).ok()) << ValidateEditConfig(tiny);
  const int half = tiny.steps / 2;
  EXPECT_EQ(tiny.distillation.At(half - 1, tiny.steps).t_max, EditConfig().distillation.t_max);
  EXPECT_EQ(tiny.distillation.At(half, tiny.steps).t_max, 500);
  EXPECT_EQ(tiny.distillation.At(tiny.steps - 1, tiny.steps).t_min, EditConfig().distillation.t_min);
  // The fast preset (no learned prior of its own) keeps the authors' default: never.
  EditConfig fast;
  ASSERT_TRUE(ApplyPreset("fast", fast).ok());
  EXPECT_EQ(fast.distillation.At(fast.steps - 1, fast.steps).t_max, EditConfig().distillation.t_max);
}

TEST(ApplyPresetTest, RejectsUnknownNamesListingTheChoices) {
  EditConfig config;
  const absl::Status st = ApplyPreset("turbo", config);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(st.message()),
              AllOf(HasSubstr("turbo"), HasSubstr("paper"), HasSubstr("fast")));
  EXPECT_EQ(EditConfigToJson(config), EditConfigToJson(EditConfig()));
}

TEST(ValidateEditConfigTest, AcceptsDefaultsAndSmallRuns) {
  EXPECT_TRUE(ValidateEditConfig(EditConfig()).ok());
  EditConfig c;
  c.steps = 1;
  c.views = 1;
  c.checkpoint_every = 0;
  c.snapshots = 0;
  c.stage_resolutions = {16};
  c.lambdas = {{1, 1}};
  c.stages = StageSelection::kStage1Only;
  EXPECT_TRUE(ValidateEditConfig(c).ok()) << ValidateEditConfig(c);
  c.views = 64;
  c.composition = Composition::kInSeries;
  c.steps = 2;
  EXPECT_TRUE(ValidateEditConfig(c).ok()) << ValidateEditConfig(c);
}

TEST(ValidateEditConfigTest, RejectsBadCountsNamingTheField) {
  ExpectInvalid([](EditConfig& c) { c.steps = 0; }, "steps");
  ExpectInvalid([](EditConfig& c) { c.steps = -5; }, "steps");
  ExpectInvalid([](EditConfig& c) { c.views = 0; }, "views");
  ExpectInvalid([](EditConfig& c) { c.views = 65; }, "views");
  ExpectInvalid([](EditConfig& c) { c.checkpoint_every = -1; }, "checkpoint_every");
  ExpectInvalid([](EditConfig& c) { c.snapshots = 65; }, "snapshots");
  ExpectInvalid([](EditConfig& c) { c.export_resolution = 4; }, "export.resolution");
  ExpectInvalid([](EditConfig& c) { c.export_options.threshold = float(kNaN); },
                "export.threshold");
  ExpectInvalid([](EditConfig& c) { c.export_options.threshold = 1.5f; }, "export.threshold");
  ExpectInvalid([](EditConfig& c) { c.mesh = ""; }, "mesh");
}

TEST(ValidateEditConfigTest, RejectsBadLambdasNamingTheStage) {
  for (const double bad : {kNaN, -1.0, std::numeric_limits<double>::infinity()}) {
    ExpectInvalid([bad](EditConfig& c) { c.lambdas[1].end = bad; }, "guidance.lambdas[1]");
    ExpectInvalid([bad](EditConfig& c) { c.lambdas[0].start = bad; }, "guidance.lambdas[0]");
  }
  ExpectInvalid([](EditConfig& c) { c.lambdas.push_back({1, 1}); }, "guidance.lambdas");
}

TEST(ValidateEditConfigTest, RejectsInconsistentStages) {
  ExpectInvalid(
      [](EditConfig& c) {
        c.stage_resolutions.clear();
        c.lambdas.clear();
      },
      "guidance.stage_resolutions");
  ExpectInvalid(
      [](EditConfig& c) {
        c.stage_resolutions = {16, 32, 64, 128, 256};
        c.lambdas.assign(5, {1, 1});
      },
      "guidance.stage_resolutions");
  ExpectInvalid([](EditConfig& c) { c.stage_types = {"mock"}; }, "guidance.stage_types");
  ExpectInvalid(
      [](EditConfig& c) {
        c.stage_resolutions = {64};
        c.lambdas = {{1, 1}};
        c.stages = StageSelection::kStage2Only;
      },
      "guidance.stages");
}

TEST(ValidateEditConfigTest, RejectsBadTimestepRanges) {
  ExpectInvalid(
      [](EditConfig& c) {
        c.distillation.t_min = 800;
        c.distillation.t_max = 200;
      },
      "guidance.t_range");
  ExpectInvalid([](EditConfig& c) { c.distillation.t_min = -1; }, "guidance.t_range");
  ExpectInvalid([](EditConfig& c) { c.distillation.t_max = 1000; }, "guidance.t_range");
  ExpectInvalid(
      [](EditConfig& c) {
        c.distillation.s_min = 500;
        c.distillation.s_max = 499;
      },
      "guidance.s_range");
}

TEST(ValidateEditConfigTest, RejectsBadGuidanceNumbers) {
  ExpectInvalid([](EditConfig& c) { c.distillation.grad_clip = -1; }, "guidance.grad_clip");
  ExpectInvalid([](EditConfig& c) { c.distillation.grad_clip = kNaN; }, "guidance.grad_clip");
  ExpectInvalid([](EditConfig& c) { c.guidance_scale = -2; }, "guidance.guidance_scale");
  ExpectInvalid([](EditConfig& c) { c.guidance_scale = kNaN; }, "guidance.guidance_scale");
  ExpectInvalid([](EditConfig& c) { c.distillation.anneal_after = 1.5; }, "guidance.anneal_after");
  ExpectInvalid([](EditConfig& c) { c.distillation.anneal_t_max = 1000; }, "guidance.anneal_t_max");
  ExpectInvalid([](EditConfig& c) { c.branch_weights = {{1, 1, 1}}; }, "guidance.branch_weights: 1 triples for 2 stages");
  ExpectInvalid([](EditConfig& c) { c.branch_weights = {{1, 1, 1}, {1, -1, 1}}; }, "guidance.branch_weights[1]");
  ExpectMergeFails(R"({"guidance": {"branch_weights": [[1, 1]]}})", {"guidance.branch_weights[0]", "expected 3 numbers"});
  ExpectMergeFails(R"({"guidance": {"branch_weights": [["x", 1, 1]]}})", {"guidance.branch_weights[0]"});
}

TEST(ValidateEditConfigTest, RejectsBadCameras) {
  ExpectInvalid([](EditConfig& c) { c.cameras.radius_min = 0; }, "cameras.radius");
  ExpectInvalid([](EditConfig& c) { c.cameras.radius_max = 0.5f; }, "cameras.radius");
  ExpectInvalid(
      [](EditConfig& c) {
        c.cameras.elevation_min = 100;
        c.cameras.elevation_max = 10;
      },
      "cameras.elevation");
  ExpectInvalid([](EditConfig& c) { c.cameras.fov_y_deg = 180; }, "cameras.fov_y");
  ExpectInvalid([](EditConfig& c) { c.cameras.fov_y_deg = float(kNaN); }, "cameras.fov_y");
}

TEST(ValidateEditConfigTest, RejectsInconsistentAblations) {
  ExpectInvalid(
      [](EditConfig& c) {
        c.composition = Composition::kInSeries;
        c.steps = 1;
      },
      "ablation.composition");
  ExpectInvalid(
      [](EditConfig& c) {
        c.model.background_branch = false;
        c.model.background_from_texture = true;
      },
      "ablation.background_from_texture");
}

TEST(ValidateEditConfigTest, RejectsBadPromptsNamingTheWord) {
  ExpectInvalid([](EditConfig& c) { c.prompt.object = ""; }, "object");
  ExpectInvalid([](EditConfig& c) { c.prompt.edit = std::string(600, 'e'); }, "edit");
  ExpectInvalid([](EditConfig& c) { c.prompt.style = "a\nb"; }, "style");
}

TEST(ValidateEditConfigTest, EveryBoundedNumberNamesItsKeyAndRange) {
  ExpectInvalid([](EditConfig& c) { c.model.texture.width = 1000000; }, "fields.texture.width: must be in [1, 4096]");
  ExpectInvalid([](EditConfig& c) { c.model.localization.depth = 33; }, "fields.localization.depth");
  ExpectInvalid([](EditConfig& c) { c.model.background.fourier_features = 0; }, "fields.background.fourier_features");
  ExpectInvalid([](EditConfig& c) { c.model.texture.sigma = float(kNaN); }, "fields.texture.sigma");
  ExpectInvalid([](EditConfig& c) { c.model.threads = -4; }, "render.threads: must be in [0, 256], got -4");
  ExpectInvalid([](EditConfig& c) { c.model.texture_resolution = 100000; }, "render.texture_resolution");
  ExpectInvalid([](EditConfig& c) { c.model.supersample = 9; }, "render.supersample");
  ExpectInvalid([](EditConfig& c) { c.model.atlas.gutter_texels = -1; }, "render.atlas_gutter_texels");
  ExpectInvalid([](EditConfig& c) { c.model.gray.y = 2; }, "render.gray");
  ExpectInvalid([](EditConfig& c) { c.model.normalize.scale = 0; }, "render.normalize_scale");
  ExpectInvalid([](EditConfig& c) { c.model.learning_rate = -1; }, "optim.learning_rate");
  ExpectInvalid([](EditConfig& c) { c.stage_resolutions = {64, 100000}; }, "guidance.stage_resolutions[1]");
  ExpectInvalid([](EditConfig& c) { c.export_options.dilate_texels = 1000; }, "export.dilate_texels");
  ExpectInvalid([](EditConfig& c) { c.mesh_limits.max_faces = int64_t(1) << 40; }, "mesh_limits.max_faces");
  ExpectInvalid([](EditConfig& c) { c.steps = 2'000'000; }, "steps: must be in [1, 1000000]");
  ExpectInvalid([](EditConfig& c) { c.cameras.azimuth_offset = float(kNaN); }, "cameras.azimuth_offset");
  ExpectInvalid([](EditConfig& c) { c.guidance_scale = 1e9; }, "guidance.guidance_scale");
  ExpectInvalid([](EditConfig& c) { c.model.texture.hashgrid.levels = 0; }, "fields.texture.hashgrid.levels: must be in [1, 32]");
  ExpectInvalid([](EditConfig& c) { c.model.texture.hashgrid.log2_table_size = 30; },
                "fields.texture.hashgrid.log2_table_size: must be in [4, 24]");
  ExpectInvalid([](EditConfig& c) { c.model.background.hashgrid.features_per_level = 3; },
                "fields.background.hashgrid.features_per_level: must be 1, 2, 4 or 8");
  ExpectInvalid([](EditConfig& c) { c.model.localization.hashgrid.base_resolution = 0; },
                "fields.localization.hashgrid.base_resolution");
  ExpectInvalid([](EditConfig& c) { c.model.texture.hashgrid.finest_resolution = 8; },
                "fields.texture.hashgrid.finest_resolution: must be >= base_resolution");
  ExpectInvalid([](EditConfig& c) { c.model.texture.hashgrid.width = 0; }, "fields.texture.hashgrid.width");
  ExpectInvalid([](EditConfig& c) { c.model.texture.hashgrid.depth = 40; }, "fields.texture.hashgrid.depth");
  ExpectInvalid([](EditConfig& c) { c.model.chunk_points = 10; }, "render.chunk_points");
}

TEST(MergeEditConfigTest, EncodingIsFourierOrHashgrid) {
  EditConfig config;
  ASSERT_TRUE(Merge("fields:\n  texture: {encoding: hashgrid, hashgrid: {levels: 12}}\n", config).ok());
  EXPECT_EQ(config.model.texture.encoding, FieldEncoding::kHashGrid);
  EXPECT_EQ(config.model.texture.hashgrid.levels, 12);
  EXPECT_EQ(config.model.localization.encoding, FieldEncoding::kFourier);
  ExpectMergeFails("fields: {texture: {encoding: grid}}", {"fields.texture.encoding", "\"fourier\"", "\"hashgrid\""});
  ExpectMergeFails("fields: {texture: {hashgrid: {level: 3}}}", {"fields.texture.hashgrid.level: unknown key"});
}

TEST(ApplyPresetTest, PaperHashgridHasAtLeastTheAuthorsCapacity) {
  EditConfig paper, hash;
  ASSERT_TRUE(ApplyPreset("paper-hashgrid", hash).ok());
  EXPECT_TRUE(ValidateEditConfig(hash).ok()) << ValidateEditConfig(hash);
  for (auto [p, h, outputs] : {std::tuple{&paper.model.localization, &hash.model.localization, 2},
                               std::tuple{&paper.model.texture, &hash.model.texture, 3}}) {
    EXPECT_EQ(h->encoding, FieldEncoding::kHashGrid);
    EXPECT_GE(FieldParameterCount(*h, outputs), FieldParameterCount(*p, outputs));
    // Finer than the authors' highest frequencies (3 sd of sigma, in cycles across ~1.2 units) resolve.
    EXPECT_GT(h->hashgrid.finest_resolution, 2 * 3 * p->sigma * 1.2);
  }
  EXPECT_EQ(hash.steps, paper.steps);
  EXPECT_EQ(hash.stage_resolutions, paper.stage_resolutions);
  EXPECT_EQ(hash.views, paper.views);
}

TEST(ValidateEditConfigTest, EveryStringMustBeUtf8) {
  ExpectInvalid([](EditConfig& c) { c.prompt.style = "\xff red"; }, "style: not valid UTF-8");
  ExpectInvalid([](EditConfig& c) { c.mesh = "m\xc3.obj"; }, "mesh: not valid UTF-8");
  ExpectInvalid([](EditConfig& c) { c.stage_params = {{{"weights", "\xfe"}}, {}}; }, "guidance.stage_params[0].weights");
  // And the config's JSON never throws, whatever a caller put in it.
  EditConfig c;
  c.prompt.style = "\xff";
  EXPECT_NE(EditConfigToJson(c).find("\"style\""), std::string::npos);
}

TEST(MergeEditConfigTest, HostileYamlIsRefusedNotFollowed) {
  ExpectMergeFails("&a [*a]", {"cycle"});
  ExpectMergeFails("steps: 3\nsteps: 4\n", {"duplicate key \"steps\""});
  ExpectMergeFails("fields: " + std::string(100, '[') + std::string(100, ']'), {"deeper than"});
}

TEST(CheckEditMemoryTest, RefusesWhatCannotFitNamingTheEstimateAndBudget) {
  EditConfig c;  // the paper's fields at 4 views of 256 px
  const absl::Status st = CheckEditMemory(c, int64_t(1) << 30, "--memory-budget-mb");
  EXPECT_EQ(st.code(), absl::StatusCode::kResourceExhausted) << st;
  EXPECT_THAT(std::string(st.message()), HasSubstr("over the memory budget of 1024 MiB (--memory-budget-mb)"));
  EXPECT_THAT(std::string(st.message()), HasSubstr("estimated"));
  // Chunked fields: the paper's settings fit in a few GB whatever the views.
  EXPECT_TRUE(CheckEditMemory(c, int64_t(4) << 30, "--memory-budget-mb").ok());
  ASSERT_TRUE(ApplyPreset("tiny", c).ok());
  EXPECT_TRUE(CheckEditMemory(c, int64_t(1) << 30, "--memory-budget-mb").ok());
}

TEST(CheckEditMemoryTest, ChunkSizeNotViewsSetsTheActivations) {
  EditConfig c;
  ModelConfig m = ModelConfigFor(c, c.stage_resolutions);
  const int64_t four = EstimateEditBytes(m, 4), sixteen = EstimateEditBytes(m, 16);
  // Twelve more views cost only their per-pixel buffers, not twelve views of activations.
  EXPECT_LT(sixteen - four, int64_t(12) * 256 * 256 * 1024);
  m.chunk_points = 1 << 20;
  EXPECT_GT(EstimateEditBytes(m, 16), 2 * sixteen);
}

}  // namespace
}  // namespace pb
