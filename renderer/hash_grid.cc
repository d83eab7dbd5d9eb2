#include "renderer/hash_grid.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <functional>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace pb {
namespace {

constexpr uint32_t kPrime2 = 2654435761u, kPrime3 = 805459861u;

// One level's constants.
struct Level {
  int res;
  bool dense;
  uint32_t mask;  // table_size - 1
  int64_t offset;
};

Level LevelOf(const HashGridLayout& layout, int l) {
  return {layout.resolution[l], layout.dense[l], uint32_t(layout.table_size - 1), layout.offset[l]};
}

// The 8 corners of a point's cell at one level: table rows and trilinear weights.
struct Cell {
  int64_t row[8];
  float weight[8];
};

inline void LocateCell(const float* p, const Level& level, Cell& cell) {
  uint32_t base[3];
  float frac[3];
  for (int a = 0; a < 3; ++a) {
    const float x = std::min(std::max(p[a], 0.f), 1.f) * float(level.res);
    const int c = std::min(int(x), level.res - 1);  // x = 1 lands in the last cell, at its far side
    base[a] = uint32_t(c);
    frac[a] = x - float(c);
  }
  const uint32_t side = uint32_t(level.res) + 1;
  const float wx[2] = {1.f - frac[0], frac[0]}, wy[2] = {1.f - frac[1], frac[1]}, wz[2] = {1.f - frac[2], frac[2]};
  for (int k = 0; k < 8; ++k) {
    const uint32_t dx = k & 1, dy = (k >> 1) & 1, dz = (k >> 2) & 1;
    const uint32_t x = base[0] + dx, y = base[1] + dy, z = base[2] + dz;
    const uint32_t index = level.dense ? x + side * (y + side * z) : (x ^ (y * kPrime2) ^ (z * kPrime3)) & level.mask;
    cell.row[k] = level.offset + int64_t(index);
    cell.weight[k] = wx[dx] * wy[dy] * wz[dz];
  }
}

void CheckInputs(const torch::Tensor& points, const torch::Tensor& table, const HashGridLayout& layout) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("HashGridEncode: " + what); };
  if (points.dim() != 2 || points.size(1) != 3) fail("points must have shape [N, 3]");
  if (points.scalar_type() != torch::kFloat32 || table.scalar_type() != torch::kFloat32) fail("expected float32");
  if (table.dim() != 2 || table.size(0) != layout.entries() || table.size(1) != layout.features)
    fail("table must have shape [" + std::to_string(layout.entries()) + ", " + std::to_string(layout.features) + "]");
}

// Layout <-> autograd context, so backward needs nothing that could have gone away.
void SaveLayout(torch::autograd::AutogradContext* ctx, const HashGridLayout& layout) {
  ctx->saved_data["features"] = int64_t(layout.features);
  ctx->saved_data["table_size"] = layout.table_size;
  ctx->saved_data["resolution"] = std::vector<int64_t>(layout.resolution.begin(), layout.resolution.end());
  ctx->saved_data["offset"] = layout.offset;
  ctx->saved_data["dense"] = std::vector<int64_t>(layout.dense.begin(), layout.dense.end());
}

HashGridLayout LoadLayout(torch::autograd::AutogradContext* ctx) {
  HashGridLayout layout;
  layout.features = int(ctx->saved_data["features"].toInt());
  layout.table_size = ctx->saved_data["table_size"].toInt();
  for (int64_t r : ctx->saved_data["resolution"].toIntVector()) layout.resolution.push_back(int(r));
  layout.offset = ctx->saved_data["offset"].toIntVector();
  for (int64_t d : ctx->saved_data["dense"].toIntVector()) layout.dense.push_back(d != 0);
  return layout;
}

// Level-major in both directions: one level's table (T * F floats) stays in cache while every
// point reads or writes it; the fine levels' corners are scattered all over it.
template <int F>
void ForwardLevel(const float* points, const float* table, const Level& level, int64_t n, float* out) {
  Cell cell;
  for (int64_t i = 0; i < n; ++i) {
    LocateCell(points + i * 3, level, cell);
    float acc[F] = {};
    for (int k = 0; k < 8; ++k) {
      const float* entry = table + cell.row[k] * F;
      for (int c = 0; c < F; ++c) acc[c] += cell.weight[k] * entry[c];
    }
    for (int c = 0; c < F; ++c) out[i * F + c] = acc[c];
  }
}

