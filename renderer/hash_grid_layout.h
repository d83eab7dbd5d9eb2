/** @file hash_grid_layout.h
 *  @brief The levels of a multiresolution hash grid and where they lie in its table; no torch,
 *  so memory estimates and parameter counts need no model. */
#pragma once

#include <cstdint>
#include <vector>

namespace pb {

/// The level layout of one encoding: N_l = floor(N_min * b^l), b = exp(ln(N_max / N_min) / (L - 1)),
/// and where each level's entries start in the table (a level of at most T vertices is dense).
struct HashGridLayout {
  int features = 2;
  int64_t table_size = 1 << 16;  // T, a power of two
  std::vector<int> resolution;   // N_l per level
  std::vector<int64_t> offset;   // first entry of level l; offset.back() = total entries
  std::vector<bool> dense;

  int levels() const { return int(resolution.size()); }
  int64_t entries() const { return offset.back(); }
};

HashGridLayout MakeHashGridLayout(int levels, int log2_table_size, int features, int base_resolution,
                                  int finest_resolution);

}  // namespace pb
