#include "tests/support/replica_failover.h"

#include <gtest/gtest.h>
#include <signal.h>

#include "tests/support/prometheus_text.h"

namespace pb::test_support {

double KillScorerReplica(ChildProcess& victim, const ChildProcess& survivor, int stage,
                         double victim_before) {
  EXPECT_GT(ScorerCallsServed(victim.metrics_port(), stage), victim_before)
      << "stage " << stage << ": the replica to kill served none of the edit";
  victim.Signal(SIGKILL);
  EXPECT_EQ(victim.AwaitExit(absl::Seconds(60)), ProcessEnd::Killed(SIGKILL));
  // What the survivor still had in flight is answered, so its count holds until the client
  // goes on.
  EXPECT_EQ(AwaitMetric(
                survivor.metrics_port(), "paintbrush_scorer_pending_requests", {},
                [](double n) { return n == 0; }, absl::Seconds(60)),
            0)
      << "stage " << stage;
  return ScorerCallsServed(survivor.metrics_port(), stage);
}

}  // namespace pb::test_support
