#include "common/code_counters.h"

namespace pb {

CodeCounters::CodeCounters(prometheus::Family<prometheus::Counter>& family, const prometheus::Labels& labels) {
  for (int code = 0; code < kNumCodes; ++code) {
    prometheus::Labels with_code = labels;
    with_code["code"] = absl::StatusCodeToString(absl::StatusCode(code));
    counters_[size_t(code)] = &family.Add(with_code);
  }
}

void CodeCounters::Increment(absl::StatusCode code) {
  const int c = int(code) >= 0 && int(code) < kNumCodes ? int(code) : int(absl::StatusCode::kUnknown);
  if (counters_[size_t(c)] != nullptr) counters_[size_t(c)]->Increment();
}

}  // namespace pb
