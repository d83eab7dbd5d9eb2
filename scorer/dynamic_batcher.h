/** @file dynamic_batcher.h
 *  @brief Triton-style dynamic batching in front of one CascadeStage: concurrent requests are
 *  queued and handed to the stage together in one ScoreMany call. */
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <thread>

#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "scorer/cascade_stage.h"

namespace pb {

struct BatcherOptions {
  /// Views per ScoreMany call; a request with more views is refused (RESOURCE_EXHAUSTED).
  int max_batch = 64;
  /// How long the oldest queued request may wait for company before its batch goes out even
  /// if not full. 0 takes whatever is queued when the stage is free.
  absl::Duration max_queue_delay = absl::Milliseconds(2);
  /// Queued requests (not yet computing) beyond which Submit refuses (RESOURCE_EXHAUSTED).
  int max_queue = 256;
};

/// Checks the limits are positive (names the field otherwise).
absl::Status ValidateBatcherOptions(const BatcherOptions& options);

/// What a submitted request ends with.
struct BatchResult {
  absl::StatusOr<ImageBatch> residuals;
  int batch_size = 0;  ///< views in the ScoreMany call; 0 when never computed
  absl::Duration queue_time;
  absl::Duration compute_time;
};

/// One worker thread owns the stage's forward passes. Requests wait in FIFO order; a batch goes
/// out when the queue holds max_batch views, when the oldest request has waited
/// max_queue_delay, or at once while draining. Requests whose deadline has passed or that were
/// cancelled are answered before compute and never reach the stage. Requests are passed to
/// ScoreMany unchanged (different prompts included), so batching does not change results.
class DynamicBatcher {
 public:
  using Ticket = uint64_t;
  using Done = std::function<void(BatchResult)>;

  /// `stage` must outlive the batcher. `on_batch`, if set, sees the views of every ScoreMany.
  DynamicBatcher(CascadeStage* stage, BatcherOptions options,
                 std::function<void(int views)> on_batch = nullptr);
  /// Shutdown().
  ~DynamicBatcher();
  DynamicBatcher(const DynamicBatcher&) = delete;
  DynamicBatcher& operator=(const DynamicBatcher&) = delete;

  /// Queues `request`; `done` runs exactly once, on the worker thread or (for refusals) inside
  /// Submit or Cancel. The ticket identifies the request to Cancel; 0 means it was refused.
  Ticket Submit(ScoreRequest request, absl::Time deadline, Done done);
  /// Answers a still-queued request with `reason` (CANCELLED, DEADLINE_EXCEEDED) without
  /// computing it; does nothing once its batch has started or it has been answered.
  void Cancel(Ticket ticket, absl::Status reason);
  /// Stops waiting for company: queued requests go out as soon as the stage is free.
  void Drain();
  /// Finishes the queued work and stops the worker; later Submits get UNAVAILABLE.
  void Shutdown();

  const BatcherOptions& options() const { return options_; }

 private:
  struct Pending {
    Ticket ticket;
    ScoreRequest request;
    int views;
    absl::Time deadline;
    absl::Time enqueued;
    Done done;
  };

  void Run();
  // Waits until a batch is due; false once stopped with nothing left to do.
  bool AwaitBatch() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  bool HasWorkOrStopping() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  bool ShouldWakeEarly() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  void Compute(std::deque<Pending>& batch);

  CascadeStage* const stage_;
  const BatcherOptions options_;
  const std::function<void(int)> on_batch_;

  absl::Mutex mutex_;
  std::deque<Pending> queue_ ABSL_GUARDED_BY(mutex_);
  int queued_views_ ABSL_GUARDED_BY(mutex_) = 0;
  Ticket next_ticket_ ABSL_GUARDED_BY(mutex_) = 1;
  bool draining_ ABSL_GUARDED_BY(mutex_) = false;
  bool stopping_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread worker_;
};

}  // namespace pb
