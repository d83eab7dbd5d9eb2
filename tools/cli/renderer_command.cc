// `paintbrush renderer`: a renderer process holding several edits' models for a coordinator; its
// flags, read into RendererProcessOptions (renderer/renderer_main.h puts the process together).
#include <cstdio>
#include <string>
#include <utility>

#include "common/process_signals.h"
#include "coordinator/edit_config.h"
#include "renderer/renderer_main.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"
#include "tools/cli/edit_flags.h"

namespace pb::cli {
namespace {

int Fail(int code, const absl::Status& status) {
  std::fprintf(stderr, "paintbrush renderer: %s\n", std::string(status.message()).c_str());
  return code;
}

absl::Status ReadFlags(const Args& args, RendererProcessOptions& process) {
  RendererServerOptions& options = process.server;
  ASSIGN_OR_RETURN(process.listen, ListenFromFlags(args));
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
  const sigset_t signals = BlockTerminationSignals();
  Args args("renderer",
            "Serves edits' renderers/optimizers over gRPC (paintbrush.v1.Renderer): Open,\n"
            "Render, Apply, Checkpoint, Export, Close; several edits per process within a\n"
            "memory budget. grpc.health.v1 is SERVING once listening; reflection; Prometheus\n"
            "/metrics; graceful drain on SIGTERM. Prints\n"
            "\"renderer listening on HOST:PORT metrics HOST:MPORT\" once bound.");
  AddListenFlags(args);
  args.Value("memory-budget-mb", "N", "estimated memory all open edits may take", "8192")
      .Value("compute-slots", "N", "edits computing at once (one edit already uses every core)", "1")
      .Value("max-message-bytes", "B", "largest request or response", std::to_string(256 << 20))
      .Value("grace-seconds", "S", "on SIGTERM, time in-flight calls get to finish", "25");
  AddServerTlsFlags(args);
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) return Fail(2, st);
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  RendererProcessOptions process;
  process.server.decode_model_spec = DecodeModelSpec;  // the edit config's schema, from coordinator/
  if (absl::Status st = ReadFlags(args, process); !st.ok()) return Fail(2, st);
  if (absl::Status st = RunRenderer(std::move(process), signals); !st.ok()) return Fail(1, st);
  return 0;
}

}  // namespace pb::cli
