/** @file prior_evaluation.h
 *  @brief `paintbrush eval-prior`: a prior measured on its own, not through edits. Zero-shot
 *  caption classification the diffusion-classifier way: for a held-out render, the caption
 *  whose expected denoising error over a fixed set of (t, noise) draws is lowest wins. */
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/status.h"
#include "scorer/cascade_stage.h"

namespace pb {

struct PriorEvalOptions {
  int renders_per_look = 20;  // per branch look (texture, localization, background)
  int draws = 8;              // (t, noise) draws per render, shared by every candidate caption
  int t_min = 50, t_max = 950;
  int s_min = 20, s_max = 380;  // stage 2: noise level of the true low-resolution image
  uint64_t seed = 0;
  /// Creatures from this seed on: unseen by the prior (training 0..399), the benchmark
  /// (1,000,000..) and its validation tasks (2,000,000..).
  uint64_t mesh_seed_base = 3'000'000;
  std::function<void(int done, int total)> progress;  // after each render, when set
};

/// Accuracy of one attribute of one look: the true caption against every caption that differs
/// from it in that attribute alone.
struct AttributeAccuracy {
  std::string look, attribute;  // "texture", "part" | "colour" | "pattern"
  int candidates = 0;           // chance = 1 / candidates
  int renders = 0;
  int correct[2] = {0, 0};      // stage 1; stage 2 given the true low-resolution image
  /// What was confused with what: the attribute's values in candidate order ("none" for no
  /// pattern), and confusion[stage - 1][truth][named] counts.
  std::vector<std::string> labels;
  std::vector<std::vector<int>> confusion[2];
  /// Where it fails: per part of the truth (SemanticPartNames order) {renders, correct at
  /// stage 1, correct at stage 2}; a colour or pattern on the tail covers a pixel or two at 16².
  std::vector<std::array<int, 3>> by_part;
};

/// `stage1` and `stage2` must score without guidance (guidance_scale 0: the residual is the
/// conditional prediction's error) at 16/64 or any resolutions where the lower divides the upper.
absl::StatusOr<std::vector<AttributeAccuracy>> EvaluatePrior(CascadeStage& stage1, CascadeStage& stage2,
                                                             const PriorEvalOptions& options);
/// The Markdown table of the results.
std::string PriorEvalTable(const std::vector<AttributeAccuracy>& results);
/// Markdown: accuracy per part of the truth, and each attribute's confusion matrix per stage.
std::string PriorEvalDetails(const std::vector<AttributeAccuracy>& results);

}  // namespace pb
