#include "scorer/scorer_main.h"

#include <pthread.h>

#include <atomic>
#include <cstdio>
#include <cstring>
#include <thread>

#include "common/process_signals.h"
#include "scorer/tiny_stage.h"
#include "scorer/torchscript_stage.h"

namespace pb {

sigset_t BlockScorerSignals() { return BlockTerminationSignals({SIGUSR1}); }

absl::Status RunScorer(ScorerProcessOptions options, const sigset_t& signals) {
  options.server.metrics_address = options.listen.Metrics();
  RegisterTorchScriptBackend();
  RegisterTinyBackend();
  const StageConfig config = options.stage;
  ScorerServer server([config] { return CreateStage(config); });
  ASSIGN_OR_RETURN(const int bound, server.Start(options.listen.Grpc(), options.server));
  std::printf("scorer listening on %s\n", options.listen.Listening(bound, server.metrics_port()).c_str());
  std::fflush(stdout);

  // The waiter drains on a signal; a failed load wakes it with SIGUSR1 instead.
  std::atomic<bool> terminated{false};
  std::thread waiter([&] {
    const int signal = WaitForSignal(signals);
    if (signal != SIGUSR1) {
      terminated = true;
      std::fprintf(stderr, "paintbrush scorer: %s, draining\n", strsignal(signal));
    }
    server.Shutdown();
  });
  const absl::Status ready = server.WaitUntilReady();
  if (ready.ok())
    std::fprintf(stderr, "paintbrush scorer: stage %d serving (backend %s, warm-up done)\n", config.stage,
                 config.type.c_str());
  else if (!terminated)
    pthread_kill(waiter.native_handle(), SIGUSR1);
  server.Wait();
  waiter.join();
  return ready.ok() || terminated ? absl::OkStatus() : ready;
}

}  // namespace pb
