// `paintbrush bench-edits`: the held-out local-edit benchmark of the tiny prior.
#include <algorithm>
#include <cstdio>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/atomic_file.h"
#include "prior/edit_benchmark.h"
#include "scorer/tiny_prior.h"
#include "scorer/tiny_stage.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"

namespace pb::cli {
namespace {

int Fail(int code, const absl::Status& st) {
  std::fprintf(stderr, "paintbrush bench-edits: %s\n", std::string(st.message()).c_str());
  return code;
}

}  // namespace

int BenchEditsCommand(int argc, char** argv) {
  RegisterTinyBackend();
  Args args("bench-edits",
            "Runs held-out local edits on builtin:creature with the tiny prior, once per method\n"
            "(sds, csd, series, independent, no-background), scores each against the ground-truth\n"
            "part and pattern, and writes OUT/table.md and OUT/table.csv (docs/benchmark.md).");
  args.Value("out", "DIR", "output folder")
      .Value("tasks", "FILE", "task list (JSON, the format --print-tasks shows); default: the held-out list")
      .Value("methods", "LIST", "comma-separated subset of sds,csd,series,independent,no-background")
      .Value("config", "FILE", "edit settings (JSON/YAML, as paintbrush edit --config) over preset tiny")
      .Value("steps", "N", "optimization steps per edit (default: preset tiny's)")
      .Value("seeds", "LIST", "comma-separated seeds; every (task, method) runs once per seed", "0,1,2")
      .Value("prior", "NAME", "tiny (the committed prior) or oracle (the pipeline's ceiling: a prior that knows each task's ground truth)", "tiny")
      .Value("oracle-phases", "K", "with --prior oracle: K > 1 knows the pattern but not its phase (a mixture of K shifts)", "1")
      .Value("weights", "DIR", "tiny prior folder", DefaultTinyPriorFolder())
      .Value("guidance", "G", "classifier-free guidance scale (default: preset tiny's, 30)")
      .Value("jobs", "N", "edits run side by side (each with --threads threads)", "1")
      .Value("threads", "N", "CPU threads per edit (0 = all cores; default 1 with --jobs > 1)")
      .Switch("no-outputs", "keep only the tables (no per-edit folders)")
      .Switch("print-tasks", "print the default task list and exit")
      .Switch("quiet", "no progress bars");
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(2, st);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  if (args.On("print-tasks")) {
    std::printf("%s", DefaultBenchTasksJson().c_str());
    return 0;
  }
  BenchOptions options;
  options.out = args.Get("out");
  if (options.out.empty()) return Fail(2, absl::InvalidArgumentError("--out DIR is required"));
  std::string text = DefaultBenchTasksJson(), source = "default tasks";
  if (args.Has("tasks")) {
    absl::StatusOr<std::string> file = ReadFile(args.Get("tasks"));
    if (!file.ok()) return Fail(2, file.status());
    text = *file;
    source = args.Get("tasks");
  }
  absl::StatusOr<std::vector<BenchTask>> tasks = ParseBenchTasks(text, source);
  if (!tasks.ok()) return Fail(2, tasks.status());
  options.tasks = *tasks;
  if (args.Has("methods")) options.methods = absl::StrSplit(args.Get("methods"), ',', absl::SkipWhitespace());
  if (absl::Status st = ApplyPreset("tiny", options.base); !st.ok()) return Fail(1, st);
  if (args.Has("config"))
    if (absl::Status st = LoadEditConfigFile(args.Get("config"), options.base); !st.ok()) return Fail(2, st);
  for (absl::string_view word : absl::StrSplit(args.Get("seeds"), ',', absl::SkipWhitespace())) {
    int seed;
    if (!absl::SimpleAtoi(word, &seed) || seed < 0)
      return Fail(2, absl::InvalidArgumentError(absl::StrCat("--seeds: \"", word, "\" is not an integer >= 0")));
    if (std::find(options.seeds.begin(), options.seeds.end(), uint64_t(seed)) != options.seeds.end())
      return Fail(2, absl::InvalidArgumentError(absl::StrCat("--seeds: ", seed, " appears twice")));
    options.seeds.push_back(uint64_t(seed));
  }
  if (options.seeds.empty()) return Fail(2, absl::InvalidArgumentError("--seeds: at least one seed"));
  if (args.Has("steps")) {
    auto steps = args.GetInt("steps", 1, 1000000);
    if (!steps.ok()) return Fail(2, steps.status());
    options.base.steps = *steps;
  }
  // The config file's per-stage settings stay (a stage-2 guidance scale, say); the flags,
  // when given, win, and the weights default to --weights' default.
  options.base.stage_params.resize(options.base.stage_resolutions.size());
  for (auto& p : options.base.stage_params)
    if (args.Has("weights") || !p.count("weights")) p["weights"] = args.Get("weights");
  if (args.Has("guidance")) {
    auto g = args.GetDouble("guidance");
    if (!g.ok()) return Fail(2, g.status());
    for (auto& p : options.base.stage_params) p["guidance_scale"] = args.Get("guidance");
  }
  auto jobs = args.GetInt("jobs", 1, 64);
  if (!jobs.ok()) return Fail(2, jobs.status());
  options.jobs = *jobs;
  options.base.model.threads = *jobs > 1 ? 1 : 0;
  if (args.Has("threads")) {
    auto threads = args.GetInt("threads", 0, 256);
    if (!threads.ok()) return Fail(2, threads.status());
    options.base.model.threads = *threads;
  }
  options.prior = args.Get("prior");
  auto phases = args.GetInt("oracle-phases", 1, 64);
  if (!phases.ok()) return Fail(2, phases.status());
  options.oracle_phases = *phases;
  options.keep_outputs = !args.On("no-outputs");
  options.quiet = args.On("quiet");
  absl::StatusOr<std::string> table = RunEditBenchmark(options);
  if (!table.ok()) return Fail(1, table.status());
  std::printf("%s\nwrote %s/table.md and %s/table.csv\n", table->c_str(), options.out.c_str(), options.out.c_str());
  return 0;
}

}  // namespace pb::cli
