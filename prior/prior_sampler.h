/** @file prior_sampler.h
 *  @brief Images from the tiny prior (`paintbrush sample-prior`, `eval-prior`): DDIM through
 *  both stages. No torch in this header. */
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"

namespace pb {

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

/// Stage 2 alone, over given low-resolution images ([count,3,r,r] in [0,1] at stage 1's resolution,
/// noised at `augment_level` as CSD's z_s is): one stage-2 sample of `prompt` per image.
absl::StatusOr<ImageBatch> SampleTinyStage2(const std::string& folder, const std::string& prompt,
                                            const ImageBatch& low, const PriorSampleOptions& options);

}  // namespace pb
