// checkpoint/state.json: ParseCheckpointState, then CheckCheckpointFitsEdit. Checks: errors are
// DataLoss and name the source; an accepted state prints (CheckpointStateToJson) to text that
// parses back to the same state, with a step >= 0 and at most kMaxSnapshotRows rows.
#include "coordinator/internal/checkpoint_state.h"
#include "tests/fuzz/fuzz_support.h"

using pb::fuzz::Require;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::StatusOr<pb::CheckpointState> state =
      pb::ParseCheckpointState(pb::fuzz::AsString(data, size), "checkpoint/state.json");
  if (!state.ok()) {
    Require(state.status().code() == absl::StatusCode::kDataLoss, "ParseCheckpointState: not DataLoss");
    Require(state.status().message().find("checkpoint/state.json") != std::string::npos,
            "an error does not name the file");
    return 0;
  }
  Require(state->step >= 0 && state->snapshot_rows >= 0 && state->snapshot_rows <= pb::kMaxSnapshotRows,
          "step or snapshot_rows out of range");
  Require(state->stage_seconds.size() == state->losses.size(), "one stage time per stage");
  const std::string json = pb::CheckpointStateToJson(*state);
  const absl::StatusOr<pb::CheckpointState> again = pb::ParseCheckpointState(json, "printed");
  Require(again.ok(), "a printed state does not parse back");
  Require(pb::CheckpointStateToJson(*again) == json, "a printed state parses back to a different one");
  (void)pb::CheckCheckpointFitsEdit(*state, 2, 5000, "checkpoint/state.json");
  return 0;
}
