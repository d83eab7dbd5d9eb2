// `paintbrush coordinator`: the job service. Schedules edits over renderer processes and the
// shared scorer pools, keeps their records and checkpoints in a data folder.
#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/grpc_security.h"
#include "coordinator/coordinator_metrics.h"
#include "coordinator/edit_scheduler.h"
#include "coordinator/edit_service.h"
#include "scorer/scorer_client.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"
#include "tools/cli/edit_flags.h"

namespace pb::cli {
namespace {

int Fail(int code, const absl::Status& status) {
  std::fprintf(stderr, "paintbrush coordinator: %s\n", std::string(status.message()).c_str());
  return code;
}

}  // namespace

int CoordinatorCommand(int argc, char** argv) {
  // Blocked before any thread exists, so only the sigwait below sees them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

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
  args.Value("host", "ADDR", "address to listen on", "0.0.0.0")
      .Value("port", "P", "gRPC port; 0 picks a free one", "0")
      .Value("metrics-port", "Q", "/metrics port; 0 picks a free one, -1 serves none", "0")
      .Value("data", "DIR", "job store, meshes, checkpoints and results")
      .Value("renderers", "ADDRS",
             "renderer processes: host:port[,host:port...] or dns:///name:port")
      .Value("stage1", "ADDRS",
             "stage-1 scorer replicas: host:port[,host:port...] or dns:///name:port")
      .Value("stage2", "ADDRS", "stage-2 scorer replicas")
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
  SchedulerOptions options;
  ClientOptions scorer_options;
  CoordinatorServerOptions server_options;
  int port = 0, metrics_port = 0;
  absl::Status flags = [&]() -> absl::Status {
    ASSIGN_OR_RETURN(port, args.GetInt("port", 0, 65535));
    ASSIGN_OR_RETURN(metrics_port, args.GetInt("metrics-port", -1, 65535));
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
    for (const char* f : {"data", "renderers", "stage1", "stage2"})
      if (args.Get(f).empty())
        return absl::InvalidArgumentError(absl::StrCat("--", f, " is required"));
    return absl::OkStatus();
  }();
  if (!flags.ok()) return Fail(2, flags);
  if (!server_options.bearer_tokens.empty() && !server_options.tls.enabled())
    std::fprintf(stderr,
                 "WARNING: --token-file without --tls-cert: clients send their bearer tokens in "
                 "plaintext\n");
  options.data_dir = args.Get("data");
  options.renderers = absl::StrSplit(args.Get("renderers"), ',', absl::SkipEmpty());

  const std::string host = args.Get("host");
  CoordinatorMetrics metrics(2);
  options.on_step = [&metrics](double s) { metrics.RecordStep(s); };
  options.on_fanout = [&metrics](int stage, double s) { metrics.RecordFanout(stage, s); };
  options.on_failover = [&metrics] { metrics.RecordFailover(); };
  options.on_submit = [&metrics] { metrics.RecordSubmit(); };
  for (int stage = 1; stage <= 2; ++stage) {
    ClientOptions o = scorer_options;
    o.on_retry = [&metrics, stage](const absl::Status&) { metrics.RecordRetry(stage); };
    const std::string addresses = args.Get(absl::StrCat("stage", stage));
    // Scorers may still be loading their models (minutes on a GPU node): keep trying, and
    // still stop on SIGTERM meanwhile.
    auto pool = ConnectScorer(ScorerTarget(addresses), o);
    while (!pool.ok() && (absl::IsUnavailable(pool.status()) || absl::IsDeadlineExceeded(pool.status()))) {
      std::fprintf(stderr, "paintbrush coordinator: stage %d: %s; trying again\n", stage,
                   std::string(pool.status().message()).c_str());
      const timespec poll_only{0, 0};
      if (sigtimedwait(&signals, nullptr, &poll_only) > 0) return 0;
      pool = ConnectScorer(ScorerTarget(addresses), o);
    }
    if (!pool.ok()) return Fail(1, pool.status());
    if ((*pool)->info().stage != stage)
      return Fail(
          1, absl::InvalidArgumentError(absl::StrCat("--stage", stage, " ", addresses,
                                                     " serves stage ", (*pool)->info().stage)));
    std::fprintf(stderr, "stage %d: %s (%s, %d px)\n", stage, addresses.c_str(),
                 (*pool)->info().model_id.c_str(), (*pool)->info().resolution);
    options.stages.push_back(std::shared_ptr<CascadeStage>(std::move(pool).value()));
  }

  auto scheduler = EditScheduler::Create(options);
  if (!scheduler.ok()) return Fail(1, scheduler.status());
  int bound_metrics = -1;
  if (metrics_port >= 0) {
    auto m = metrics.Expose(absl::StrCat(host, ":", metrics_port));
    if (!m.ok()) return Fail(1, m.status());
    bound_metrics = *m;
  }
  CoordinatorServer server(scheduler->get());
  absl::StatusOr<int> bound = server.Start(absl::StrCat(host, ":", port), server_options);
  if (!bound.ok()) return Fail(1, bound.status());
  const std::string metrics_at =
      bound_metrics >= 0 ? absl::StrCat(host, ":", bound_metrics) : "none";
  std::printf("coordinator listening on %s:%d metrics %s\n", host.c_str(), *bound,
              metrics_at.c_str());
  std::fflush(stdout);

  // Gauges of the job table, refreshed for scrapes.
  std::atomic<bool> stop{false};
  std::thread gauges([&] {
    while (!stop.load()) {
      metrics.SetEdits((*scheduler)->CountByState(), (*scheduler)->queue_length(),
                       (*scheduler)->running());
      for (int i = 0; i < 10 && !stop.load(); ++i) absl::SleepFor(absl::Milliseconds(100));
    }
  });
  int signal = 0;
  sigwait(&signals, &signal);
  std::fprintf(stderr, "paintbrush coordinator: %s, draining\n", strsignal(signal));
  server.Shutdown();
  (*scheduler)->Shutdown();  // running edits checkpoint and stay unfinished
  stop.store(true);
  gauges.join();
  metrics.StopExposer();
  return 0;
}

}  // namespace pb::cli
