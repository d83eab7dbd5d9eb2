/** @file neural_field.h
 *  @brief A neural field over 3D surface points: Gaussian Fourier features then an MLP.
 *  Internal to the renderer (includes torch); the public surface is edit_model.h. */
#pragma once

#include <torch/torch.h>

#include "renderer/edit_model.h"

namespace pb {

/// x -> [x, sin(2 pi x B), cos(2 pi x B)] -> Linear, ReLU, LayerNorm (x depth+1) -> Linear(out).
/// With the defaults (256 features, width 256, depth 4) this is the authors' 6-layer MLP.
class NeuralFieldImpl : public torch::nn::Module {
 public:
  NeuralFieldImpl(const FieldConfig& config, int out_channels);
  /// points [N,3] -> raw outputs [N,out] (before the output activation).
  torch::Tensor forward(const torch::Tensor& points) { return Decode(Encode(points)); }
  /// The Fourier features [N, 3 + 2F]. Points are data, not parameters, so this carries no
  /// gradient and can be computed once for fixed points (texel mode).
  torch::Tensor Encode(const torch::Tensor& points) const;
  /// The MLP on encoded points.
  torch::Tensor Decode(const torch::Tensor& features) { return mlp_->forward(features); }
  const FieldConfig& config() const { return config_; }

 private:
  FieldConfig config_;
  torch::Tensor fourier_;  // [3, F] buffer, B ~ N(0, sigma^2)
  torch::nn::Sequential mlp_{nullptr};
};
TORCH_MODULE(NeuralField);

/// [x, sin(2 pi x B), cos(2 pi x B)] for points [N,3] and B [3,F]. A polynomial sincos on the
/// fractional turn (|error| < 1e-6): libm's sinf/cosf on these large arguments made the
/// encoding cost more than the whole MLP (Debian's torch has no vectorized trig).
torch::Tensor FourierFeatures(const torch::Tensor& points, const torch::Tensor& b);

/// Applies a texture field's output activation to raw outputs.
torch::Tensor ApplyActivation(const torch::Tensor& raw, OutputActivation activation);

}  // namespace pb
