// `paintbrush scorer`: one cascade stage as a gRPC service (one process per stage replica); its
// flags, read into ScorerProcessOptions (scorer/scorer_main.h puts the process together).
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "scorer/scorer_main.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"
#include "tools/cli/edit_flags.h"

namespace pb::cli {
namespace {

constexpr char kParamFlag[] = "--param";

int Fail(int code, const absl::Status& status) {
  std::fprintf(stderr, "paintbrush scorer: %s\n", std::string(status.message()).c_str());
  return code;
}

// Args keeps one value per flag, so the repeatable --param key=value is taken out first.
absl::Status SplitParams(int argc, char** argv, std::vector<char*>& rest,
                         std::map<std::string, std::string>& params) {
  for (int i = 0; i < argc; ++i) {
    std::string value;
    if (std::strcmp(argv[i], kParamFlag) == 0) {
      if (i + 1 >= argc) return absl::InvalidArgumentError("--param needs a value (KEY=VALUE)");
      value = argv[++i];
    } else if (std::strncmp(argv[i], "--param=", 8) == 0) {
      value = argv[i] + 8;
    } else {
      rest.push_back(argv[i]);
      continue;
    }
    const size_t eq = value.find('=');
    if (eq == 0 || eq == std::string::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat("--param: expected KEY=VALUE, got \"", value, "\""));
    }
    params[value.substr(0, eq)] = value.substr(eq + 1);
  }
  return absl::OkStatus();
}

absl::Status ReadFlags(const Args& args, ScorerProcessOptions& process) {
  StageConfig& config = process.stage;
  ScorerServerOptions& options = process.server;
  ASSIGN_OR_RETURN(process.listen, ListenFromFlags(args));
  ASSIGN_OR_RETURN(config.stage, args.GetInt("stage", 1, 8));
  config.type = args.Get("backend");
  config.schedule = args.Get("schedule");
  // DeepFloyd IF's layout: stage I at 64^2, the super-resolution stages at 256^2 over 64^2.
  config.resolution = config.stage == 1 ? 64 : 256;
  config.lower_resolution = config.stage == 1 ? 0 : 64;
  if (config.type == "tiny") {  // the project's own prior: 16^2, then 64^2 over 16^2
    config.resolution = config.stage == 1 ? 16 : 64;
    config.lower_resolution = config.stage == 1 ? 0 : 16;
  }
  if (args.Has("resolution")) {
    ASSIGN_OR_RETURN(config.resolution, args.GetInt("resolution", 1, 4096));
  }
  if (args.Has("lower-resolution")) {
    ASSIGN_OR_RETURN(config.lower_resolution, args.GetInt("lower-resolution", 0, 4096));
  }
  if (args.Has("model")) config.params["model"] = args.Get("model");

  options.stage = config.stage;
  ASSIGN_OR_RETURN(options.batching.max_batch, args.GetInt("max-batch", 0, 4096));
  ASSIGN_OR_RETURN(options.batching.max_queue, args.GetInt("max-queue", 1, 1 << 20));
  ASSIGN_OR_RETURN(const double delay_ms, args.GetDouble("max-queue-delay-ms"));
  if (delay_ms < 0 || delay_ms > 60000) {
    return absl::InvalidArgumentError(
        absl::StrCat("--max-queue-delay-ms: expected [0, 60000], got ", delay_ms));
  }
  options.batching.max_queue_delay = absl::Microseconds(int64_t(delay_ms * 1000));
  ASSIGN_OR_RETURN(options.max_message_bytes,
                   args.GetInt("max-message-bytes", 1 << 20, 2047 << 20));
  ASSIGN_OR_RETURN(const int notice_ms, args.GetInt("drain-notice-ms", 0, 600000));
  options.drain_notice = absl::Milliseconds(notice_ms);
  ASSIGN_OR_RETURN(const int grace_s, args.GetInt("grace-seconds", 0, 3600));
  options.drain_grace = absl::Seconds(grace_s);
  ASSIGN_OR_RETURN(options.tls, ServerTlsFromFlags(args));
  return absl::OkStatus();
}

}  // namespace

int ScorerCommand(int argc, char** argv) {
  const sigset_t signals = BlockScorerSignals();
  Args args("scorer",
            "Serves one stage of the cascaded diffusion model over gRPC (paintbrush.v1.Scorer):\n"
            "dynamic batching, grpc.health.v1 (SERVING once the backend is loaded and warmed\n"
            "up), reflection, Prometheus /metrics, graceful drain on SIGTERM. Prints\n"
            "\"scorer listening on HOST:PORT metrics HOST:MPORT\" once bound.");
  args.Value("stage", "N", "1-based stage of the cascade", "1")
      .Value("backend", "TYPE", "tiny, zero, gaussian, region, mock or torchscript", "mock");
  AddListenFlags(args);
  args.Value("resolution", "R", "image size of this stage (default 64 for stage 1, else 256; tiny: 16, 64)")
      .Value("lower-resolution", "r", "image size of the stage below (default 0 / 64)")
      .Value("schedule", "NAME", "noise schedule: cosine or linear", "cosine")
      .Value("max-batch", "N", "views per forward pass; 0 takes the backend's", "0")
      .Value("max-queue-delay-ms", "D", "longest wait for a fuller batch", "2")
      .Value("max-queue", "N", "queued requests before RESOURCE_EXHAUSTED", "256")
      .Value("max-message-bytes", "B", "largest request or response", std::to_string(64 << 20))
      .Value("model", "DIR", "model folder (backend parameter `model`)")
      .Value("param", "KEY=VALUE", "backend parameter (repeatable)")
      .Value("drain-notice-ms", "MS", "on SIGTERM, NOT_SERVING this long before closing", "0")
      .Value("grace-seconds", "S", "on SIGTERM, time in-flight calls get to finish", "25");
  AddServerTlsFlags(args);
  std::vector<char*> rest;
  ScorerProcessOptions process;
  if (absl::Status st = SplitParams(argc, argv, rest, process.stage.params); !st.ok()) return Fail(2, st);
  if (absl::Status st = args.Parse(int(rest.size()), rest.data()); !st.ok()) return Fail(2, st);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  if (absl::Status st = ReadFlags(args, process); !st.ok()) return Fail(2, st);
  if (absl::Status st = RunScorer(std::move(process), signals); !st.ok()) return Fail(1, st);
  return 0;
}

}  // namespace pb::cli
