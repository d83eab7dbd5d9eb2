/** @file replica_failover.h
 *  @brief Killing one of two scorer replicas while their client is held (SIGSTOP), so that what
 *  the other serves after the kill can be told from what it served before. */
#pragma once

#include "tests/support/child_process.h"

namespace pb::test_support {

/// With the client of `victim` and `survivor` (`paintbrush scorer` children with /metrics, both
/// serving `stage`) stopped: expects `victim` to have served more than `victim_before` calls,
/// SIGKILLs it and expects it to die of that, and waits until `survivor` holds no call. Returns
/// the calls `survivor` has served by then: any more, once the client goes on, came after the kill.
double KillScorerReplica(ChildProcess& victim, const ChildProcess& survivor, int stage,
                         double victim_before);

}  // namespace pb::test_support
