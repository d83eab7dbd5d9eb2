#include "renderer/neural_field.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>

namespace pb {
namespace {

// sin(2 pi t) for t in [-0.5, 0.5]: fold into [-0.25, 0.25], then an odd Taylor polynomial in
// theta = 2 pi t up to theta^13 (truncation < 1e-8 at pi/2). Branch-free so it vectorizes.
inline float SinTurn(float t) {
  t = std::max(std::min(t, 0.5f - t), -0.5f - t);  // sin(2 pi t) = sin(2 pi (+-0.5 - t))
  const float x = 6.2831853071795864f * t, x2 = x * x;
  float p = -1.f / 6227020800.f;  // -1/13!
  p = p * x2 + 1.f / 479001600.f;
  p = p * x2 - 1.f / 39916800.f;
  p = p * x2 + 1.f / 362880.f;
  p = p * x2 - 1.f / 5040.f;
  p = p * x2 + 1.f / 120.f;
  p = p * x2 - 1.f / 6.f;
  return x + x * x2 * p;
}

// To [-0.5, 0.5]: adding and removing 1.5 * 2^23 rounds to the nearest integer (|u| < 2^22)
// in plain arithmetic, which vectorizes where nearbyint() and branches do not.
inline float Wrap(float u) {
  constexpr float kRound = 12582912.f;
  return u - ((u + kRound) - kRound);
}

// One row of features; cloned for AVX2 so the polynomial runs 8 lanes wide where available.
__attribute__((target_clones("avx2", "default"))) void EncodeRow(const float* p, const float* b, int64_t f,
                                                                 float* row) {
  const float x0 = p[0], x1 = p[1], x2 = p[2];
  row[0] = x0, row[1] = x1, row[2] = x2;
  float* sin_out = row + 3;
  float* cos_out = row + 3 + f;
  for (int64_t j = 0; j < f; ++j) {
    // In turns: 2 pi u is the angle, so only the fraction of u matters.
    const float u = Wrap(x0 * b[j] + x1 * b[f + j] + x2 * b[2 * f + j]);
    sin_out[j] = SinTurn(u);
    cos_out[j] = SinTurn(Wrap(u + 0.25f));
  }
}

}  // namespace

torch::Tensor FourierFeatures(const torch::Tensor& points, const torch::Tensor& b) {
  const torch::Tensor x = points.contiguous().to(torch::kFloat32);
  const torch::Tensor bc = b.contiguous().to(torch::kFloat32);  // [3,F]: rows are unit-stride
  const int64_t n = x.size(0), f = bc.size(1), width = 3 + 2 * f;
  torch::Tensor out = torch::empty({n, width});
  const float* px = x.data_ptr<float>();
  const float* pb = bc.data_ptr<float>();
  float* po = out.data_ptr<float>();
  at::parallel_for(0, n, 1024, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) EncodeRow(px + i * 3, pb, f, po + i * width);
  });
  return out;
}

NeuralFieldImpl::NeuralFieldImpl(const FieldConfig& config, int out_channels, const FieldDomain& domain)
    : config_(config) {
  mlp_ = register_module("mlp", torch::nn::Sequential());
  if (config.encoding == FieldEncoding::kHashGrid) {
    const HashGridConfig& h = config.hashgrid;
    layout_ = MakeHashGridLayout(h.levels, h.log2_table_size, h.features_per_level, h.base_resolution,
                                 h.finest_resolution);
    // Instant-NGP's initialization: uniform in [-1e-4, 1e-4].
    table_ = register_parameter("table", torch::rand({layout_.entries(), int64_t(h.features_per_level)}) * 2e-4 - 1e-4);
    domain_ = register_buffer("domain", torch::tensor({domain.origin.x, domain.origin.y, domain.origin.z, domain.size}));
    int in = h.levels * h.features_per_level;
    for (int i = 0; i < h.depth + 1; ++i) {
      mlp_->push_back(torch::nn::Linear(in, h.width));
      mlp_->push_back(torch::nn::ReLU());
      in = h.width;
    }
    mlp_->push_back(torch::nn::Linear(in, out_channels));
    return;
  }
  fourier_ = register_buffer("fourier", torch::randn({3, config.fourier_features}) * config.sigma);
  int in = 3 + 2 * config.fourier_features;
  for (int i = 0; i < config.depth + 1; ++i) {
    mlp_->push_back(torch::nn::Linear(in, config.width));
    mlp_->push_back(torch::nn::ReLU());
    mlp_->push_back(torch::nn::LayerNorm(torch::nn::LayerNormOptions({config.width})));
    in = config.width;
  }
  mlp_->push_back(torch::nn::Linear(in, out_channels));
}

torch::Tensor NeuralFieldImpl::Encode(const torch::Tensor& points) const {
  if (config_.encoding != FieldEncoding::kHashGrid) return FourierFeatures(points, fourier_);
  const torch::Tensor unit = (points.to(torch::kFloat32) - domain_.narrow(0, 0, 3)) / domain_[3];
  return HashGridEncode(unit, table_, layout_);
}

torch::Tensor ApplyActivation(const torch::Tensor& raw, OutputActivation activation) {
  switch (activation) {
    case OutputActivation::kClamp:
      return raw.clamp(0.0, 1.0);
    case OutputActivation::kTanh:
      return torch::tanh(raw) * 0.5 + 0.5;
    case OutputActivation::kSigmoid:
    default:
      return torch::sigmoid(raw);
  }
}

}  // namespace pb
