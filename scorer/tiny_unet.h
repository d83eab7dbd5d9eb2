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

/// What a stage is conditioned on: a pooled vector for FiLM, and (text_encoder "tokens") one
/// vector per token with a learned null token first, and a mask of the real ones.
struct TextCondition {
  torch::Tensor pooled;  // [B, cond_dim]
  torch::Tensor tokens;  // [B, 1 + L, cond_dim] or undefined
  torch::Tensor mask;    // [B, 1 + L] bool (the null token is always on) or undefined
};

/// Token ids [B, L] -> conditioning: embeddings of (word, position), averaged over the real
/// tokens, through an MLP. An all-padding row gets a learned null vector. With `per_token`, also
/// each token's embedding through its own MLP, for cross-attention.
struct TokenEncoderImpl : torch::nn::Module {
  TokenEncoderImpl(int vocabulary, int max_tokens, int width, int cond_dim, bool per_token = false);
  TextCondition forward(const torch::Tensor& tokens);
  torch::nn::Embedding words{nullptr}, positions{nullptr};
  torch::nn::Linear fc1{nullptr}, fc2{nullptr}, token1{nullptr}, token2{nullptr};
  torch::Tensor null, null_token;
};
TORCH_MODULE(TokenEncoder);

/// Multi-head cross-attention from every pixel of a feature map to the prompt's tokens, added
/// residually (its output projection starts at zero, so a new block is the identity).
struct CrossAttentionImpl : torch::nn::Module {
  CrossAttentionImpl(int channels, int cond_dim, int heads);
  torch::Tensor forward(const torch::Tensor& x, const TextCondition& text);
  int heads;
  torch::nn::GroupNorm norm{nullptr};
  torch::nn::Linear q{nullptr}, k{nullptr}, v{nullptr}, out{nullptr};
};
TORCH_MODULE(CrossAttention);

/// Residual block: GroupNorm, SiLU, 3x3 conv, FiLM from the conditioning, GroupNorm, SiLU, 3x3
/// conv; then, with `attention`, cross-attention to the prompt's tokens.
struct ResBlockImpl : torch::nn::Module {
  ResBlockImpl(int in, int out, int cond_dim, bool attention = false);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& cond, const TextCondition& text = {});
  torch::nn::GroupNorm norm1{nullptr}, norm2{nullptr};
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, skip{nullptr};
  torch::nn::Linear film{nullptr};
  CrossAttention attend{nullptr};
};
TORCH_MODULE(ResBlock);

/// The noise predictor of one stage. With space_to_depth f > 1 the image is pixel-unshuffled by
/// f first (the UNet runs at R/f with f^2 times the channels) and shuffled back at the end.
struct TinyUNetImpl : torch::nn::Module {
  TinyUNetImpl(const TinyStageConfig& stage, int cond_dim);
  /// z_t [B,3,R,R]; t [B] int64; text (pooled [B,cond_dim]); stage 2: z_s_up [B,3,R,R] and s [B].
  torch::Tensor forward(const torch::Tensor& z_t, const torch::Tensor& t, const TextCondition& text,
                        const torch::Tensor& z_s_up = {}, const torch::Tensor& s = {});
  TinyStageConfig config;
  torch::nn::Linear t1{nullptr}, t2{nullptr}, s1{nullptr}, s2{nullptr};
  torch::nn::Conv2d stem{nullptr}, head{nullptr};
  torch::nn::GroupNorm head_norm{nullptr};
  torch::nn::ModuleList down{nullptr}, downsample{nullptr}, up{nullptr};
  torch::nn::ModuleList down_more{nullptr}, up_more{nullptr};  // blocks > 1: the level's further blocks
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

/// Warm start: copies every tensor of the weights file `path` (as SaveStageWeights writes) into
/// the same-named tensor of `net`. The file must be a subset of `net`, shape for shape, so a newer
/// architecture that only adds blocks (e.g. cross-attention, whose output starts at zero) starts
/// as the older network. Returns the names of `net`'s tensors the file did not have.
absl::StatusOr<std::vector<std::string>> LoadMatchingWeights(TinyStageNet& net, const std::string& path);

/// Warm start across space-to-depth: `into` is `from`'s architecture run at full resolution
/// (space_to_depth 1, `from`'s f > 1). Every tensor is copied except the first and last
/// convolutions, which fold their f*f sub-pixel weights: the stem's are summed (a flat image gets
/// the same features) and the head's averaged (each f x f block's mean output is kept). Returns the
/// names of `into`'s tensors that `from` lacks (fresh blocks); any other shape difference is refused.
absl::StatusOr<std::vector<std::string>> UnfoldSpaceToDepth(TinyStageNet& from, TinyStageNet& into);

/// abar_t of the prior's schedule as a tensor [T] (float64).
torch::Tensor AlphasCumprod(const TinyPriorConfig& prior);

}  // namespace pb
