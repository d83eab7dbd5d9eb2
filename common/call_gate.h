/** @file call_gate.h
 *  @brief What a server's graceful drain waits for: the calls in flight, not the idle
 *  connections (gRPC's own Shutdown(deadline) waits for those too, and a hung client never
 *  closes). Whether a call is served is decided on arrival: one that arrived before the drain
 *  began is served, one arriving after is refused. */
#pragma once

#include <set>

#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace pb {

class CallGate {
 public:
  /// Identifies a call (its ServerContext, say) from Arrive to Leave.
  using Call = const void*;

  void Arrive(Call call) {
    absl::MutexLock lock(&mutex_);
    ++count_;
    if (draining_) refused_.insert(call);
  }
  void Leave(Call call) {
    absl::MutexLock lock(&mutex_);
    --count_;
    refused_.erase(call);
  }
  /// Arrive now, Leave at the end of the scope, however the call ends.
  class Visit {
   public:
    Visit(CallGate& gate, Call call) : gate_(gate), call_(call) { gate_.Arrive(call_); }
    ~Visit() { gate_.Leave(call_); }
    Visit(const Visit&) = delete;
    Visit& operator=(const Visit&) = delete;

   private:
    CallGate& gate_;
    const Call call_;
  };

  /// True for a call that arrived after BeginDrain.
  bool Refused(Call call) const {
    absl::MutexLock lock(&mutex_);
    return refused_.count(call) > 0;
  }
  void BeginDrain() {
    absl::MutexLock lock(&mutex_);
    draining_ = true;
  }
  bool draining() const {
    absl::MutexLock lock(&mutex_);
    return draining_;
  }
  /// True when no call is left within `timeout`.
  bool AwaitIdle(absl::Duration timeout) {
    absl::MutexLock lock(&mutex_);
    return mutex_.AwaitWithTimeout(absl::Condition(this, &CallGate::IdleLocked), timeout);
  }

 private:
  bool IdleLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) { return count_ == 0; }

  mutable absl::Mutex mutex_;
  bool draining_ ABSL_GUARDED_BY(mutex_) = false;
  int count_ ABSL_GUARDED_BY(mutex_) = 0;
  std::set<Call> refused_ ABSL_GUARDED_BY(mutex_);  // empty until the drain
};

}  // namespace pb
