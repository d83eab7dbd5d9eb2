/** @file tiny_prior.h
 *  @brief The `tiny` cascaded text-to-image prior the project trains itself (16^2 base stage,
 *  4x super-resolution stage): its folder format (prior.json + stage1.pt + stage2.pt); the
 *  backend is tiny_stage.h, the trainer and sampler are in prior/. No torch in this header. */
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"

namespace pb {

struct TinyStageConfig {
  int stage = 1;
  int resolution = 16;
  int lower_resolution = 0;           // stage 2: the base stage's resolution
  std::vector<int> channels{32, 64, 64};  // per UNet level (the last is the middle)
  int space_to_depth = 1;             // pixel-unshuffle factor before the UNet
  /// What the UNet outputs: "epsilon" (the noise) or "v" (sqrt(abar) eps - sqrt(1 - abar) x0,
  /// which weighs every noise level alike, so a super-resolution stage learns to read its
  /// low-resolution image even where z_t is nearly pure noise). Scoring sees eps either way.
  std::string prediction = "epsilon";
  /// Cross-attention from the image to the prompt's tokens in every UNet block whose feature map
  /// is at most this many pixels wide (0: none; needs text_encoder "tokens").
  int attention_resolution = 0;
  /// ResBlocks per UNet level, down and up. Those after the first start as the identity, so a
  /// net with more blocks warm-starts from one with fewer as the same function.
  int blocks = 1;
};

/// prior.json: the architecture, the vocabulary and how the weights were made.
struct TinyPriorConfig {
  std::vector<std::string> vocabulary;  // [0] "<pad>", [1] "<unk>", then words
  int max_tokens = 16;
  int text_width = 64;
  int cond_dim = 128;
  /// "mean": one vector per prompt (word + position embeddings averaged), FiLM only. "tokens": the
  /// same pooled vector for FiLM plus one vector per token for the stages' cross-attention, so a
  /// block can read which colour and pattern go with the part instead of a bag of words.
  std::string text_encoder = "mean";
  std::vector<TinyStageConfig> stages;  // stage 1, stage 2
  std::string schedule = "cosine";
  int num_timesteps = 1000;
  double guidance_scale = 6.5;  // default of the backend and the sampler: eps_c + g (eps_c - eps_u)
  /// Stage 2 saw its low-resolution image noised at s in [0, augment_max) only: above that the
  /// image says too little for a small model to learn to use it.
  int augment_max = 1000;
  /// How stage 2 is given z_s (ZsOrder of scorer/torch_placement.h): "noise_then_upsample", the
  /// order the trainer uses (noise at 16^2, the net upsamples, bilinear, align_corners=False) and
  /// the default when prior.json has no z_s_order; or IF's "upsample_then_noise". The backend and
  /// the sampler follow it; the trainer writes its own.
  std::string z_s_order = "noise_then_upsample";
  // Provenance (written by the trainer, informational).
  std::string command;
  uint64_t seed = 0;
  std::vector<int> trained_steps;  // per stage
  int dataset_size = 0;
  std::vector<std::string> held_out_captions;
};

/// The default architecture for `vocabulary` (16^2 -> 64^2). "v1": FiLM from the averaged
/// prompt, stage 1 predicts eps (the first committed weights); "v2": per-token cross-attention
/// at 8^2 and below, a wider middle in stage 1, v prediction in both stages; "v3": v2 with stage 2
/// attending at 16^2 as well; "v4": v2 with two blocks per level in stage 2 (both add blocks
/// that start at zero, so v2 weights warm-start them); "v5": v2 with stage 2 at full resolution
/// (no space-to-depth, attending at 16^2), whose patterns need not fit a 32^2 grid.
TinyPriorConfig DefaultTinyPriorConfig(std::vector<std::string> vocabulary, const std::string& architecture = "v1");
absl::StatusOr<TinyPriorConfig> ReadTinyPriorConfig(const std::string& folder);
absl::Status WriteTinyPriorConfig(const TinyPriorConfig& config, const std::string& folder);

/// Where the committed weights live (the source tree's scorer/models/tiny, or $PB_TINY_PRIOR).
std::string DefaultTinyPriorFolder();

}  // namespace pb
