#include "tests/prior/committed_prior_util.h"

#include <string>

namespace pb {

StageConfig CommittedStage(int stage, double guidance) {
  StageConfig c;
  c.type = "tiny";
  c.stage = stage;
  c.resolution = stage == 1 ? 16 : 64;
  c.lower_resolution = stage == 1 ? 0 : 16;
  c.params = {{"guidance_scale", std::to_string(guidance)}};
  return c;
}

}  // namespace pb
