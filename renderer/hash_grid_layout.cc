#include "renderer/hash_grid_layout.h"

#include <algorithm>
#include <cmath>

namespace pb {

HashGridLayout MakeHashGridLayout(int levels, int log2_table_size, int features, int base_resolution,
                                  int finest_resolution) {
  HashGridLayout layout;
  layout.features = features;
  layout.table_size = int64_t(1) << log2_table_size;
  const double growth =
      levels > 1 ? std::exp((std::log(double(finest_resolution)) - std::log(double(base_resolution))) / (levels - 1))
                 : 1.0;
  int64_t offset = 0;
  for (int l = 0; l < levels; ++l) {
    // The last level is N_max exactly (pow can land a hair below it).
    const int res = l == levels - 1 && levels > 1 ? finest_resolution
                                                  : int(std::floor(base_resolution * std::pow(growth, l) + 1e-9));
    const int64_t vertices = int64_t(res + 1) * (res + 1) * (res + 1);
    layout.resolution.push_back(res);
    layout.dense.push_back(vertices <= layout.table_size);
    layout.offset.push_back(offset);
    offset += std::min(vertices, layout.table_size);
  }
  layout.offset.push_back(offset);
  return layout;
}

}  // namespace pb
