// End-to-end tests of `paintbrush edit`: the binary runs as a real subprocess.
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/strings/str_split.h"
#include "common/image_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/cli/cli_test_util.h"

namespace pb::cli_test {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Not;
using Json = nlohmann::json;

constexpr uint64_t kSeed = 7;

std::string Describe(const CommandResult& r) {
  return "exit " + std::to_string(r.exit_code) + ", signal " + std::to_string(r.signal) +
         "\nstdout:\n" + r.out + "\nstderr:\n" + r.err;
}

// The config `paintbrush edit --print-config ARGS` prints, or null after a test failure.
Json PrintConfig(const std::vector<std::string>& args) {
  std::vector<std::string> all{"edit", "--print-config"};
  all.insert(all.end(), args.begin(), args.end());
  const CommandResult r = RunPaintbrush(all);
  EXPECT_EQ(r.exit_code, 0) << Describe(r);
  const Json j = Json::parse(r.out, nullptr, /*allow_exceptions=*/false);
  EXPECT_TRUE(j.is_object()) << r.out;
  return j;
}

// edit.json without the one key that measures the machine rather than the edit.
Json EditJsonWithoutTimings(const std::string& dir) {
  Json j = Json::parse(ReadBytes(dir + "/edit.json"), nullptr, /*allow_exceptions=*/false);
  EXPECT_TRUE(j.is_object()) << dir << "/edit.json";
  if (j.is_object()) {
    EXPECT_TRUE(j.contains("timings_seconds"));
    j.erase("timings_seconds");
  }
  return j;
}

// Every output except edit.json is byte-identical; edit.json is, but for its timings.
void ExpectSameOutputs(const std::string& a, const std::string& b) {
  for (const std::string& name : EditOutputFiles()) {
    if (name == "edit.json") continue;
    const std::string bytes = ReadBytes(a + "/" + name);
    EXPECT_FALSE(bytes.empty()) << a << "/" << name;
    EXPECT_TRUE(bytes == ReadBytes(b + "/" + name))
        << name << " differs between " << a << " and " << b;
  }
  EXPECT_EQ(EditJsonWithoutTimings(a), EditJsonWithoutTimings(b));
}

// The step of the checkpoint in `dir`, or -1 when it has none.
int CheckpointStep(const std::string& dir) {
  const Json state = Json::parse(ReadBytes(dir + "/checkpoint/state.json"), nullptr, false);
  return state.is_object() ? state.value("step", -1) : -1;
}

TEST(PaintbrushCliTest, HelpListsTheCommands) {
  const CommandResult r = RunPaintbrush({"--help"});
  EXPECT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("  edit "));
  EXPECT_THAT(r.out, HasSubstr("  preview "));
}

TEST(PaintbrushCliTest, UnknownCommandIsAnError) {
  const CommandResult r = RunPaintbrush({"paint"});
  EXPECT_GT(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.err, HasSubstr("\"paint\""));
}

TEST(EditCliTest, HelpListsEveryFlag) {
  const CommandResult r = RunPaintbrush({"edit", "--help"});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  for (const char* flag :
       {"--mesh", "--object", "--edit", "--style", "--out", "--steps", "--seed", "--views",
        "--texture-res", "--scorer", "--config", "--print-config", "--resume"})
    EXPECT_THAT(r.out, HasSubstr(std::string("  ") + flag + " ")) << flag;
}

// The authors' settings (reference notes: 5000 steps, batch of 4 views, Adam 1e-4, seed 0,
// timesteps [20, 980], guidance scale 20, lambda_1 = 1, lambda_2 ramped 0 -> 0.8, threshold 0.5).
TEST(EditCliTest, PrintConfigShowsThePaperDefaults) {
  const Json c = PrintConfig({"--preset", "paper"});
  ASSERT_TRUE(c.is_object());
  EXPECT_EQ(c["steps"], 5000);
  EXPECT_EQ(c["views"], 4);
  EXPECT_EQ(c["seed"], 0);
  EXPECT_DOUBLE_EQ(c["optim"]["learning_rate"].get<double>(), 1e-4);
  EXPECT_EQ(c["guidance"]["t_range"], Json({20, 980}));
  EXPECT_DOUBLE_EQ(c["guidance"]["guidance_scale"].get<double>(), 20);
  EXPECT_EQ(c["guidance"]["lambdas"], Json({{1.0, 1.0}, {0.0, 0.8}}));
  EXPECT_EQ(c["guidance"]["stage_resolutions"], Json({64, 256}));
  EXPECT_DOUBLE_EQ(c["export"]["threshold"].get<double>(), 0.5);
  for (const char* field : {"localization", "texture", "background"})
    for (const char* key : {"fourier_features", "sigma", "width", "depth", "activation"})
      EXPECT_TRUE(c["fields"][field].contains(key)) << field << "." << key;
  for (const char* section :
       {"prompts", "export", "render", "cameras", "optim", "guidance", "ablation"})
    EXPECT_TRUE(c[section].is_object()) << section;
}

