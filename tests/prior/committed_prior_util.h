// The committed tiny prior's stages, for the tests that score with it.
#pragma once

#include "scorer/cascade_stage.h"

namespace pb {

/// Stage `stage` of scorer/models/tiny (16 or 64 px) with `guidance` (the authors' form).
StageConfig CommittedStage(int stage, double guidance);

}  // namespace pb
