/** @file score_request_codec.h
 *  @brief ScoreRequest to and from its wire message (proto/paintbrush/v1/scorer.proto); the
 *  images go through the common tensor codec. */
#pragma once

#include "common/status.h"
#include "paintbrush/v1/scorer.pb.h"
#include "scorer/cascade_stage.h"

namespace pb {

/// Wire form of `request`; the images travel as `image_dtype`.
absl::Status EncodeScoreRequest(const ScoreRequest& request, paintbrush::v1::DType image_dtype,
                                paintbrush::v1::ScoreRequest* message);

/// In-process form of `message`. Only the encoding is checked here; shapes against a stage,
/// pixel values and timesteps are ValidateScoreRequest's job.
absl::StatusOr<ScoreRequest> DecodeScoreRequest(const paintbrush::v1::ScoreRequest& message);

}  // namespace pb
