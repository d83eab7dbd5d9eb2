/** @file scorer_client.h
 *  @brief A CascadeStage that scores over gRPC (the coordinator's side of a scorer process),
 *  interchangeable with the in-process backends. */
#pragma once

#include <memory>
#include <string>

#include "absl/time/time.h"
#include "common/status.h"
#include "scorer/cascade_stage.h"

namespace pb {

struct ClientOptions {
  /// Budget for reaching a ready scorer and fetching its Info; UNAVAILABLE answers (a scorer
  /// still loading its model) are retried until then.
  absl::Duration connect_timeout = absl::Seconds(30);
  /// Deadline of each Score call, retries included.
  absl::Duration timeout = absl::Seconds(60);
  /// Largest message sent or received; match the server's (ScorerServerOptions).
  int max_message_bytes = 64 << 20;
  /// Send renders as float16 (half the bytes; the backend sees pixels rounded to 11 bits).
  bool float16_images = false;
  /// Ask for float16 residuals.
  bool float16_residuals = false;
};

/// Connects to the scorer at `target` (a gRPC target: "host:port", "dns:///name:port", ...)
/// and fetches its Info, which fills info() including the noise schedule. Score sends one call
/// with a deadline; ScoreMany sends its requests concurrently so the server can batch them.
/// Errors carry the server's status code and message, prefixed with the target. dns: targets
/// get round_robin load balancing with client-side health checking, so replicas that are not
/// SERVING are skipped.
absl::StatusOr<std::unique_ptr<CascadeStage>> ConnectScorer(const std::string& target,
                                                            const ClientOptions& options);

}  // namespace pb
