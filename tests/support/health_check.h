/** @file health_check.h
 *  @brief grpc.health.v1 probes of a server from a test. */
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/time/time.h"

namespace pb::test_support {

/// grpc.health.v1 Check of `service` at `target` (2 s deadline): the status name ("SERVING",
/// "NOT_SERVING") or the RPC's error code name ("NOT_FOUND", "UNAVAILABLE", ...).
std::string CheckHealth(const std::string& target, const std::string& service);
/// Polls CheckHealth until it returns `want` or `timeout` passes; returns the last answer.
std::string AwaitHealth(const std::string& target, const std::string& service,
                        const std::string& want, absl::Duration timeout);

/// A grpc.health.v1 Watch of `service` at `target`, read on a thread of its own: the server
/// pushes every change, so a state is seen however briefly it lasts (no polling window to
/// miss). The stream is cancelled with the object.
class HealthWatch {
 public:
  HealthWatch(const std::string& target, const std::string& service);
  ~HealthWatch();
  HealthWatch(const HealthWatch&) = delete;
  HealthWatch& operator=(const HealthWatch&) = delete;

  /// Waits until `status` ("SERVING", "NOT_SERVING", ...) has been pushed; false after
  /// `timeout`.
  bool AwaitSeen(const std::string& status, absl::Duration timeout);
  /// The statuses pushed so far, in order, then "ended: CODE" once the stream has ended.
  std::vector<std::string> seen() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb::test_support
