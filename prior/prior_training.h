/** @file prior_training.h
 *  @brief The tiny prior's trainer (`paintbrush train-prior`): both stages side by side from
 *  captioned renders. No torch in this header. */
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/status.h"

namespace pb {

struct PriorTrainingOptions {
  std::string out;                 // folder: prior.json, stage*.pt, checkpoint/, samples.png, log.csv
  std::string architecture = "v1";  // DefaultTinyPriorConfig's; a resume keeps the checkpoint's
  /// Warm start (a first run only): a prior folder whose stage*.pt weights initialize the same-named
  /// tensors (LoadMatchingWeights); the architecture may add blocks to the folder's. A stage of 0
  /// steps is then not trained: its weights are the folder's, which must be all of it.
  std::string init_from;
  /// The stages init_from warm-starts; the others start from fresh weights (e.g. {1}: a new
  /// stage-2 architecture over a trained stage 1).
  std::vector<int> init_stages{1, 2};
  uint64_t seed = 0;
  std::vector<int> steps{6000, 7000};  // per stage (0: keep init_from's)
  std::vector<int> batch{64, 32};
  double learning_rate = 1e-3;
  int warmup = 200;
  double cfg_dropout = 0.1;        // captions replaced by the empty prompt
  int augment_max = 400;           // stage 2: s drawn in [0, augment_max)
  /// Stage 2: extra weight of the loss on the error's detail band (the error less its means over
  /// the low-resolution image's pixels): what the low-resolution image lacks, where patterns live.
  double detail_weight = 0;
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

/// Whether `options.init_from` can warm-start `options.architecture` (every stage's file a subset
/// of the net, all of it for a 0-step stage), checked before the minutes of rendering data. When
/// out/ holds a run to resume, only that init_from is a prior folder.
absl::Status CheckWarmStart(const PriorTrainingOptions& options);

/// Trains both stages from scratch or from init_from (or resumes from out/checkpoint), writes the EMA weights and
/// prior.json. Progress bars and a loss log; stops early (resumable) when `should_stop` says so.
absl::Status TrainTinyPrior(const PriorTrainingData& data, const PriorTrainingOptions& options,
                            const std::function<bool()>& should_stop = {});

}  // namespace pb