// Printing, reading back and printing again changes nothing: the output holds every key.
TEST(EditCliTest, PrintConfigOutputIsAValidConfigFile) {
  ScratchDir dir;
  const CommandResult first =
      RunPaintbrush({"edit", "--print-config", "--preset", "fast", "--seed", "3"});
  ASSERT_EQ(first.exit_code, 0) << Describe(first);
  const std::string path = dir.Write("full.json", first.out);
  const CommandResult again = RunPaintbrush({"edit", "--print-config", "--config", path});
  ASSERT_EQ(again.exit_code, 0) << Describe(again);
  EXPECT_EQ(again.out, first.out);
}

TEST(EditCliTest, PrintConfigReflectsFlags) {
  // No value holds a space, so one string lists them all.
  const Json c = PrintConfig(
      absl::StrSplit("--mesh builtin:cube --object cow --edit necklace --style gold --prefix a "
                     "--steps 17 --seed 5 --views 3 --texture-res 128 --scorer region "
                     "--lambda1 0.5 --lambda2 0,0.4 --composition in_series --stages stage1 "
                     "--sampling texel --checkpoint-every 7 --threads 1 --no-background",
                     ' '));
  ASSERT_TRUE(c.is_object());
  EXPECT_EQ(c["mesh"], "builtin:cube");
  EXPECT_EQ(c["object"], "cow");
  EXPECT_EQ(c["edit"], "necklace");
  EXPECT_EQ(c["style"], "gold");
  EXPECT_EQ(c["prefix"], "a");
  EXPECT_EQ(c["steps"], 17);
  EXPECT_EQ(c["seed"], 5);
  EXPECT_EQ(c["views"], 3);
  EXPECT_EQ(c["render"]["texture_resolution"], 128);
  EXPECT_EQ(c["export"]["resolution"], 128);  // --texture-res sets both
  EXPECT_EQ(c["guidance"]["scorer"], "region");
  EXPECT_EQ(c["guidance"]["lambdas"], Json({{0.5, 0.5}, {0.0, 0.4}}));
  EXPECT_EQ(c["ablation"]["composition"], "in_series");
  EXPECT_EQ(c["guidance"]["stages"], "stage1");
  EXPECT_EQ(c["render"]["sampling"], "texel");
  EXPECT_EQ(c["checkpoint_every"], 7);
  EXPECT_EQ(c["render"]["threads"], 1);
  EXPECT_EQ(c["ablation"]["background_branch"], false);
}

// Precedence: preset < config file < flags; YAML files work as JSON ones do.
TEST(EditCliTest, PrintConfigReflectsAConfigFile) {
  ScratchDir dir;
  const std::string yaml = dir.Write("edit.yaml",
                                     "steps: 9\n"
                                     "fields:\n"
                                     "  texture: {width: 8}\n"
                                     "guidance:\n"
                                     "  t_range: [50, 900]\n");
  const Json fast = PrintConfig({"--preset", "fast"});
  Json c = PrintConfig({"--preset", "fast", "--config", yaml});
  ASSERT_TRUE(c.is_object() && fast.is_object());
  EXPECT_EQ(c["steps"], 9);
  EXPECT_EQ(c["fields"]["texture"]["width"], 8);
  EXPECT_EQ(c["guidance"]["t_range"], Json({50, 900}));
  EXPECT_EQ(c["fields"]["localization"], fast["fields"]["localization"]);  // from the preset

  const std::string json = dir.Write("edit.json", R"({"steps": 9, "views": 2})");
  c = PrintConfig({"--config", json, "--steps", "11"});
  ASSERT_TRUE(c.is_object());
  EXPECT_EQ(c["steps"], 11);
  EXPECT_EQ(c["views"], 2);
}

