// An edit config in JSON or YAML: MergeEditConfig into the defaults, then ValidateEditConfig.
// Checks: a failed merge is InvalidArgument and leaves the config as it was; a merged config
// prints to JSON that merges back to the same JSON (every key read back as written).
#include "coordinator/edit_config.h"
#include "tests/fuzz/fuzz_support.h"

using pb::fuzz::Require;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string defaults = pb::EditConfigToJson(pb::EditConfig{});
  pb::EditConfig config;
  const absl::Status merged = pb::MergeEditConfig(pb::fuzz::AsString(data, size), "fuzz.yaml", config);
  if (!merged.ok()) {
    Require(merged.code() == absl::StatusCode::kInvalidArgument, "MergeEditConfig: not InvalidArgument");
    Require(pb::EditConfigToJson(config) == defaults, "a failed merge changed the config");
    return 0;
  }
  const std::string json = pb::EditConfigToJson(config);
  pb::EditConfig again;
  const absl::Status remerged = pb::MergeEditConfig(json, "printed", again);
  Require(remerged.ok(), "the printed config does not merge back");
  Require(pb::EditConfigToJson(again) == json, "the printed config merges back to a different one");
  (void)pb::ValidateEditConfig(config);
  return 0;
}
