/** @file exception_guard.h
 *  @brief Boundaries never throw: a call into torch, the allocator or a library is run through
 *  GuardExceptions, which turns any exception into a Status (bad_alloc -> ResourceExhausted,
 *  anything else -> Internal) naming what was being done. */
#pragma once

#include <exception>
#include <new>
#include <string>
#include <type_traits>

#include "absl/strings/str_cat.h"
#include "common/status.h"

namespace pb {

/// The first line of an exception's text (torch appends a C++ backtrace after it).
inline std::string ExceptionText(const std::exception& e) {
  std::string what = e.what();
  const size_t nl = what.find('\n');
  if (nl != std::string::npos) what.resize(nl);
  return what;
}

/// Runs `body` (returning absl::Status or absl::StatusOr<T>); an exception becomes its status.
template <typename Body>
auto GuardExceptions(const std::string& what, Body&& body) -> decltype(body()) {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(absl::StrCat(what, ": out of memory"));
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(what, ": ", ExceptionText(e)));
  } catch (...) {
    return absl::InternalError(absl::StrCat(what, ": unknown exception"));
  }
}

}  // namespace pb