// No preset and no scorer: the tiny prior, saying what it knows, unless DeepFloyd IF's weights
// are configured; a scorer named alone keeps the paper's settings.
TEST(EditCliTest, DefaultIsTheTinyPriorOrThePaperOnDeepFloydIf) {
  CommandResult r = RunPaintbrush({"edit", "--print-config"});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  Json c = Json::parse(r.out, nullptr, false);
  EXPECT_EQ(c["guidance"]["scorer"], "tiny");
  EXPECT_EQ(c["steps"], 400);
  EXPECT_THAT(r.err, HasSubstr("NOTE: no DeepFloyd IF weights"));
  EXPECT_THAT(r.err, HasSubstr("tail"));
  EXPECT_THAT(r.err, HasSubstr("striped"));

  c = PrintConfig({"--scorer", "mock"});
  EXPECT_EQ(c["guidance"]["scorer"], "mock");
  EXPECT_EQ(c["steps"], 5000);
  // A preset whose scorer is the mock says so; naming the mock is asking for it.
  r = RunPaintbrush({"edit", "--print-config", "--preset", "fast"});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.err, HasSubstr("NOTE: scorer mock, an analytic mock that ignores the prompt"));
  r = RunPaintbrush({"edit", "--print-config", "--preset", "fast", "--scorer", "mock"});
  EXPECT_THAT(r.err, Not(HasSubstr("NOTE")));

  ScratchDir dir;
  std::filesystem::create_directories(dir.path() + "/stage1");
  r = RunPaintbrush({"edit", "--print-config", "--if-models", dir.path()});
  EXPECT_EQ(r.exit_code, 2) << Describe(r);
  EXPECT_THAT(r.err, HasSubstr("no stage2/ folder"));
  std::filesystem::create_directories(dir.path() + "/stage2");
  c = PrintConfig({"--if-models", dir.path()});
  EXPECT_EQ(c["guidance"]["scorer"], "torchscript");
  EXPECT_EQ(c["guidance"]["stage_params"][1]["model"], dir.path() + "/stage2");
  EXPECT_EQ(c["steps"], 5000);
  EXPECT_EQ(c["fields"]["texture"]["encoding"], "hashgrid");
}

TEST(EditCliTest, TinyEditWritesEveryOutput) {
  const std::string out = SharedTinyEdit(kSeed);
  ASSERT_FALSE(out.empty());
  for (const std::string& name : EditOutputFiles())
    EXPECT_TRUE(std::filesystem::is_regular_file(out + "/" + name)) << name;
  EXPECT_GE(CheckpointStep(out), 6);

  const absl::StatusOr<Image> texture = ReadImage(out + "/texture.png");
  ASSERT_TRUE(texture.ok()) << texture.status();
  EXPECT_EQ(texture->width, 64);
  EXPECT_EQ(texture->height, 64);
  EXPECT_EQ(texture->channels, 4);
  for (const char* name : {"background.png", "localization.png", "progress.png"}) {
    const absl::StatusOr<Image> image = ReadImage(out + "/" + name);
    EXPECT_TRUE(image.ok()) << name << ": " << image.status();
  }
  const absl::StatusOr<Image> localization = ReadExr(out + "/localization.exr");
  ASSERT_TRUE(localization.ok()) << localization.status();
  EXPECT_EQ(localization->width, 64);
  for (const float p : localization->data) {
    ASSERT_GE(p, 0.f);
    ASSERT_LE(p, 1.f);
  }

  const Json edit = EditJsonWithoutTimings(out);
  ASSERT_TRUE(edit.is_object());
  EXPECT_EQ(edit["steps"], 6);
  EXPECT_EQ(edit["seed"], kSeed);
  EXPECT_EQ(edit["config"]["steps"], 6);
  EXPECT_EQ(edit["prompts"]["texture"], "a 3d render of a gray creature with blue tail");
}

TEST(EditCliTest, LocalizationExrHasAFloatChannel) {
  const std::string out = SharedTinyEdit(kSeed);
  ASSERT_FALSE(out.empty());
  const CommandResult r = RunCommand({"exrheader", out + "/localization.exr"});
  ASSERT_NE(r.exit_code, 127) << "exrheader is missing (Debian package openexr; run tools/setup)";
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("channels"));
  EXPECT_THAT(r.out, HasSubstr("32-bit floating-point"));
  EXPECT_THAT(r.out, HasSubstr("(0 0) - (63 63)"));  // --export-res 64
}

