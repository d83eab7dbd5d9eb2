// Fixtures for the scorer service tests: requests, test backends, health probes, HTTP scrapes
// and a `paintbrush scorer` child process.
#pragma once

#include <sys/types.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "scorer/cascade_stage.h"

namespace pb::test {

/// Pixel (b,c,y,x) = ((7x + 3y + 11c + 5b) mod 64) / 64: exact in float32 and float16, and
/// easy to rebuild in another language (python_client.py). t = 400 + 13b, s = 250 + 9b,
/// seeds = seed_base + b.
ScoreRequest MakeRequest(int stage, int batch, int resolution, int lower_resolution,
                         const std::string& prompt, uint64_t seed_base = 1000);

/// A mock stage from MakeStage (fails the test on error).
std::unique_ptr<CascadeStage> MakeMockStage(const std::string& type, int stage, int resolution,
                                            int lower_resolution, int max_batch = 64);

/// Wraps a stage: records the prompt of every request that reaches compute, and optionally
/// blocks every ScoreMany on a gate or sleeps in it.
class InstrumentedStage : public CascadeStage {
 public:
  explicit InstrumentedStage(std::unique_ptr<CascadeStage> inner) : inner_(std::move(inner)) {}
  const StageInfo& info() const override { return inner_->info(); }
  absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) override;
  std::vector<absl::StatusOr<ImageBatch>> ScoreMany(
      const std::vector<const ScoreRequest*>& requests) override;

  /// Every ScoreMany sleeps this long before computing.
  void set_delay(absl::Duration delay) { delay_ = delay; }
  /// ScoreMany waits until Open() (and reports that it is waiting via entered()).
  void CloseGate();
  void Open();
  /// Notified when a ScoreMany has started waiting at a closed gate.
  bool WaitEntered(absl::Duration timeout);

  std::vector<std::string> computed_prompts() const;
  int score_many_calls() const { return calls_.load(); }

 private:
  std::unique_ptr<CascadeStage> inner_;
  absl::Duration delay_;
  mutable std::mutex mutex_;
  std::vector<std::string> prompts_;
  std::atomic<int> calls_{0};
  std::shared_ptr<absl::Notification> gate_, entered_;
};

/// grpc.health.v1 Check of `service` at `target`: the status name ("SERVING", "NOT_SERVING")
/// or the RPC's error code name ("NOT_FOUND", "UNAVAILABLE").
std::string CheckHealth(const std::string& target, const std::string& service);
/// Polls CheckHealth until it returns `want` or `timeout` passes; returns the last answer.
std::string AwaitHealth(const std::string& target, const std::string& service,
                        const std::string& want, absl::Duration timeout);

/// The value of the series `name` whose labels include every `labels` pair, in Prometheus text
/// format; -1 when there is none.
double MetricValue(const std::string& text, const std::string& name,
                   const std::vector<std::pair<std::string, std::string>>& labels);

/// GET `path` from 127.0.0.1:`port` over a plain socket; the body, or "" on failure.
std::string HttpGet(int port, const std::string& path);

/// Runs `command` through /bin/sh and returns its exit status and combined output.
struct CommandResult {
  int exit_code = -1;
  std::string output;
};
CommandResult RunCommand(const std::string& command);

/// `paintbrush scorer --host 127.0.0.1 --port 0 --metrics-port 0 ARGS...` as a child process.
class ScorerProcess {
 public:
  explicit ScorerProcess(const std::vector<std::string>& args);
  ~ScorerProcess();  // SIGKILL if still running

  /// Reads the "scorer listening on ..." line; false if it did not come within `timeout`.
  bool AwaitListening(absl::Duration timeout);
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }
  int port() const { return port_; }
  int metrics_port() const { return metrics_port_; }
  void Signal(int signal);
  /// waitpid with a timeout: the exit code, or -1 (still running / killed by a signal).
  int AwaitExit(absl::Duration timeout);

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  int port_ = 0, metrics_port_ = 0;
  bool exited_ = false;
};

}  // namespace pb::test
