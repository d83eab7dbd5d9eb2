#include "renderer/neural_field.h"

namespace pb {

NeuralFieldImpl::NeuralFieldImpl(const FieldConfig& config, int out_channels) : config_(config) {
  fourier_ = register_buffer("fourier", torch::randn({3, config.fourier_features}) * config.sigma);
  mlp_ = register_module("mlp", torch::nn::Sequential());
  int in = 3 + 2 * config.fourier_features;
  for (int i = 0; i < config.depth + 1; ++i) {
    mlp_->push_back(torch::nn::Linear(in, config.width));
    mlp_->push_back(torch::nn::ReLU());
    mlp_->push_back(torch::nn::LayerNorm(torch::nn::LayerNormOptions({config.width})));
    in = config.width;
  }
  mlp_->push_back(torch::nn::Linear(in, out_channels));
}

torch::Tensor NeuralFieldImpl::forward(const torch::Tensor& points) {
  const torch::Tensor proj = torch::matmul(points, fourier_) * (2.0 * M_PI);
  return mlp_->forward(torch::cat({points, torch::sin(proj), torch::cos(proj)}, 1));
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
