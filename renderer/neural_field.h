/** @file neural_field.h
 *  @brief A neural field over 3D surface points: Gaussian Fourier features or a multiresolution
 *  hash grid, then an MLP.
 *  Internal to the renderer (includes torch); the public surface is edit_model.h. */
#pragma once

#include <torch/torch.h>

#include "renderer/edit_model.h"
#include "renderer/hash_grid.h"

namespace pb {

/// The cube a hash grid spans: `origin` is its low corner, `size` its edge.
struct FieldDomain {
  Vec3 origin{-1, -1, -1};
  float size = 2;
};

/// Fourier: x -> [x, sin(2 pi x B), cos(2 pi x B)] -> Linear, ReLU, LayerNorm (x depth+1) ->
/// Linear(out). With the defaults (256 features, width 256, depth 4) this is the authors' 6-layer MLP.
/// Hash grid: x -> L levels of F trilinear features over `domain` -> Linear, ReLU (x depth+1) ->
/// Linear(out), Instant-NGP's small MLP.
class NeuralFieldImpl : public torch::nn::Module {
 public:
  NeuralFieldImpl(const FieldConfig& config, int out_channels, const FieldDomain& domain = {});
  /// points [N,3] -> raw outputs [N,out] (before the output activation).
  torch::Tensor forward(const torch::Tensor& points) { return mlp_->forward(Encode(points)); }
  /// The encoded points. Fourier features carry no gradient (points are data); the hash grid's
  /// carry one into its table.
  torch::Tensor Encode(const torch::Tensor& points) const;
  const FieldConfig& config() const { return config_; }

 private:
  FieldConfig config_;
  torch::Tensor fourier_;  // [3, F] buffer, B ~ N(0, sigma^2)
  torch::Tensor table_;    // hash grid: [entries, F] parameter
  torch::Tensor domain_;   // hash grid: [4] buffer, origin xyz and size
  HashGridLayout layout_;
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