TEST(EditCliTest, ResultGlbPassesTheKhronosValidator) {
  const std::string out = SharedTinyEdit(kSeed);
  ASSERT_FALSE(out.empty());
  const CommandResult r =
      RunCommand({"node", PB_SOURCE_DIR "/tools/validate_gltf.mjs", out + "/result.glb"});
  ASSERT_NE(r.exit_code, 127) << "node is missing: run tools/setup";
  ASSERT_NE(r.exit_code, 2) << "the validator could not run (run tools/setup):\n" << r.err;
  const Json report = Json::parse(r.out, nullptr, /*allow_exceptions=*/false);
  ASSERT_TRUE(report.is_object()) << Describe(r);
  EXPECT_EQ(report["numErrors"], 0) << report.dump(2);
  EXPECT_EQ(r.exit_code, 0) << Describe(r);
}

TEST(EditCliTest, SameSeedGivesIdenticalOutputs) {
  const std::string first = SharedTinyEdit(kSeed);
  ASSERT_FALSE(first.empty());
  ScratchDir dir;
  const CommandResult r = RunPaintbrush(TinyEditArgs(dir / "again", kSeed));
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  ExpectSameOutputs(first, dir / "again");
}

TEST(EditCliTest, OtherSeedGivesAnotherTexture) {
  const std::string a = SharedTinyEdit(kSeed);
  const std::string b = SharedTinyEdit(kSeed + 1);
  ASSERT_FALSE(a.empty());
  ASSERT_FALSE(b.empty());
  EXPECT_FALSE(ReadBytes(a + "/texture.png") == ReadBytes(b + "/texture.png"));
}

// A run killed after its first checkpoint and resumed ends exactly as an uninterrupted one.
TEST(EditCliTest, ResumeAfterAKillMatchesAnUninterruptedRun) {
  const std::string full = SharedTinyEdit(kSeed);
  ASSERT_FALSE(full.empty());
  ScratchDir dir;
  const std::string part = dir / "part";
  {
    Subprocess child(Paintbrush(TinyEditArgs(part, kSeed)));
    // Run it in 1 ms slices and look while it is stopped, so it cannot finish between looks.
    while (child.running()) {
      usleep(1000);
      child.Pause();
      if (CheckpointStep(part) >= 3) {
        child.Kill();
        break;
      }
      child.Continue();
    }
    const CommandResult killed = child.Wait();
    ASSERT_EQ(killed.signal, SIGKILL)
        << "finished before it could be interrupted: " << Describe(killed);
  }
  ASSERT_EQ(CheckpointStep(part), 3);
  ASSERT_FALSE(std::filesystem::exists(part + "/edit.json"));

  // A copy without the model file its checkpoint names shows that resuming reads the checkpoint.
  const std::string broken = dir / "broken";
  std::filesystem::copy(part, broken, std::filesystem::copy_options::recursive);
  const Json state = Json::parse(ReadBytes(part + "/checkpoint/state.json"), nullptr, false);
  const std::string model = state.is_object() ? state.value("model", "") : "";
  ASSERT_FALSE(model.empty()) << "state.json names no model file";
  ASSERT_TRUE(std::filesystem::remove(broken + "/checkpoint/" + model)) << model;

  const std::vector<CommandResult> resumed =
      RunCommands({Paintbrush({"edit", "--resume", part, "--quiet"}),
                   Paintbrush({"edit", "--resume", broken, "--quiet"})});
  EXPECT_GT(resumed[1].exit_code, 0) << Describe(resumed[1]);
  EXPECT_THAT(resumed[1].err, HasSubstr(model));
  EXPECT_FALSE(std::filesystem::exists(broken + "/edit.json"));
  ASSERT_EQ(resumed[0].exit_code, 0) << Describe(resumed[0]);
  ExpectSameOutputs(full, part);
}

TEST(EditCliTest, ResumeWithoutACheckpointNamesTheFile) {
  ScratchDir dir;
  const CommandResult r = RunPaintbrush({"edit", "--resume", dir.path()});
  EXPECT_GT(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.err, HasSubstr("state.json"));
}

