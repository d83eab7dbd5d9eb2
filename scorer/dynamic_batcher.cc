#include "scorer/dynamic_batcher.h"

#include <algorithm>
#include <exception>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace pb {

absl::Status ValidateBatcherOptions(const BatcherOptions& options) {
  if (options.max_batch < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_batch: expected at least 1 view, got ", options.max_batch));
  }
  if (options.max_queue < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_queue: expected at least 1 request, got ", options.max_queue));
  }
  if (options.max_queue_delay < absl::ZeroDuration()) {
    return absl::InvalidArgumentError(absl::StrCat("max_queue_delay: expected >= 0, got ",
                                                   absl::FormatDuration(options.max_queue_delay)));
  }
  return absl::OkStatus();
}

DynamicBatcher::DynamicBatcher(CascadeStage* stage, BatcherOptions options,
                               std::function<void(int views)> on_batch)
    : stage_(stage), options_(options), on_batch_(std::move(on_batch)) {
  worker_ = std::thread([this] { Run(); });
}

DynamicBatcher::~DynamicBatcher() { Shutdown(); }

DynamicBatcher::Ticket DynamicBatcher::Submit(ScoreRequest request, absl::Time deadline,
                                              Done done) {
  const int views = std::max(1, request.images.batch);
  absl::Status refusal;
  Ticket ticket = 0;
  if (request.images.batch > options_.max_batch) {
    refusal = absl::ResourceExhaustedError(absl::StrCat("images: batch ", request.images.batch,
                                                        " exceeds the scorer's max_batch ",
                                                        options_.max_batch, "; split the request"));
  } else {
    absl::MutexLock lock(&mutex_);
    if (stopping_) {
      refusal = absl::UnavailableError("scorer is shutting down; retry on another replica");
    } else if (int(queue_.size()) >= options_.max_queue) {
      refusal = absl::ResourceExhaustedError(
          absl::StrCat("queue: ", queue_.size(), " requests already waiting (max_queue ",
                       options_.max_queue, "); retry later or add replicas"));
    } else {
      ticket = next_ticket_++;
      queued_views_ += views;
      queue_.push_back(
          Pending{ticket, std::move(request), views, deadline, absl::Now(), std::move(done)});
      return ticket;
    }
  }
  done(BatchResult{std::move(refusal), 0, absl::ZeroDuration(), absl::ZeroDuration()});
  return 0;
}

void DynamicBatcher::Cancel(Ticket ticket, absl::Status reason) {
  Done done;
  absl::Time enqueued;
  {
    absl::MutexLock lock(&mutex_);
    const auto it = std::find_if(queue_.begin(), queue_.end(),
                                 [ticket](const Pending& p) { return p.ticket == ticket; });
    if (it == queue_.end()) return;
    queued_views_ -= it->views;
    done = std::move(it->done);
    enqueued = it->enqueued;
    queue_.erase(it);
  }
  done(BatchResult{std::move(reason), 0, absl::Now() - enqueued, absl::ZeroDuration()});
}

void DynamicBatcher::Drain() {
  absl::MutexLock lock(&mutex_);
  draining_ = true;
}

void DynamicBatcher::Shutdown() {
  {
    absl::MutexLock lock(&mutex_);
    stopping_ = true;
  }
  if (worker_.joinable() && worker_.get_id() != std::this_thread::get_id()) worker_.join();
}

bool DynamicBatcher::HasWorkOrStopping() const { return stopping_ || !queue_.empty(); }

// Everything that makes waiting for the oldest request's delay pointless.
bool DynamicBatcher::ShouldWakeEarly() const {
  return stopping_ || draining_ || queue_.empty() || queued_views_ >= options_.max_batch;
}

bool DynamicBatcher::AwaitBatch() {
  while (true) {
    mutex_.Await(absl::Condition(this, &DynamicBatcher::HasWorkOrStopping));
    if (queue_.empty()) return false;
    if (ShouldWakeEarly()) return true;
    // The front may change while waiting (cancellation), so re-derive its flush time.
    const absl::Time flush_at = queue_.front().enqueued + options_.max_queue_delay;
    if (absl::Now() >= flush_at) return true;
    mutex_.AwaitWithDeadline(absl::Condition(this, &DynamicBatcher::ShouldWakeEarly), flush_at);
  }
}

void DynamicBatcher::Run() {
  while (true) {
    std::deque<Pending> batch, expired;
    {
      absl::MutexLock lock(&mutex_);
      if (!AwaitBatch()) return;
      const absl::Time now = absl::Now();
      int views = 0;
      while (!queue_.empty()) {
        Pending& next = queue_.front();
        const bool is_expired = next.deadline <= now;
        if (!is_expired && views + next.views > options_.max_batch) break;
        queued_views_ -= next.views;
        if (is_expired) {
          expired.push_back(std::move(next));
        } else {
          views += next.views;
          batch.push_back(std::move(next));
        }
        queue_.pop_front();
      }
    }
    for (Pending& p : expired) {
      const absl::Duration waited = absl::Now() - p.enqueued;
      p.done(BatchResult{absl::DeadlineExceededError(
                             absl::StrCat("deadline passed after ", absl::FormatDuration(waited),
                                          " in the scorer's queue; not computed")),
                         0, waited, absl::ZeroDuration()});
    }
    if (!batch.empty()) Compute(batch);
  }
}

void DynamicBatcher::Compute(std::deque<Pending>& batch) {
  std::vector<const ScoreRequest*> requests;
  int views = 0;
  for (const Pending& p : batch) {
    requests.push_back(&p.request);
    views += p.views;
  }
  if (on_batch_) on_batch_(views);
  const absl::Time start = absl::Now();
  std::vector<absl::StatusOr<ImageBatch>> results;
  // Backends may throw (LibTorch's c10::Error); this is the last place to turn it into a status.
  try {
    results = stage_->ScoreMany(requests);
  } catch (const std::exception& e) {
    results.assign(requests.size(),
                   absl::InternalError(
                       absl::StrCat("backend ", stage_->info().model_id, " threw: ", e.what())));
  }
  if (results.size() != requests.size()) {
    results.assign(requests.size(),
                   absl::InternalError(absl::StrCat("backend ", stage_->info().model_id,
                                                    " returned ", results.size(), " results for ",
                                                    requests.size(), " requests")));
  }
  const absl::Time end = absl::Now();
  for (size_t i = 0; i < batch.size(); ++i) {
    batch[i].done(
        BatchResult{std::move(results[i]), views, start - batch[i].enqueued, end - start});
  }
}

}  // namespace pb
