/** @file allocator.h
 *  @brief Process-wide malloc tuning for the renderer's large per-step buffers. */
#pragma once

#include <malloc.h>

namespace pb {

/// Render buffers and tensors are large and reallocated every step; by default glibc returns
/// them to the OS and page-faults them back in (measured 5-8x slower rasterization). Call once
/// at the start of main() to keep them mapped.
inline void KeepLargeAllocationsMapped() {
  mallopt(M_MMAP_THRESHOLD, 512 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
}

}  // namespace pb
