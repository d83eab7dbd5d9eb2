/** @file tiny_stage.h
 *  @brief The `tiny` prior as a CascadeStage backend (tiny_prior.h is its folder format). */
#pragma once

namespace pb {

/// Makes CreateStage() accept type "tiny". params: `weights` (folder, default
/// DefaultTinyPriorFolder()), `guidance_scale` (default prior.json's), `max_batch` (default 64),
/// `num_threads`, `device` (cpu | cuda:N) and `dtype` (fp32 | fp16; fp16 only on a GPU). The config's resolution and lower_resolution must match the weights'.
void RegisterTinyBackend();

}  // namespace pb
