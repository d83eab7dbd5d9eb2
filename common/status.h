/** @file status.h
 *  @brief absl::Status helpers used at every module boundary. */
#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define PB_CONCAT_INNER(a, b) a##b
#define PB_CONCAT(a, b) PB_CONCAT_INNER(a, b)

/// Returns from the enclosing function if `expr` yields a non-OK status.
#define RETURN_IF_ERROR(expr)                      \
  do {                                             \
    const absl::Status pb_status_ = (expr);        \
    if (!pb_status_.ok()) return pb_status_;       \
  } while (0)

#define PB_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                             \
  if (!tmp.ok()) return tmp.status();            \
  lhs = std::move(tmp).value()

/// `ASSIGN_OR_RETURN(auto x, MaybeX());` unwraps a StatusOr or returns its error.
#define ASSIGN_OR_RETURN(lhs, expr) \
  PB_ASSIGN_OR_RETURN_IMPL(PB_CONCAT(pb_statusor_, __LINE__), lhs, expr)
