/** @file torchscript_stage.h
 *  @brief The `torchscript` cascade stage: a DeepFloyd IF UNet and its T5 text encoder as
 *  TorchScript modules in a model folder (format: docs/torchscript-backend.md). */
#pragma once

#include <memory>
#include <string>

#include "common/status.h"
#include "scorer/cascade_stage.h"

namespace pb {

/// `manifest.json` of a model folder. Every key but z_s_order is required; unknown keys are an
/// error.
struct TorchScriptManifest {
  int stage = 1;             // 1: IF-I signature, 2: IF-II (super-resolution) signature
  int resolution = 64;       // of the stage's images
  int lower_resolution = 0;  // of z_s for stage 2, 0 for stage 1
  std::string schedule = "cosine";
  int num_timesteps = 1000;
  std::string dtype = "float32";  // of the stored weights: "float32" or "float16"
  /// What the traced graph computes in (optional, default "float32"): "float16" graphs are traced
  /// on a GPU and run there only; params.dtype must agree.
  std::string compute_dtype = "float32";
  double guidance_scale = 20.0;   // eps = eps_text + g (eps_text - eps_uncond)
  int text_dim = 4096;            // width D of the T5 embeddings [max_length, D]
  int max_length = 77;            // T5 tokens per prompt
  std::string model_id;           // provenance, reported in StageInfo::model_id
  /// Stage 2: how z_s is made from the low-resolution image (scorer/torch_placement.h, ZsOrder).
  /// Optional; DeepFloyd IF's "upsample_then_noise" when absent.
  std::string z_s_order = "upsample_then_noise";
};

/// Reads and checks `folder`/manifest.json; errors name the file and the key.
absl::StatusOr<TorchScriptManifest> ReadTorchScriptManifest(const std::string& folder);

/// The stage of `config` (type "torchscript"). params: `model` (the folder, required),
/// `guidance_scale` (default: the manifest's), `max_batch` (views per forward, default 64),
/// `text_cache_size` (prompts, default 64), `num_threads` (calls at::set_num_threads, which is
/// process-wide; unset leaves LibTorch's default), `device` (cpu | cuda:N, default cpu) and
/// `dtype` (fp32 | fp16 of the UNet; default fp32 on the CPU, the manifest's dtype on a GPU).
/// `device=cuda:N` on a LibTorch without CUDA and fp16 on the CPU are refused here
/// (FAILED_PRECONDITION). The T5 encoder runs on the CPU in fp32 either way (embeddings are
/// cached per prompt). The manifest's stage, resolution, lower_resolution and schedule must
/// match the config's.
absl::StatusOr<std::unique_ptr<CascadeStage>> CreateTorchScriptStage(const StageConfig& config);

/// Makes CreateStage() accept type "torchscript". Safe to call more than once.
void RegisterTorchScriptBackend();

}  // namespace pb
