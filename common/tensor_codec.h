/** @file tensor_codec.h
 *  @brief ImageBatch to and from the wire Tensor of proto/paintbrush/v1/tensor.proto (every
 *  service's images): shape + dtype + raw little-endian bytes, float32 or float16 (IEEE
 *  binary16, round to nearest even). */
#pragma once

#include <cstdint>

#include "absl/strings/string_view.h"
#include "common/image.h"
#include "common/status.h"
#include "paintbrush/v1/tensor.pb.h"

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

}  // namespace pb
