/** @file pattern_match.h
 *  @brief How much of the prompted pattern a painted part shows: the weighted correlation of its
 *  painted colour with the pattern, in the pose the prior was trained on (best phase), in the
 *  best pose about the part's centre (best rotation and phase), or at the best period. */
#pragma once

#include <vector>

#include "common/vec.h"
#include "prior/prior_dataset.h"

namespace pb {

/// A painted part, sampled: surface points, how far each is from white towards the prompted
/// colour (1 colour, 0 white), and each point's weight (its share of the area; 0 leaves it out).
struct PaintedPart {
  std::vector<Vec3> points;
  std::vector<double> value, weight;
};

/// The correlation with `pattern` placed as the training renders place it (stripes across the
/// part's axis, lattices along the mesh's axes) at the best phase: 1 for the training pattern.
double TrainedPosePatternScore(Pattern pattern, const PartFrame& part, const PaintedPart& painted);

/// The correlation with `pattern` at the trained scale in the best pose: any rotation about the
/// part's centre (512 fixed draws, then a local search) and the best phase. Stripes painted at a
/// slant, or a lattice turned, score as the trained pose would score them upright. Never below
/// TrainedPosePatternScore; with more poses to choose from, a texture without the pattern scores
/// higher here than there (docs/benchmark.md has the controls).
double AnyPosePatternScore(Pattern pattern, const PartFrame& part, const PaintedPart& painted);

/// The best period's score and which period it is, as a multiple of the trained one.
struct ScaleFit {
  double score = 0;
  double period = 1;  // 1.25: the painted pattern is a quarter coarser than the training renders'
};

/// The correlation with `pattern` in the trained pose at the best period: from 1/2 to 2
/// times the trained one (4% steps, the best refined to 0.5%) and the best phase. A 2D prior
/// reads the pattern's size from how big the creature looks, so stripes can come out right but
/// a fifth too fine, which the trained-pose score (one period) rates like no stripes. Never
/// below TrainedPosePatternScore (period 1 where nothing scores more); like the any-pose score,
/// more freedom lifts a pattern-less texture too.
ScaleFit AnyScalePatternFit(Pattern pattern, const PartFrame& part, const PaintedPart& painted);
double AnyScalePatternScore(Pattern pattern, const PartFrame& part, const PaintedPart& painted);

}  // namespace pb
