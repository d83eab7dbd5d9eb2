#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/atomic_file.h"
#include "common/machine_memory.h"
#include "coordinator/edit_config.h"
#include "coordinator/edit_loop.h"
#include "scorer/scorer_client.h"
#include "scorer/tiny_prior.h"
#include "scorer/tiny_stage.h"
#include "scorer/torchscript_stage.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"
#include "tools/cli/edit_flags.h"

namespace pb::cli {
namespace {

int Fail(const absl::Status& st, int code = 1) {
  std::fprintf(stderr, "paintbrush edit: %s\n", std::string(st.message()).c_str());
  return code;
}

bool EveryStageRemote(const EditConfig& config) {
  if (config.stage_types.empty()) return config.scorer == "grpc";
  return std::all_of(config.stage_types.begin(), config.stage_types.end(),
                     [](const std::string& type) { return type == "grpc"; });
}

// Some stage is scored by one of the analytic mocks of scorer/internal/mock_stages.h.
bool ScoresWithMock(const EditConfig& config) {
  auto mock = [](const std::string& type) {
    return type == "mock" || type == "region" || type == "gaussian" || type == "zero";
  };
  if (config.stage_types.empty()) return mock(config.scorer);
  return std::any_of(config.stage_types.begin(), config.stage_types.end(), mock);
}

}  // namespace

int EditCommand(int argc, char** argv) {
  RegisterTorchScriptBackend();
  RegisterTinyBackend();
  Args args(
      "edit",
      "Runs one local edit (all three fields, every cascade stage) in this process and writes\n"
      "localization.exr/.png, texture.png, background.png, result.glb, progress.png and "
      "edit.json.");
  AddEditFlags(args, /*local=*/true);
  args.Value("out", "DIR", "output folder")
      .Value("resume", "DIR",
             "continue the run whose outputs are in DIR (its checkpoint and config)")
      .Value("memory-budget-mb", "N", "refuse an edit whose estimated memory is over N MiB (default: 80% of the machine's)")
      .Switch("print-config", "print the full config (defaults + preset + file + flags) and exit")
      .Switch("quiet", "no progress bar");
  AddClientTlsFlags(args);
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(st, 2);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }

  EditConfig config;
  const std::string resume = args.Get("resume");
  if (!resume.empty()) {
    // The run continues exactly as it was configured; only where it writes and how it shows may
    // change.
    for (const std::string& f : EditFlagNames())
      if (args.Has(f))
        return Fail(absl::InvalidArgumentError(
                        absl::StrCat("--", f,
                                     " cannot be combined with --resume: a resumed "
                                     "run keeps the config stored in its checkpoint")),
                    2);
    auto stored = EditLoop::ReadCheckpointConfig(resume);
    if (!stored.ok()) return Fail(stored.status());
    config = *stored;
    // Scoring is a pure function of the request, so a resumed run may use other scorer replicas.
    auto stage_flags = args.GetNumbered("stage");
    if (!stage_flags.ok()) return Fail(stage_flags.status(), 2);
    for (const auto& [i, addresses] : *stage_flags)
      if (int(config.stage_addresses.size()) >= i) config.stage_addresses[i - 1] = addresses;
  } else {
    if (absl::Status st = BuildEditConfig(args, config); !st.ok()) return Fail(st, 2);
    // The analytic mock knows no words: say so when the user did not ask for it by name.
    if (ScoresWithMock(config) && !args.Has("scorer") && !args.Has("config"))
      std::fprintf(stderr,
                   "NOTE: scorer %s, an analytic mock that ignores the prompt (no learned prior is loaded;\n"
                   "      it pulls the top of the object towards the prompt's colour, to show the pipeline end\n"
                   "      to end). For a prior that reads the prompt: no --preset (the tiny prior, or DeepFloyd\n"
                   "      IF with --if-models DIR), --preset tiny, or --scorer.\n",
                   config.scorer.c_str());
  }
  if (absl::Status st = ValidateEditConfig(config); !st.ok()) return Fail(st, 2);
  absl::StatusOr<TlsOptions> tls = ClientTlsFromFlags(args);
  if (!tls.ok()) return Fail(tls.status(), 2);
  if (tls->enabled() && !EveryStageRemote(config))
    return Fail(
        absl::InvalidArgumentError(
            "--tls-ca and --tls-client-* need every stage scored over gRPC (--scorer grpc)"),
        2);
  if (args.On("print-config")) {
    std::printf("%s\n", EditConfigToJson(config).c_str());
    return 0;
  }
  // Refused before anything is written, rather than killed for memory halfway through.
  int64_t budget = DefaultMemoryBudgetBytes();
  std::string budget_name = "--memory-budget-mb, by default 80% of this machine's memory";
  if (args.Has("memory-budget-mb")) {
    auto mb = args.GetInt("memory-budget-mb", 1, 1 << 24);
    if (!mb.ok()) return Fail(mb.status(), 2);
    budget = int64_t(*mb) << 20;
    budget_name = "--memory-budget-mb";
  }
  if (absl::Status st = CheckEditMemory(config, budget, budget_name); !st.ok()) return Fail(st, 2);
  std::string out = args.Get("out");
  if (out.empty()) out = resume;
  if (out.empty()) return Fail(absl::InvalidArgumentError("--out DIR is required"), 2);

  if (config.scorer == "grpc")
    for (size_t i = 0; i < config.stage_addresses.size(); ++i)
      std::fprintf(stderr, "stage %zu: remote scorers %s\n", i + 1,
                   config.stage_addresses[i].c_str());
  std::fprintf(stderr, "paintbrush edit: %s, %d steps, seed %llu -> %s\n", config.mesh.c_str(),
               config.steps, (unsigned long long)config.seed, out.c_str());
  RunOptions options;
  options.out_dir = out;
  options.progress_bar = !args.On("quiet");
  ClientOptions remote;
  remote.tls = *tls;
  absl::StatusOr<EditResult> result = RunLocalEdit(config, options, resume, remote);
  if (!result.ok()) return Fail(result.status());
  std::printf(
      "done: %d steps; outputs in %s (localization.exr, texture.png, background.png, result.glb, "
      "progress.png, edit.json)\n",
      result->steps_done, out.c_str());
  return 0;
}

}  // namespace pb::cli
