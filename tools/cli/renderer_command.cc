// `paintbrush renderer`: a renderer process holding several edits' models for a coordinator.
#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "coordinator/edit_config.h"
#include "renderer/renderer_server.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"
#include "tools/cli/edit_flags.h"

namespace pb::cli {
namespace {

int Fail(int code, const absl::Status& status) {
  std::fprintf(stderr, "paintbrush renderer: %s\n", std::string(status.message()).c_str());
  return code;
}

absl::Status ReadFlags(const Args& args, RendererServerOptions& options, int& port,
                       int& metrics_port) {
  ASSIGN_OR_RETURN(port, args.GetInt("port", 0, 65535));
  ASSIGN_OR_RETURN(metrics_port, args.GetInt("metrics-port", -1, 65535));
  ASSIGN_OR_RETURN(const int budget_mb, args.GetInt("memory-budget-mb", 1, 1 << 24));
  options.memory_budget_bytes = int64_t(budget_mb) << 20;
  ASSIGN_OR_RETURN(options.max_message_bytes,
                   args.GetInt("max-message-bytes", 1 << 20, 2047 << 20));
  ASSIGN_OR_RETURN(options.compute_slots, args.GetInt("compute-slots", 1, 256));
  ASSIGN_OR_RETURN(const int grace_s, args.GetInt("grace-seconds", 0, 3600));
  options.drain_grace = absl::Seconds(grace_s);
  ASSIGN_OR_RETURN(options.tls, ServerTlsFromFlags(args));
  return absl::OkStatus();
}

}  // namespace

int RendererCommand(int argc, char** argv) {
  // Blocked before any thread exists, so every thread inherits the mask and only sigwait below
  // sees them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  Args args("renderer",
            "Serves edits' renderers/optimizers over gRPC (paintbrush.v1.Renderer): Open,\n"
            "Render, Apply, Checkpoint, Export, Close; several edits per process within a\n"
            "memory budget. grpc.health.v1 is SERVING once listening; reflection; Prometheus\n"
            "/metrics; graceful drain on SIGTERM. Prints\n"
            "\"renderer listening on HOST:PORT metrics HOST:MPORT\" once bound.");
  args.Value("host", "ADDR", "address to listen on", "0.0.0.0")
      .Value("port", "P", "gRPC port; 0 picks a free one", "0")
      .Value("metrics-port", "Q", "/metrics port; 0 picks a free one, -1 serves none", "0")
      .Value("memory-budget-mb", "N", "estimated memory all open edits may take", "8192")
      .Value("compute-slots", "N", "edits computing at once (one edit already uses every core)", "1")
      .Value("max-message-bytes", "B", "largest request or response", std::to_string(256 << 20))
      .Value("grace-seconds", "S", "on SIGTERM, time in-flight calls get to finish", "25");
  AddServerTlsFlags(args);
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(2, st);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  RendererServerOptions options;
  options.decode_model_spec = DecodeModelSpec;
  int port = 0, metrics_port = 0;
  if (absl::Status st = ReadFlags(args, options, port, metrics_port); !st.ok()) {
    return Fail(2, st);
  }
  const std::string host = args.Get("host");
  if (metrics_port >= 0) options.metrics_address = absl::StrCat(host, ":", metrics_port);

  RendererServer server;
  absl::StatusOr<int> bound = server.Start(absl::StrCat(host, ":", port), options);
  if (!bound.ok()) return Fail(1, bound.status());
  const std::string metrics =
      metrics_port >= 0 ? absl::StrCat(host, ":", server.metrics_port()) : "none";
  std::printf("renderer listening on %s:%d metrics %s\n", host.c_str(), *bound, metrics.c_str());
  std::fflush(stdout);

  std::thread waiter([&] {
    int signal = 0;
    sigwait(&signals, &signal);
    std::fprintf(stderr, "paintbrush renderer: %s, draining\n", strsignal(signal));
    server.Shutdown();
  });
  server.Wait();
  waiter.join();
  return 0;
}

}  // namespace pb::cli
