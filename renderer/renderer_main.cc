#include "renderer/renderer_main.h"

#include <cstdio>
#include <cstring>

#include "common/process_signals.h"

namespace pb {

absl::Status RunRenderer(RendererProcessOptions options, const sigset_t& signals) {
  options.server.metrics_address = options.listen.Metrics();
  RendererServer server;
  ASSIGN_OR_RETURN(const int bound, server.Start(options.listen.Grpc(), options.server));
  std::printf("renderer listening on %s\n", options.listen.Listening(bound, server.metrics_port()).c_str());
  std::fflush(stdout);
  const int signal = WaitForSignal(signals);
  std::fprintf(stderr, "paintbrush renderer: %s, draining\n", strsignal(signal));
  server.Shutdown();
  return absl::OkStatus();
}

}  // namespace pb
