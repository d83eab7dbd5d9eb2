// `paintbrush coordinator`: the job service's flags; coordinator/coordinator_main.h puts the
// process together.
#include <algorithm>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/grpc_security.h"
#include "common/process_signals.h"
#include "coordinator/coordinator_main.h"
#include "coordinator/edit_config.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"
#include "tools/cli/edit_flags.h"

namespace pb::cli {
namespace {

int Fail(int code, const absl::Status& status) {
  std::fprintf(stderr, "paintbrush coordinator: %s\n", std::string(status.message()).c_str());
  return code;
}

absl::Status ReadFlags(const Args& args, CoordinatorProcessOptions& process) {
  SchedulerOptions& options = process.scheduler;
  ClientOptions& scorer_options = process.scorer;
  CoordinatorServerOptions& server_options = process.server;
  ASSIGN_OR_RETURN(options.max_running, args.GetInt("max-running", 1, 1024));
  ASSIGN_OR_RETURN(options.max_attempts, args.GetInt("max-attempts", 1, 1000));
  ASSIGN_OR_RETURN(options.keep_ended_views, args.GetInt("keep-ended-views", 0, 1 << 24));
  ASSIGN_OR_RETURN(const int score_ms, args.GetInt("score-timeout-ms", 1, 3600 * 1000));
  scorer_options.timeout = absl::Milliseconds(score_ms);
  ASSIGN_OR_RETURN(scorer_options.attempts, args.GetInt("score-attempts", 1, 100));
  ASSIGN_OR_RETURN(const int keepalive, args.GetInt("keepalive-seconds", 1, 3600));
  scorer_options.keepalive_time = absl::Seconds(keepalive);
  ASSIGN_OR_RETURN(const int connect, args.GetInt("connect-timeout-seconds", 1, 3600));
  scorer_options.connect_timeout = absl::Seconds(connect);
  ASSIGN_OR_RETURN(const int renderer_s, args.GetInt("renderer-timeout-seconds", 1, 3600));
  options.renderer_options.timeout = absl::Seconds(renderer_s);
  ASSIGN_OR_RETURN(options.limits.max_steps, args.GetInt("max-steps", 1, 1 << 30));
  ASSIGN_OR_RETURN(options.limits.max_views, args.GetInt("max-views", 1, 1024));
  ASSIGN_OR_RETURN(const int max_res, args.GetInt("max-resolution", 16, 1 << 15));
  options.limits.max_texture_resolution = options.limits.max_export_resolution = max_res;
  ASSIGN_OR_RETURN(const int mesh_mb, args.GetInt("max-mesh-mb", 1, 1 << 20));
  options.limits.max_mesh_bytes = int64_t(mesh_mb) << 20;
  server_options.max_message_bytes =
      int(std::min<int64_t>(int64_t(mesh_mb + 64) << 20, 2047 << 20));
  ASSIGN_OR_RETURN(const int grace, args.GetInt("grace-seconds", 0, 3600));
  server_options.drain_grace = absl::Seconds(grace);
  ASSIGN_OR_RETURN(server_options.tls, ServerTlsFromFlags(args));
  ASSIGN_OR_RETURN(scorer_options.tls, ClientTlsFromFlags(args));
  options.renderer_options.tls = scorer_options.tls;
  if (args.Has("token-file")) {
    absl::StatusOr<std::vector<std::string>> tokens = ReadTokenFile(args.Get("token-file"));
    if (!tokens.ok())
      return absl::InvalidArgumentError(
          absl::StrCat("--token-file: ", tokens.status().message()));
    server_options.bearer_tokens = *std::move(tokens);
  }
  for (const char* f : {"data", "renderers", "stage1"})
    if (args.Get(f).empty())
      return absl::InvalidArgumentError(absl::StrCat("--", f, " is required"));
  options.data_dir = args.Get("data");
  options.renderers = absl::StrSplit(args.Get("renderers"), ',', absl::SkipEmpty());
  ASSIGN_OR_RETURN(process.listen, ListenFromFlags(args));
  ASSIGN_OR_RETURN(const auto stages, args.GetNumbered("stage"));
  for (const auto& [n, addresses] : stages) {
    if (addresses.empty()) return absl::InvalidArgumentError(absl::StrCat("--stage", n, ": no address"));
    process.stage_addresses.push_back(addresses);
  }
  return absl::OkStatus();
}

}  // namespace

int CoordinatorCommand(int argc, char** argv) {
  const sigset_t signals = BlockTerminationSignals();

  Args args(
      "coordinator",
      "Serves paintbrush.v1.EditService (Submit, Get, Watch, Cancel, List): runs many edits at\n"
      "once over renderer processes and per-stage scorer pools, fails edits over to another\n"
      "renderer from their checkpoints, and keeps jobs (SQLite) and checkpoints in --data, so a\n"
      "restarted coordinator resumes every unfinished edit. grpc.health.v1, reflection,\n"
      "Prometheus /metrics; on SIGTERM running edits checkpoint and stay queued. Prints\n"
      "\"coordinator listening on HOST:PORT metrics HOST:MPORT\" once bound. TLS: the\n"
      "--tls-cert/--tls-key/--tls-client-ca flags secure EditService, the --tls-ca and\n"
      "--tls-client-* flags its calls to renderers and scorers (docs/security.md).");
  AddListenFlags(args);
  args.Value("data", "DIR", "job store, meshes, checkpoints and results")
      .Value("renderers", "ADDRS",
             "renderer processes: host:port[,host:port...] or dns:///name:port")
      .Numbered("stage", int(config_range::kCascadeStages.hi), "ADDRS",
                "stage-N scorer replicas, one flag per cascade stage from 1: host:port[,host:port...] or "
                "dns:///name:port")
      .Value("max-running", "N", "edits optimized at once", "8")
      .Value("max-attempts", "N",
             "starts of one edit (renderer failovers included) before it fails", "6")
      .Value("keep-ended-views", "N",
             "ended edits kept in memory (older ones are read from the store)", "256")
      .Value("score-timeout-ms", "MS", "deadline of one Score attempt", "30000")
      .Value("score-attempts", "N", "attempts per Score call (each may go to another replica)", "4")
      .Value("keepalive-seconds", "S", "ping interval that finds dead scorer connections", "30")
      .Value("renderer-timeout-seconds", "S", "deadline of Render, Apply and Checkpoint calls",
             "120")
      .Value("connect-timeout-seconds", "S", "one try to reach a scorer pool at start (it keeps trying until SIGTERM)", "60")
      .Value("max-steps", "N", "largest `steps` a client may ask for", "20000")
      .Value("max-views", "N", "largest `views` a client may ask for", "16")
      .Value("max-resolution", "PX", "largest texture or export resolution a client may ask for",
             "4096")
      .Value("max-mesh-mb", "N", "largest mesh upload", "256")
      .Value("grace-seconds", "S", "on SIGTERM, time in-flight calls get to finish", "10")
      .Value("token-file", "FILE",
             "EditService calls must carry one of the bearer tokens in FILE (one per line)");
  AddServerTlsFlags(args);
  AddClientTlsFlags(args);
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(2, st);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  CoordinatorProcessOptions process;
  if (absl::Status st = ReadFlags(args, process); !st.ok()) return Fail(2, st);
  if (!process.server.bearer_tokens.empty() && !process.server.tls.enabled())
    std::fprintf(stderr,
                 "WARNING: --token-file without --tls-cert: clients send their bearer tokens in "
                 "plaintext\n");
  if (absl::Status st = RunCoordinator(std::move(process), signals); !st.ok()) return Fail(1, st);
  return 0;
}

}  // namespace pb::cli
