/** @file code_counters.h
 *  @brief One Prometheus counter per gRPC status code for a set of labels, all registered up
 *  front, so that rate() over an error code reads 0 rather than absent: the shape of every
 *  paintbrush server's requests_total. */
#pragma once

#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/labels.h>

#include <array>

#include "absl/status/status.h"

namespace pb {

class CodeCounters {
 public:
  CodeCounters() = default;
  /// Adds `labels` + {code=NAME} to `family` for each of the 17 codes.
  CodeCounters(prometheus::Family<prometheus::Counter>& family, const prometheus::Labels& labels);

  /// Counts one call ended with `code`; a code outside gRPC's is counted as UNKNOWN.
  void Increment(absl::StatusCode code);

 private:
  static constexpr int kNumCodes = 17;  // absl's codes 0..16 are gRPC's, number for number
  std::array<prometheus::Counter*, kNumCodes> counters_{};
};

}  // namespace pb
