/** @file renderer_requests.h
 *  @brief Decoding and checking the wire parts of Render and Apply requests (cameras, gradient
 *  images), apart from the service so that they can be tested and fuzzed without a model. */
#pragma once

#include <string>
#include <vector>

#include "common/status.h"
#include "paintbrush/v1/renderer.pb.h"
#include "renderer/camera.h"
#include "renderer/edit_model.h"

namespace pb {

/// RenderRequest.cameras: three-value eye/target/up and a field of view in (0, 180) degrees;
/// errors name the camera and field ("cameras[1].up: expected 3 values, got 2").
absl::StatusOr<std::vector<Camera>> DecodeCameras(
    const google::protobuf::RepeatedPtrField<paintbrush::v1::Camera>& messages);

/// ApplyRequest.gradients: each branch (0..2) at most once, its stages decoded by DecodeTensor;
/// a stage with no shape sent nothing that step and gives an empty ImageBatch.
absl::StatusOr<BranchImages> DecodeGradients(
    const google::protobuf::RepeatedPtrField<paintbrush::v1::BranchImages>& messages);

}  // namespace pb
