/** @file pattern_drawing.h
 *  @brief `eval-prior --drawings`: does the prior draw the pattern it names? For held-out
 *  patterned renders, stage 2 samples over the true low-resolution image, each scored with the
 *  benchmark's pattern scores (trained pose and any pose) on the render's own surface points. Naming a pattern (the caption
 *  classification) is not drawing it; an edit needs the drawing. */
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/status.h"
#include "prior/prior_sampler.h"

namespace pb {

struct DrawingEvalOptions {
  int renders_per_pattern = 20;  // striped, dotted, checkered
  int samples = 4;               // stage-2 samples per render
  int min_part_pixels = 24;      // a view showing less of the part at the top resolution is redrawn
  PriorSampleOptions sampling;   // DDIM steps, guidance (prior.json's), z_s noise level, threads
  uint64_t seed = 0;
  uint64_t mesh_seed_base = 3'500'000;  // unseen by training, the benchmark and its validation tasks
  std::function<void(int done, int total)> progress;  // after each render, when set
};

/// Mean trained-pose pattern scores (pattern_match.h; 1 = the training pattern, 0 = none of it) of
/// one pattern's renders, over the painted part's pixels at the top resolution.
struct PatternDrawing {
  std::string pattern;
  int renders = 0;
  double truth = 0;     // the true render: what a perfect drawing scores at this resolution
  double given = 0;     // the low-resolution image stage 2 is given, upsampled: no drawing at all
  double drawn = 0;     // stage-2 samples of the true caption
  double unworded = 0;  // stage-2 samples of the caption less its pattern word, on the same noise
  /// The same in the best pose (AnyPosePatternScore): drawn well above trained-pose drawn means
  /// the pattern is drawn, but turned from the pose the training renders paint it in.
  double given_any_pose = 0, drawn_any_pose = 0;
  /// The drawings at their best period (AnyScalePatternFit), and that period as a multiple of the
  /// trained one (geometric mean over samples): whether the prior draws the pattern at its 3D size.
  /// The given image's period is the control: what the low-resolution image itself suggests.
  double drawn_any_scale = 0, drawn_period = 1, given_period = 1;
  /// drawn_period over the nearer and the farther half of the camera distances (split at the
  /// sampling range's middle): a prior that draws a pattern at a fixed width in pixels paints it
  /// coarser in 3D from farther away (by up to the 1.5 : 1 of the distances).
  double drawn_period_near = 0, drawn_period_far = 0;  // 0: no render at that distance
  int near_renders = 0, far_renders = 0;
  /// Per part (SemanticPartNames order): {renders, sum of drawn, sum of given}.
  std::vector<std::array<double, 3>> by_part;
};

/// Runs the tiny prior in `folder`; one entry per pattern.
absl::StatusOr<std::vector<PatternDrawing>> EvaluatePatternDrawing(const std::string& folder,
                                                                   const DrawingEvalOptions& options);
/// Markdown: the scores per pattern, then drawn / given per part.
std::string PatternDrawingTable(const std::vector<PatternDrawing>& results);

}  // namespace pb
