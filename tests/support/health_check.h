/** @file health_check.h
 *  @brief grpc.health.v1 probes of a server from a test. */
#pragma once

#include <string>

#include "absl/time/time.h"

namespace pb::test_support {

/// grpc.health.v1 Check of `service` at `target` (2 s deadline): the status name ("SERVING",
/// "NOT_SERVING") or the RPC's error code name ("NOT_FOUND", "UNAVAILABLE", ...).
std::string CheckHealth(const std::string& target, const std::string& service);
/// Polls CheckHealth until it returns `want` or `timeout` passes; returns the last answer.
std::string AwaitHealth(const std::string& target, const std::string& service,
                        const std::string& want, absl::Duration timeout);

}  // namespace pb::test_support
