/** @file scorer_client.h
 *  @brief A CascadeStage that scores over gRPC (the coordinator's side of a scorer process),
 *  interchangeable with the in-process backends. */
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "absl/time/time.h"
#include "common/grpc_security.h"
#include "common/status.h"
#include "scorer/cascade_stage.h"

namespace pb {

struct ClientOptions {
  /// Budget for reaching a ready scorer and fetching its Info; UNAVAILABLE answers (a scorer
  /// still loading its model) are retried until then.
  absl::Duration connect_timeout = absl::Seconds(30);
  /// Deadline of each attempt of a Score call.
  absl::Duration timeout = absl::Seconds(60);
  /// Attempts per Score call: one that ends UNAVAILABLE or DEADLINE_EXCEEDED (a replica gone,
  /// or cut off) is sent again, and round robin sends it to the next replica. Safe because
  /// scoring is a pure function of the request.
  int attempts = 3;
  /// Called before each retry with the failed attempt's status (metrics, logs).
  std::function<void(const absl::Status&)> on_retry;
  /// HTTP/2 keepalive ping interval; a silent connection is dropped 10 s after an unanswered ping.
  absl::Duration keepalive_time = absl::Seconds(30);
  /// Largest message sent or received; match the server's (ScorerServerOptions).
  int max_message_bytes = 64 << 20;
  /// Send renders as float16 (half the bytes; the backend sees pixels rounded to 11 bits).
  bool float16_images = false;
  /// Ask for float16 residuals.
  bool float16_residuals = false;
  /// CA that verifies the scorers (empty: plaintext), and this client's own certificate and key
  /// for scorers that require mutual TLS.
  TlsOptions tls;
};

/// Connects to the scorer at `target` (a gRPC target: "host:port", "dns:///name:port", ...)
/// and fetches its Info, which fills info() including the noise schedule. Score sends one call
/// with a deadline; ScoreMany sends its requests concurrently so the server can batch them.
/// Errors carry the server's status code and message, prefixed with the target. dns: targets
/// get round_robin load balancing with client-side health checking, so replicas that are not
/// SERVING are skipped.
/// A replica list as the user writes it, "host:port[,host:port...]", as a gRPC target
/// ("ipv4:a:1,b:2" for several); names with a scheme (dns:///, ipv4:, unix:) pass through.
std::string ScorerTarget(const std::string& addresses);

absl::StatusOr<std::unique_ptr<CascadeStage>> ConnectScorer(const std::string& target,
                                                            const ClientOptions& options);

}  // namespace pb