// Both `out` and `grad_out` are level-major here: [L, N, F]. A level's entries belong to it
// alone and its points are added in order, so the bytes do not depend on the thread count.
template <int F>
void BackwardLevel(const float* points, const float* grad_out, const Level& level, int64_t n, float* grad) {
  Cell cell;
  for (int64_t i = 0; i < n; ++i) {
    LocateCell(points + i * 3, level, cell);
    const float* g = grad_out + i * F;
    for (int k = 0; k < 8; ++k) {
      float* entry = grad + cell.row[k] * F;
      for (int c = 0; c < F; ++c) entry[c] += cell.weight[k] * g[c];
    }
  }
}

void ForLevels(const HashGridLayout& layout, const std::function<void(const Level&, int)>& body) {
  at::parallel_for(0, layout.levels(), 1, [&](int64_t begin, int64_t end) {
    for (int64_t l = begin; l < end; ++l) body(LevelOf(layout, int(l)), int(l));
  });
}

template <int F>
void Forward(const float* points, const float* table, const HashGridLayout& layout, int64_t n, float* out) {
  ForLevels(layout, [&](const Level& level, int l) { ForwardLevel<F>(points, table, level, n, out + l * n * F); });
}

template <int F>
void Backward(const float* points, const float* grad_out, const HashGridLayout& layout, int64_t n, float* grad) {
  ForLevels(layout, [&](const Level& level, int l) { BackwardLevel<F>(points, grad_out + l * n * F, level, n, grad); });
}

// F as a compile-time constant, so the per-feature loops unroll.
template <typename Body>
void DispatchFeatures(int features, const Body& body) {
  switch (features) {
    case 1: return body(std::integral_constant<int, 1>{});
    case 2: return body(std::integral_constant<int, 2>{});
    case 4: return body(std::integral_constant<int, 4>{});
    case 8: return body(std::integral_constant<int, 8>{});
    default: break;
  }
  throw std::invalid_argument("HashGridEncode: features_per_level must be 1, 2, 4 or 8");
}

class HashGridFunction : public torch::autograd::Function<HashGridFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& points,
                               const torch::Tensor& table, const HashGridLayout& layout) {
    CheckInputs(points, table, layout);
    const torch::Tensor p = points.contiguous();
    const torch::Tensor t = table.contiguous();
    const int64_t n = p.size(0), levels = layout.levels(), f = layout.features;
    torch::Tensor out = torch::empty({levels, n, f});
    DispatchFeatures(layout.features, [&](auto fc) {
      Forward<decltype(fc)::value>(p.data_ptr<float>(), t.data_ptr<float>(), layout, n, out.data_ptr<float>());
    });
    ctx->save_for_backward({p});
    SaveLayout(ctx, layout);
    return out.permute({1, 0, 2}).reshape({n, levels * f});
  }

  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx,
                                               torch::autograd::tensor_list grads) {
    const torch::Tensor p = ctx->get_saved_variables()[0];
    const HashGridLayout layout = LoadLayout(ctx);
    const int64_t n = p.size(0), levels = layout.levels(), f = layout.features;
    const torch::Tensor g = grads[0].to(torch::kFloat32).reshape({n, levels, f}).permute({1, 0, 2}).contiguous();
    torch::Tensor grad = torch::zeros({layout.entries(), f});
    DispatchFeatures(layout.features, [&](auto fc) {
      Backward<decltype(fc)::value>(p.data_ptr<float>(), g.data_ptr<float>(), layout, n, grad.data_ptr<float>());
    });
    return {torch::Tensor(), grad, torch::Tensor()};
  }
};

}  // namespace

torch::Tensor HashGridEncode(const torch::Tensor& points, const torch::Tensor& table, const HashGridLayout& layout) {
  return HashGridFunction::apply(points, table, layout);
}

}  // namespace pb
