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
  torch::Tensor forward(const torch::Tensor& points);
  const FieldConfig& config() const { return config_; }

 private:
  FieldConfig config_;
  torch::Tensor fourier_;  // [3, F] buffer, B ~ N(0, sigma^2)
  torch::nn::Sequential mlp_{nullptr};
};
TORCH_MODULE(NeuralField);

/// Applies a texture field's output activation to raw outputs.
torch::Tensor ApplyActivation(const torch::Tensor& raw, OutputActivation activation);

}  // namespace pb
