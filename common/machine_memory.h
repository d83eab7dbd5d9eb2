/** @file machine_memory.h
 *  @brief How much memory this process may use: physical memory, capped by the cgroup limit a
 *  container runs under (v2 memory.max, or v1 memory.limit_in_bytes). */
#pragma once

#include <cstdint>

namespace pb {

/// Bytes of memory this process could have; 0 when it cannot be told.
int64_t MachineMemoryBytes();

/// A default budget for one process's work: 80% of MachineMemoryBytes(), leaving room for the
/// OS, the mesh and the libraries; 8 GiB when the machine cannot be read.
int64_t DefaultMemoryBudgetBytes();

}  // namespace pb
