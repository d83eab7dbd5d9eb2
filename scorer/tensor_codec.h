/** @file tensor_codec.h
 *  @brief Conversions between the in-process scorer types (ImageBatch, ScoreRequest) and the
 *  wire messages of proto/paintbrush/v1/scorer.proto: shape + dtype + raw little-endian bytes,
 *  float32 or float16 (IEEE binary16, round to nearest even). */
#pragma once

#include <cstdint>

#include "absl/strings/string_view.h"
#include "common/image.h"
#include "common/status.h"
#include "paintbrush/v1/scorer.pb.h"
#include "scorer/cascade_stage.h"

namespace pb {

/// IEEE binary16 from a float, rounding to nearest even; overflow gives infinity, NaN stays NaN.
uint16_t FloatToHalf(float value);
/// The float equal to a binary16 value (exact: every half is a float).
float HalfToFloat(uint16_t half);

/// Writes `images` as a [B,C,H,W] tensor of `dtype` (FLOAT32 or FLOAT16); `field` names it in
/// errors. An empty batch (B = 0, no data) is written as the absent tensor.
absl::Status EncodeTensor(const ImageBatch& images, paintbrush::v1::DType dtype,
                          absl::string_view field, paintbrush::v1::Tensor* tensor);

/// Reads a [B,C,H,W] tensor; `field` names it in errors ("images", "lower_images", ...). A tensor
/// with no shape, dtype or data is an absent one and gives an empty ImageBatch. Rejects other
/// ranks, non-positive dimensions, unknown dtypes and a byte count that does not match the shape.
absl::StatusOr<ImageBatch> DecodeTensor(const paintbrush::v1::Tensor& tensor,
                                        absl::string_view field);

/// Wire form of `request`; the images travel as `image_dtype`.
absl::Status EncodeScoreRequest(const ScoreRequest& request, paintbrush::v1::DType image_dtype,
                                paintbrush::v1::ScoreRequest* message);

/// In-process form of `message`. Only the encoding is checked here; shapes against a stage,
/// pixel values and timesteps are ValidateScoreRequest's job.
absl::StatusOr<ScoreRequest> DecodeScoreRequest(const paintbrush::v1::ScoreRequest& message);

}  // namespace pb
