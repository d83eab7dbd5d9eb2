#include "coordinator/coordinator_main.h"

#include <atomic>
#include <cstdio>
#include <cstring>
#include <memory>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/process_signals.h"
#include "coordinator/internal/coordinator_metrics.h"

namespace pb {
namespace {

// Stage `stage`'s pool. Scorers may still be loading their models (minutes on a GPU node):
// keep trying, and still stop on a signal meanwhile (null then).
absl::StatusOr<std::unique_ptr<CascadeStage>> ConnectStage(int stage, const std::string& addresses,
                                                           ClientOptions options,
                                                           CoordinatorMetrics& metrics,
                                                           const sigset_t& signals) {
  options.on_retry = [&metrics, stage](const absl::Status&) { metrics.RecordRetry(stage); };
  auto pool = ConnectScorer(ScorerTarget(addresses), options);
  while (!pool.ok() && (absl::IsUnavailable(pool.status()) || absl::IsDeadlineExceeded(pool.status()))) {
    std::fprintf(stderr, "paintbrush coordinator: stage %d: %s; trying again\n", stage,
                 std::string(pool.status().message()).c_str());
    const timespec poll_only{0, 0};
    if (sigtimedwait(&signals, nullptr, &poll_only) > 0) return std::unique_ptr<CascadeStage>();
    pool = ConnectScorer(ScorerTarget(addresses), options);
  }
  if (!pool.ok()) return pool.status();
  if ((*pool)->info().stage != stage)
    return absl::InvalidArgumentError(absl::StrCat("--stage", stage, " ", addresses, " serves stage ",
                                                   (*pool)->info().stage));
  std::fprintf(stderr, "stage %d: %s (%s, %d px)\n", stage, addresses.c_str(),
               (*pool)->info().model_id.c_str(), (*pool)->info().resolution);
  return pool;
}

}  // namespace

absl::Status RunCoordinator(CoordinatorProcessOptions options, const sigset_t& signals) {
  CoordinatorMetrics metrics(int(options.stage_addresses.size()));
  SchedulerOptions& scheduler_options = options.scheduler;
  scheduler_options.on_step = [&metrics](double s) { metrics.RecordStep(s); };
  scheduler_options.on_fanout = [&metrics](int stage, double s) { metrics.RecordFanout(stage, s); };
  scheduler_options.on_failover = [&metrics] { metrics.RecordFailover(); };
  scheduler_options.on_submit = [&metrics] { metrics.RecordSubmit(); };
  for (size_t i = 0; i < options.stage_addresses.size(); ++i) {
    ASSIGN_OR_RETURN(std::unique_ptr<CascadeStage> pool,
                     ConnectStage(int(i) + 1, options.stage_addresses[i], options.scorer, metrics, signals));
    if (pool == nullptr) return absl::OkStatus();  // a signal while connecting
    scheduler_options.stages.push_back(std::shared_ptr<CascadeStage>(std::move(pool)));
  }

  ASSIGN_OR_RETURN(std::unique_ptr<EditScheduler> scheduler, EditScheduler::Create(scheduler_options));
  options.server.metrics_address = options.listen.Metrics();
  options.server.metrics = metrics.registry();
  options.server.on_call_end = [&metrics](const std::string& method, absl::StatusCode code, absl::Duration d) {
    metrics.RecordRequest(method, code, d);
  };
  CoordinatorServer server(scheduler.get());
  ASSIGN_OR_RETURN(const int bound, server.Start(options.listen.Grpc(), options.server));
  std::printf("coordinator listening on %s\n", options.listen.Listening(bound, server.metrics_port()).c_str());
  std::fflush(stdout);

  // Gauges of the job table, refreshed for scrapes.
  std::atomic<bool> stop{false};
  std::thread gauges([&] {
    while (!stop.load()) {
      metrics.SetEdits(scheduler->CountByState(), scheduler->queue_length(), scheduler->running());
      for (int i = 0; i < 10 && !stop.load(); ++i) absl::SleepFor(absl::Milliseconds(100));
    }
  });
  const int signal = WaitForSignal(signals);
  std::fprintf(stderr, "paintbrush coordinator: %s, draining\n", strsignal(signal));
  server.Shutdown();
  scheduler->Shutdown();  // running edits checkpoint and stay unfinished
  stop.store(true);
  gauges.join();
  return absl::OkStatus();
}

}  // namespace pb
