/** @file model_spec.h
 *  @brief What a renderer needs of an edit's config to build its model. The renderer owns this
 *  shape; the config's schema (coordinator/edit_config.h) decodes OpenRequest.model_config_json
 *  into it and is handed in by whoever assembles the process, so the renderer knows no key of
 *  the edit loop. */
#pragma once

#include <functional>
#include <string>

#include "common/status.h"
#include "renderer/edit_model.h"
#include "renderer/mesh.h"

namespace pb {

/// Stage resolutions a renderer accepts (the config's range for them too).
inline constexpr int kMinStageResolution = 4;
inline constexpr int kMaxStageResolution = 4096;

struct ModelSpec {
  std::string mesh;         // loaded when an Open carries no mesh bytes
  LoadOptions mesh_limits;  // meshes over these are refused at load
  ModelConfig model;        // its stage_resolutions: the default when an Open names none
  int views = 4;            // per step, for the memory estimate
};

/// Decodes a config document; `source` names it in errors. INVALID_ARGUMENT for a bad one.
using ModelSpecDecoder =
    std::function<absl::StatusOr<ModelSpec>(const std::string& text, const std::string& source)>;

}  // namespace pb
