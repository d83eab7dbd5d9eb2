/** @file tiny_prior.h
 *  @brief The `tiny` cascaded text-to-image prior the project trains itself (16^2 base stage,
 *  4x super-resolution stage): its folder format (prior.json + stage1.pt + stage2.pt), the
 *  scorer backend, the trainer and the sampler. No torch in this header. */
#pragma once

#include <cstdint>
#include <functional>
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
/// at 8^2 and below, a wider middle in stage 1, v prediction in both stages.
TinyPriorConfig DefaultTinyPriorConfig(std::vector<std::string> vocabulary, const std::string& architecture = "v1");
absl::StatusOr<TinyPriorConfig> ReadTinyPriorConfig(const std::string& folder);
absl::Status WriteTinyPriorConfig(const TinyPriorConfig& config, const std::string& folder);

/// Where the committed weights live (the source tree's scorer/models/tiny, or $PB_TINY_PRIOR).
std::string DefaultTinyPriorFolder();

/// Makes MakeStage() accept type "tiny". params: `weights` (folder, default
/// DefaultTinyPriorFolder()), `guidance_scale` (default prior.json's), `max_batch` (default 64),
/// `num_threads`, `device` (cpu | cuda:N) and `dtype` (fp32 | fp16; fp16 only on a GPU). The config's resolution and lower_resolution must match the weights'.
void RegisterTinyBackend();

struct PriorTrainingOptions {
  std::string out;                 // folder: prior.json, stage*.pt, checkpoint/, samples.png, log.csv
  std::string architecture = "v1";  // DefaultTinyPriorConfig's; a resume keeps the checkpoint's
  uint64_t seed = 0;
  std::vector<int> steps{6000, 7000};  // per stage
  std::vector<int> batch{64, 32};
  double learning_rate = 1e-3;
  int warmup = 200;
  double cfg_dropout = 0.1;        // captions replaced by the empty prompt
  int augment_max = 400;           // stage 2: s drawn in [0, augment_max)
  double ema_decay = 0.999;
  int checkpoint_every = 500;      // steps per stage (the defaults are the committed weights' run)
  int threads_per_stage = 1;       // the stages train side by side, one thread pool each
  bool quiet = false;
  std::string command;             // recorded in prior.json
};

/// The training images, 8-bit RGB HWC at the top stage's resolution, and their captions; the
/// base stage sees them area-downsampled.
struct PriorTrainingData {
  int resolution = 64;
  const std::vector<uint8_t>* pixels = nullptr;
  const std::vector<std::string>* captions = nullptr;
  std::vector<std::string> held_out_captions;
};

/// Trains both stages from scratch (or resumes from out/checkpoint), writes the EMA weights and
/// prior.json. Progress bars and a loss log; stops early (resumable) when `should_stop` says so.
absl::Status TrainTinyPrior(const PriorTrainingData& data, const PriorTrainingOptions& options,
                            const std::function<bool()>& should_stop = {});

struct PriorSampleOptions {
  int steps = 50;            // DDIM steps per stage
  double guidance_scale = -1;  // < 0: prior.json's
  int augment_level = 100;   // s: the noise level the base image is given to stage 2 at
  uint64_t seed = 0;
  int threads = 0;
};

/// Samples `count` images of `prompt` through the cascade: [0] base-stage images, [1] stage-2
/// images, each [count,3,R,R] in [0,1].
absl::StatusOr<std::vector<ImageBatch>> SampleTinyPrior(const std::string& folder, const std::string& prompt,
                                                        int count, const PriorSampleOptions& options);

}  // namespace pb
