/** @file tiny_unet.h
 *  @brief The networks of the `tiny` cascaded prior (LibTorch; internal to the tiny backend, its
 *  trainer and its sampler): a bag-of-positions token encoder and a small FiLM-conditioned UNet
 *  that predicts the noise eps. Stage 2 takes concat(z_t, upsample(z_s)) and both t and s. */
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "scorer/tiny_prior.h"

namespace pb {

/// Word ids of `prompt` (PromptWords), padded with 0 to `config.max_tokens`; unknown words map to
/// 1. The empty prompt is all padding: the unconditional input of classifier-free guidance.
std::vector<int64_t> TokenizePrompt(const TinyPriorConfig& config, const std::string& prompt);

/// Token ids [B, L] -> conditioning vectors [B, cond_dim]: embeddings of (word, position),
/// averaged over the real tokens, through an MLP. An all-padding row gets a learned null vector.
struct TokenEncoderImpl : torch::nn::Module {
  TokenEncoderImpl(int vocabulary, int max_tokens, int width, int cond_dim);
  torch::Tensor forward(const torch::Tensor& tokens);
  torch::nn::Embedding words{nullptr}, positions{nullptr};
  torch::nn::Linear fc1{nullptr}, fc2{nullptr};
  torch::Tensor null;
};
TORCH_MODULE(TokenEncoder);

/// Residual block: GroupNorm, SiLU, 3x3 conv, FiLM from the conditioning, GroupNorm, SiLU, 3x3 conv.
struct ResBlockImpl : torch::nn::Module {
  ResBlockImpl(int in, int out, int cond_dim);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& cond);
  torch::nn::GroupNorm norm1{nullptr}, norm2{nullptr};
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, skip{nullptr};
  torch::nn::Linear film{nullptr};
};
TORCH_MODULE(ResBlock);

/// The noise predictor of one stage. With space_to_depth f > 1 the image is pixel-unshuffled by
/// f first (the UNet runs at R/f with f^2 times the channels) and shuffled back at the end.
struct TinyUNetImpl : torch::nn::Module {
  TinyUNetImpl(const TinyStageConfig& stage, int cond_dim);
  /// z_t [B,3,R,R]; t [B] int64; cond [B,cond_dim]; stage 2: z_s_up [B,3,R,R] and s [B].
  torch::Tensor forward(const torch::Tensor& z_t, const torch::Tensor& t, const torch::Tensor& cond,
                        const torch::Tensor& z_s_up = {}, const torch::Tensor& s = {});
  TinyStageConfig config;
  torch::nn::Linear t1{nullptr}, t2{nullptr}, s1{nullptr}, s2{nullptr};
  torch::nn::Conv2d stem{nullptr}, head{nullptr};
  torch::nn::GroupNorm head_norm{nullptr};
  torch::nn::ModuleList down{nullptr}, downsample{nullptr}, up{nullptr};
  ResBlock mid{nullptr};
};
TORCH_MODULE(TinyUNet);

/// One stage's trainable parts: its own token encoder and UNet (stages are separate services).
struct TinyStageNetImpl : torch::nn::Module {
  TinyStageNetImpl(const TinyPriorConfig& prior, int stage);
  /// eps prediction for z_t given tokens [B,L] (and, for stage 2, z_s at the lower resolution).
  torch::Tensor forward(const torch::Tensor& z_t, const torch::Tensor& t, const torch::Tensor& tokens,
                        const torch::Tensor& z_s = {}, const torch::Tensor& s = {});
  /// The UNet's own output (eps or v, as prediction says): what the trainer regresses.
  torch::Tensor Raw(const torch::Tensor& z_t, const torch::Tensor& t, const torch::Tensor& tokens,
                    const torch::Tensor& z_s = {}, const torch::Tensor& s = {});
  int stage;
  bool predicts_v = false;
  torch::Tensor abar;  // [T] float, not a parameter
  TokenEncoder text{nullptr};
  TinyUNet unet{nullptr};
};
TORCH_MODULE(TinyStageNet);

/// Loads stage `stage`'s weights from `folder` (stage<N>.pt, as written by SaveStageWeights).
absl::StatusOr<TinyStageNet> LoadTinyStage(const std::string& folder, const TinyPriorConfig& prior, int stage);
absl::Status SaveStageWeights(TinyStageNet& net, const std::string& path);

/// abar_t of the prior's schedule as a tensor [T] (float64).
torch::Tensor AlphasCumprod(const TinyPriorConfig& prior);

}  // namespace pb