// Each bad input: non-zero exit (not a crash), a message naming the problem, no output files.
TEST(EditCliTest, BadInputsFailCleanlyWithoutOutputs) {
  ScratchDir dir;
  const std::string plain_file = dir.Write("plain_file", "not a folder");
  const std::string bad_obj = dir.Write("bad.obj",
                                        "v 0 0 0\n"
                                        "v 1 0 0\n"
                                        "v 0 1 0\n"
                                        "f 1 2 9\n");
  const std::string bad_config = dir.Write("bad.yaml", "fields:\n  texture:\n    widht: 8\n");
  struct Case {
    std::string name;
    std::vector<std::string> flags;
    std::vector<std::string> message;
  };
  const std::vector<Case> cases = {
      {"empty_object", {"--object", ""}, {"object", "empty"}},
      {"long_edit", {"--edit", std::string(600, 'e')}, {"edit", "512"}},
      {"negative_lambda2", {"--lambda2", "-1"}, {"--lambda2", "[0, 10000]"}},
      {"nan_lambda1", {"--lambda1", "nan"}, {"--lambda1"}},
      {"zero_steps", {"--steps", "0"}, {"steps"}},
      {"text_steps", {"--steps", "many"}, {"--steps", "many"}},
      {"bogus_scorer", {"--scorer", "bogus"}, {"bogus"}},
      {"out_under_a_file", {"--out", plain_file + "/out"}, {plain_file}},
      {"missing_mesh", {"--mesh", dir / "missing.obj"}, {dir / "missing.obj"}},
      {"malformed_obj", {"--mesh", bad_obj}, {bad_obj, "index"}},
      {"unknown_flag", {"--colour", "red"}, {"--colour"}},
      {"unknown_config_key", {"--config", bad_config}, {bad_config, "fields.texture.widht"}},
      {"missing_config", {"--config", dir / "none.yaml"}, {dir / "none.yaml"}},
      {"alias_cycle", {"--config", dir.Write("cycle.yaml", "&a [*a]")}, {"cycle.yaml", "cycle"}},
      {"non_utf8_style", {"--style", "\xff red"}, {"style: not valid UTF-8"}},
      {"texture_res_named_as_flag", {"--texture-res", "5"}, {"--texture-res", "[8, 8192]"}},
      {"negative_threads", {"--config", dir.Write("threads.yaml", "render:\n  threads: -4\n")},
       {"render.threads", "[0, 256]"}},
      {"over_the_memory_budget", {"--memory-budget-mb", "64"}, {"estimated", "memory budget of 64 MiB"}},
  };
  std::vector<std::vector<std::string>> commands;
  for (const Case& c : cases) {
    // A later flag wins, so each case's flags override the tiny edit's.
    std::vector<std::string> args = TinyEditArgs(dir / c.name, kSeed);
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    commands.push_back(Paintbrush(args));
  }
  const std::vector<CommandResult> results = RunCommands(commands);
  for (size_t i = 0; i < cases.size(); ++i) {
    const Case& c = cases[i];
    const CommandResult& r = results[i];
    SCOPED_TRACE(c.name);
    EXPECT_GT(r.exit_code, 0) << Describe(r);
    for (const std::string& part : c.message) EXPECT_THAT(r.err, HasSubstr(part));
    EXPECT_THAT(r.out, Not(HasSubstr("done")));
    EXPECT_THAT(ListFiles(dir / c.name), IsEmpty());
  }
  EXPECT_EQ(ReadBytes(plain_file), "not a folder");
}

// A coordinator address where nothing listens: the error names the address and says that
// nothing answers there, not just "Deadline Exceeded".
TEST(SubmitCliTest, AClosedPortSaysNothingAnswersThere) {
  // Port 1 on loopback: privileged and unused, so the connection is refused.
  const std::vector<CommandResult> results = RunCommands({Paintbrush(
      {"submit", "--coordinator", "127.0.0.1:1", "--preset", "tiny", "--timeout-seconds", "2", "--quiet"})});
  const CommandResult& r = results[0];
  EXPECT_GT(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.err, HasSubstr("coordinator 127.0.0.1:1"));
  EXPECT_THAT(r.err, HasSubstr("nothing answers at that address"));
}

TEST(EditCliTest, PresetTinyAndTheLearnedBackendFlags) {
  const CommandResult r = RunPaintbrush({"edit", "--preset", "tiny", "--guidance", "12", "--stage-param",
                                         "weights=/somewhere,max_batch=8", "--print-config"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"scorer\": \"tiny\""));
  EXPECT_THAT(r.out, HasSubstr("\"guidance_scale\": 12.0"));
  EXPECT_THAT(r.out, HasSubstr("\"weights\": \"/somewhere\""));
  EXPECT_THAT(r.out, HasSubstr("\"max_batch\": \"8\""));
  const CommandResult bad = RunPaintbrush({"edit", "--preset", "tiny", "--stage-param", "weights", "--print-config"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_THAT(bad.err, HasSubstr("--stage-param: expected KEY=VALUE"));
  const CommandResult preset = RunPaintbrush({"edit", "--preset", "huge", "--print-config"});
  EXPECT_EQ(preset.exit_code, 2);
  EXPECT_THAT(preset.err, HasSubstr("expected paper, paper-hashgrid, fast, tiny or tiny-hashgrid"));
}

}  // namespace
}  // namespace pb::cli_test
