/** @file hash_grid.h
 *  @brief The multiresolution hash encoding (Instant-NGP): L grids from coarse to fine, each
 *  indexed densely while it fits its table and hashed beyond, trilinear interpolation of F
 *  features per level, concatenated. Forward and backward are plain loops over points, one
 *  autograd function. Internal to the renderer (includes torch). */
#pragma once

#include <torch/torch.h>

#include "renderer/hash_grid_layout.h"

namespace pb {

/// points [N,3] in [0,1]^3 (clamped), table [entries, F] -> [N, L*F]. Differentiable in `table`
/// only. The backward pass runs one level per task, each over the points in order, so the
/// gradient's bytes do not depend on the thread count.
torch::Tensor HashGridEncode(const torch::Tensor& points, const torch::Tensor& table, const HashGridLayout& layout);

}  // namespace pb
