/** @file loopback.h
 *  @brief Plain TCP to 127.0.0.1 from a test: raw connections and an HTTP/1.0 GET (scrapes). */
#pragma once

#include <string>

#include "absl/strings/string_view.h"

namespace pb::test_support {

/// A port on 127.0.0.1 held for as long as the object lives, for a server that must come back
/// on the same port after a restart. The socket is bound with SO_REUSEPORT and never listens:
/// no other program (and no outgoing connection) can take the port, while a gRPC server, which
/// sets SO_REUSEPORT too, may listen on it, and again after it was killed. No pick-then-bind race.
class ReservedPort {
 public:
  ReservedPort();
  ~ReservedPort();
  ReservedPort(const ReservedPort&) = delete;
  ReservedPort& operator=(const ReservedPort&) = delete;
  /// 0 when no port could be bound.
  int port() const { return port_; }

 private:
  int fd_ = -1;
  int port_ = 0;
};

/// A connected socket to 127.0.0.1:`port`, or -1; the caller closes it.
int ConnectLoopback(int port);
/// Writes all of `bytes` to `fd`; false on any error.
bool WriteAll(int fd, absl::string_view bytes);
/// GET http://127.0.0.1:`port``path`; the body of a 200 answer, or "" on any failure.
std::string HttpGet(int port, const std::string& path);

}  // namespace pb::test_support
