/** @file loopback.h
 *  @brief Plain TCP to 127.0.0.1 from a test: raw connections and an HTTP/1.0 GET (scrapes). */
#pragma once

#include <string>

#include "absl/strings/string_view.h"

namespace pb::test_support {

/// A connected socket to 127.0.0.1:`port`, or -1; the caller closes it.
int ConnectLoopback(int port);
/// Writes all of `bytes` to `fd`; false on any error.
bool WriteAll(int fd, absl::string_view bytes);
/// GET http://127.0.0.1:`port``path`; the body of a 200 answer, or "" on any failure.
std::string HttpGet(int port, const std::string& path);

}  // namespace pb::test_support
