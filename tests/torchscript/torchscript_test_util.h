// Fixtures of the torchscript backend tests: stand-in model folders and Python's reference.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "common/status.h"
#include "scorer/cascade_stage.h"

namespace pb {

/// Folders written by tools/make_standin_models.py.
struct StandinModels {
  std::string stage1, stage2, stage1_fp16;  // model folders
  std::string reference;                    // requests.txt, tokens.txt, *.f32
};

/// Runs tools/make_standin_models.py with /usr/bin/python3 on first use, into the build tree
/// under a name derived from the script's contents, so every test process (gtest_discover_tests
/// runs one per test) reuses one generation. The error says to run tools/setup.
const absl::StatusOr<StandinModels>& Standins();

/// reference/requests.txt: "key value" lines, the value being the rest of the line.
std::map<std::string, std::string> ReadReferenceValues(const StandinModels& models);

/// A raw little-endian float32 file of the reference folder.
std::vector<float> ReadFloats(const StandinModels& models, const std::string& name);

/// The reference request of `stage` (1: 2 views at 64; 2: 2 views at 256 over 64).
ScoreRequest ReferenceRequest(const StandinModels& models, int stage);

/// A "torchscript" config for `folder` with IF's stage layout (64, or 256 over 64).
StageConfig TorchScriptConfig(const std::string& folder, int stage,
                              std::map<std::string, std::string> params = {});

/// max |a - b|, or infinity when the sizes differ.
double MaxAbsDiff(const std::vector<float>& a, const std::vector<float>& b);

}  // namespace pb
