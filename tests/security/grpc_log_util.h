// gRPC's own log lines, for the refusals whose reason only the refusing side knows: a server
// that drops a TLS handshake logs why (no client certificate, one it cannot verify, not TLS at
// all), while its client sees only "Socket closed".
#pragma once

#include <string>

#include "absl/strings/string_view.h"
#include "absl/time/time.h"

namespace pb::test {

/// Records what gRPC logs in this process from construction on (it still reaches stderr too).
class GrpcLog {
 public:
  GrpcLog();
  ~GrpcLog();
  GrpcLog(const GrpcLog&) = delete;
  GrpcLog& operator=(const GrpcLog&) = delete;

  /// Waits until a logged line holds `text`; false after `timeout`.
  bool AwaitLine(absl::string_view text, absl::Duration timeout) const;
  /// Every line recorded so far.
  std::string Text() const;
};

}  // namespace pb::test
