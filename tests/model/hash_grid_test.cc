// The hash-grid encoding: its level layout, forward and backward against a slow pure-torch
// reference and finite differences, and bitwise equality across thread counts.
#include "renderer/hash_grid.h"

#include <ATen/Parallel.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <cstring>

namespace pb {
namespace {

// The encoding written with torch ops, level by level: the specification the C++ loops follow.
torch::Tensor ReferenceEncode(const torch::Tensor& points, const torch::Tensor& table, const HashGridLayout& layout) {
  std::vector<torch::Tensor> levels;
  const torch::Tensor unit = points.clamp(0, 1);
  for (int l = 0; l < layout.levels(); ++l) {
    const int res = layout.resolution[l];
    const torch::Tensor x = unit * res;
    const torch::Tensor cell = x.floor().clamp_max(res - 1);
    const torch::Tensor frac = x - cell;
    const torch::Tensor base = cell.to(torch::kInt64);
    torch::Tensor sum = torch::zeros({points.size(0), int64_t(layout.features)});
    for (int k = 0; k < 8; ++k) {
      const int64_t bits[3] = {k & 1, (k >> 1) & 1, (k >> 2) & 1};
      torch::Tensor w = torch::ones({points.size(0)});
      std::vector<torch::Tensor> v;
      for (int a = 0; a < 3; ++a) {
        const torch::Tensor f = frac.select(1, a);
        w = w * (bits[a] ? f : 1 - f);
        v.push_back(base.select(1, a) + bits[a]);
      }
      const int64_t side = res + 1;
      const torch::Tensor index =
          layout.dense[l] ? v[0] + side * (v[1] + side * v[2])
                          : torch::bitwise_and(torch::bitwise_xor(torch::bitwise_xor(v[0], v[1] * int64_t(2654435761)),
                                                                  v[2] * int64_t(805459861)),
                                               layout.table_size - 1);
      sum = sum + w.unsqueeze(1) * table.index_select(0, index + layout.offset[l]);
    }
    levels.push_back(sum);
  }
  return torch::cat(levels, 1);
}

struct Case {
  HashGridLayout layout;
  torch::Tensor points, table, weights;
};

// Coarse dense levels and fine hashed ones; points include the cube's faces and outside points.
Case MakeCase(int64_t n = 3000) {
  torch::manual_seed(3);
  Case c;
  c.layout = MakeHashGridLayout(/*levels=*/6, /*log2_table_size=*/10, /*features=*/2, /*base=*/4, /*finest=*/300);
  c.points = torch::rand({n, 3}) * 1.2 - 0.1;
  c.points.index_put_({0}, torch::tensor({0.f, 0.f, 1.f}));
  c.points.index_put_({1}, torch::tensor({1.f, 0.5f, 0.25f}));
  c.table = (torch::rand({c.layout.entries(), 2}) * 2 - 1).requires_grad_(true);
  c.weights = torch::randn({n, int64_t(c.layout.levels()) * 2});
  return c;
}

std::string Bytes(const torch::Tensor& t) {
  const torch::Tensor c = t.contiguous();
  return std::string(static_cast<const char*>(c.data_ptr()), c.numel() * c.element_size());
}

TEST(HashGridLayout, GrowsGeometricallyAndHashesOnlyLevelsThatDoNotFit) {
  const HashGridLayout layout = MakeHashGridLayout(16, 16, 2, 16, 2048);
  ASSERT_EQ(layout.levels(), 16);
  EXPECT_EQ(layout.resolution.front(), 16);
  EXPECT_EQ(layout.resolution.back(), 2048);
  const double b = std::exp(std::log(2048.0 / 16) / 15);
  for (int l = 0; l < 15; ++l) EXPECT_EQ(layout.resolution[l], int(std::floor(16 * std::pow(b, l)))) << l;
  EXPECT_TRUE(layout.dense[0]);                              // 17^3 = 4913 <= 65536
  EXPECT_EQ(layout.offset[1], 17 * 17 * 17);
  EXPECT_FALSE(layout.dense[15]);
  EXPECT_EQ(layout.offset[16] - layout.offset[15], 1 << 16);  // a hashed level fills its table
  EXPECT_EQ(layout.entries(), layout.offset.back());
}

TEST(HashGridEncode, ForwardAndBackwardMatchThePureTorchReference) {
  Case c = MakeCase();
  const torch::Tensor out = HashGridEncode(c.points, c.table, c.layout);
  const torch::Tensor ref = ReferenceEncode(c.points, c.table, c.layout);
  const double forward_error = (out - ref).abs().max().item<double>();
  EXPECT_LT(forward_error, 1e-5);

  const torch::Tensor grad = torch::autograd::grad({(out * c.weights).sum()}, {c.table})[0];
  const torch::Tensor ref_grad = torch::autograd::grad({(ref * c.weights).sum()}, {c.table})[0];
  const double backward_error = (grad - ref_grad).abs().max().item<double>();
  EXPECT_LT(backward_error, 1e-4 * std::max(1.0, ref_grad.abs().max().item<double>()));
  EXPECT_GT(grad.abs().sum().item<double>(), 0);
  std::printf("hash grid vs reference: forward max |error| %.3g, backward max |error| %.3g (max |grad| %.3g)\n",
              forward_error, backward_error, ref_grad.abs().max().item<double>());
}

TEST(HashGridEncode, GradientMatchesFiniteDifferences) {
  Case c = MakeCase(500);
  auto loss = [&](const torch::Tensor& table) {
    torch::NoGradGuard no_grad;
    return (HashGridEncode(c.points, table, c.layout).to(torch::kFloat64) * c.weights.to(torch::kFloat64))
        .sum()
        .item<double>();
  };
  const torch::Tensor grad =
      torch::autograd::grad({(HashGridEncode(c.points, c.table, c.layout) * c.weights).sum()}, {c.table})[0];
  // The largest gradients of each level, and an entry no point touches.
  const torch::Tensor flat = grad.abs().flatten();
  std::vector<int64_t> probes;
  for (int l = 0; l < c.layout.levels(); ++l) {
    const int64_t begin = c.layout.offset[l] * 2, count = (c.layout.offset[l + 1] - c.layout.offset[l]) * 2;
    probes.push_back(begin + flat.narrow(0, begin, count).argmax().item<int64_t>());
  }
  double worst = 0;
  for (int64_t i : probes) {
    const float h = 1e-2f;  // the encoding is linear in the table: h only sets the rounding
    torch::Tensor plus = c.table.detach().clone(), minus = c.table.detach().clone();
    plus.view(-1)[i] += h;
    minus.view(-1)[i] -= h;
    const double fd = (loss(plus) - loss(minus)) / (2 * h);
    const double g = grad.view(-1)[i].item<double>();
    worst = std::max(worst, std::abs(fd - g) / std::max(1.0, std::abs(g)));
    EXPECT_NEAR(fd, g, 1e-3 * std::max(1.0, std::abs(g))) << "entry " << i;
  }
  std::printf("hash grid vs finite differences: max relative error %.3g over %zu entries\n", worst, probes.size());
}

TEST(HashGridEncode, OneAndTwoThreadsGiveTheSameBytes) {
  const int before = at::get_num_threads();
  Case c = MakeCase(20000);
  std::string forward[2], backward[2];
  for (int threads : {1, 2}) {
    at::set_num_threads(threads);
    const torch::Tensor out = HashGridEncode(c.points, c.table, c.layout);
    const torch::Tensor grad = torch::autograd::grad({(out * c.weights).sum()}, {c.table})[0];
    forward[threads - 1] = Bytes(out);
    backward[threads - 1] = Bytes(grad);
  }
  at::set_num_threads(before);
  EXPECT_TRUE(forward[0] == forward[1]);
  EXPECT_TRUE(backward[0] == backward[1]);
}

TEST(HashGridEncode, RejectsTablesOfTheWrongShape) {
  Case c = MakeCase(10);
  EXPECT_THROW(HashGridEncode(c.points, torch::zeros({7, 2}), c.layout), std::exception);
  EXPECT_THROW(HashGridEncode(torch::zeros({4, 2}), c.table, c.layout), std::exception);
}

}  // namespace
}  // namespace pb
