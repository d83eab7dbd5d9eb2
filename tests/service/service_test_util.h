// Fixtures for the scorer service tests: requests, test backends and the arguments of a
// `paintbrush scorer` child process.
#pragma once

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

/// A mock stage from CreateStage (fails the test on error).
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

/// `scorer --host 127.0.0.1 --port 0 --metrics-port 0 FLAGS...`: the arguments of a
/// test_support::ChildProcess scorer on loopback, both ports picked by the system.
std::vector<std::string> LoopbackScorerArgs(const std::vector<std::string>& flags);

}  // namespace pb::test
