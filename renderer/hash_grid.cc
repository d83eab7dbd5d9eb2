#include "renderer/hash_grid.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace pb {
namespace {

constexpr uint32_t kPrime2 = 2654435761u, kPrime3 = 805459861u;

// The 8 corners of a point's cell at one level: table rows and trilinear weights.
struct Cell {
  int64_t row[8];
  float weight[8];
};

inline void LocateCell(const float* p, int res, bool dense, int64_t table_size, int64_t offset, Cell& cell) {
  int base[3];
  float frac[3];
  for (int a = 0; a < 3; ++a) {
    const float x = std::min(std::max(p[a], 0.f), 1.f) * float(res);
    const int c = std::min(int(x), res - 1);  // x = 1 lands in the last cell, at its far side
    base[a] = c;
    frac[a] = x - float(c);
  }
  const uint32_t side = uint32_t(res) + 1;
  for (int k = 0; k < 8; ++k) {
    const uint32_t x = uint32_t(base[0] + (k & 1)), y = uint32_t(base[1] + ((k >> 1) & 1)),
                   z = uint32_t(base[2] + ((k >> 2) & 1));
    const uint32_t index = dense ? x + side * (y + side * z)
                                 : (x ^ (y * kPrime2) ^ (z * kPrime3)) & uint32_t(table_size - 1);
    cell.row[k] = offset + int64_t(index);
    cell.weight[k] = ((k & 1) ? frac[0] : 1.f - frac[0]) * (((k >> 1) & 1) ? frac[1] : 1.f - frac[1]) *
                     (((k >> 2) & 1) ? frac[2] : 1.f - frac[2]);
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

void Forward(const float* points, const float* table, const HashGridLayout& layout, int64_t n, float* out) {
  const int levels = layout.levels(), f = layout.features;
  at::parallel_for(0, n, 256, [&](int64_t begin, int64_t end) {
    Cell cell;
    for (int64_t i = begin; i < end; ++i) {
      float* row = out + i * levels * f;
      for (int l = 0; l < levels; ++l) {
        LocateCell(points + i * 3, layout.resolution[l], layout.dense[l], layout.table_size, layout.offset[l], cell);
        for (int c = 0; c < f; ++c) row[l * f + c] = 0.f;
        for (int k = 0; k < 8; ++k) {
          const float* entry = table + cell.row[k] * f;
          for (int c = 0; c < f; ++c) row[l * f + c] += cell.weight[k] * entry[c];
        }
      }
    }
  });
}

// One task per level: a level's entries belong to it alone, and its points are added in order.
void Backward(const float* points, const float* grad_out, const HashGridLayout& layout, int64_t n, float* grad) {
  const int levels = layout.levels(), f = layout.features;
  at::parallel_for(0, levels, 1, [&](int64_t begin, int64_t end) {
    Cell cell;
    for (int64_t l = begin; l < end; ++l) {
      for (int64_t i = 0; i < n; ++i) {
        LocateCell(points + i * 3, layout.resolution[l], layout.dense[l], layout.table_size, layout.offset[l], cell);
        const float* g = grad_out + (i * levels + l) * f;
        for (int k = 0; k < 8; ++k) {
          float* entry = grad + cell.row[k] * f;
          for (int c = 0; c < f; ++c) entry[c] += cell.weight[k] * g[c];
        }
      }
    }
  });
}

class HashGridFunction : public torch::autograd::Function<HashGridFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& points,
                               const torch::Tensor& table, const HashGridLayout& layout) {
    CheckInputs(points, table, layout);
    const torch::Tensor p = points.contiguous();
    const torch::Tensor t = table.contiguous();
    torch::Tensor out = torch::empty({p.size(0), int64_t(layout.levels()) * layout.features});
    Forward(p.data_ptr<float>(), t.data_ptr<float>(), layout, p.size(0), out.data_ptr<float>());
    ctx->save_for_backward({p});
    SaveLayout(ctx, layout);
    return out;
  }

  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx,
                                               torch::autograd::tensor_list grads) {
    const torch::Tensor p = ctx->get_saved_variables()[0];
    const HashGridLayout layout = LoadLayout(ctx);
    const torch::Tensor g = grads[0].contiguous().to(torch::kFloat32);
    torch::Tensor grad = torch::zeros({layout.entries(), int64_t(layout.features)});
    Backward(p.data_ptr<float>(), g.data_ptr<float>(), layout, p.size(0), grad.data_ptr<float>());
    return {torch::Tensor(), grad, torch::Tensor()};
  }
};

}  // namespace

torch::Tensor HashGridEncode(const torch::Tensor& points, const torch::Tensor& table, const HashGridLayout& layout) {
  return HashGridFunction::apply(points, table, layout);
}

}  // namespace pb
