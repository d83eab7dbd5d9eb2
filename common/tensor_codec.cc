#include "common/tensor_codec.h"

#include <cstring>
#include <string>

#include "absl/base/config.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

#ifndef ABSL_IS_LITTLE_ENDIAN
#error "float32 tensors are copied as host bytes; the wire format is little-endian"
#endif

// A protobuf message is at most 2 GiB, so no tensor on the wire holds more bytes than this.
constexpr int64_t kMaxTensorBytes = int64_t(1) << 31;

uint32_t FloatBits(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, sizeof(bits));
  return bits;
}

float BitsFloat(uint32_t bits) {
  float value;
  std::memcpy(&value, &bits, sizeof(value));
  return value;
}

// Bytes per element; 0 for dtypes this codec does not carry.
int ElementBytes(v1::DType dtype) {
  switch (dtype) {
    case v1::FLOAT32:
      return 4;
    case v1::FLOAT16:
      return 2;
    default:
      return 0;
  }
}

std::string DTypeName(int dtype) {
  return v1::DType_IsValid(dtype) ? v1::DType_Name(dtype) : absl::StrCat("unknown (", dtype, ")");
}

std::string ShapeString(const v1::Tensor& tensor) {
  return absl::StrCat("[", absl::StrJoin(tensor.shape(), ","), "]");
}

}  // namespace

uint16_t FloatToHalf(float value) {
  const uint32_t bits = FloatBits(value);
  const uint16_t sign = uint16_t((bits >> 16) & 0x8000u);
  uint32_t magnitude = bits & 0x7fffffffu;
  if (magnitude >= 0x7f800000u) {
    // Infinity stays infinity; NaN keeps its top payload bits and stays quiet.
    const uint16_t payload =
        magnitude > 0x7f800000u ? uint16_t(0x200u | ((magnitude >> 13) & 0x3ffu)) : 0;
    return uint16_t(sign | 0x7c00u | payload);
  }
  // 65520 is halfway between the largest half (65504, odd mantissa) and 65536: ties go up.
  if (magnitude >= 0x477ff000u) return uint16_t(sign | 0x7c00u);
  if (magnitude >= 0x38800000u) {
    // Normal half: rebias the exponent (127 -> 15) and round the 13 dropped mantissa bits to
    // nearest even; a carry out of the mantissa correctly bumps the exponent.
    const uint32_t odd = (magnitude >> 13) & 1u;
    magnitude += 0xc8000000u + 0xfffu + odd;
    return uint16_t(sign | (magnitude >> 13));
  }
  // Subnormal half: value = k * 2^-24 with k = mantissa24 * 2^(exponent - 126).
  const int exponent = int(magnitude >> 23);
  if (exponent < 102) return sign;  // below 2^-25, rounds to zero
  const uint32_t mantissa = (magnitude & 0x7fffffu) | 0x800000u;
  const int shift = 126 - exponent;  // 14 .. 24
  uint32_t k = mantissa >> shift;
  const uint32_t rest = mantissa & ((1u << shift) - 1);
  const uint32_t halfway = 1u << (shift - 1);
  if (rest > halfway || (rest == halfway && (k & 1u))) ++k;  // may round up to the first normal
  return uint16_t(sign | k);
}

float HalfToFloat(uint16_t half) {
  const uint32_t sign = uint32_t(half & 0x8000u) << 16;
  const uint32_t exponent = (half >> 10) & 0x1fu;
  const uint32_t mantissa = half & 0x3ffu;
  if (exponent == 0) {
    // Zero or subnormal: mantissa * 2^-24, exact in float.
    const float magnitude = float(mantissa) * BitsFloat(0x33800000u);
    return BitsFloat(sign | FloatBits(magnitude));
  }
  if (exponent == 31) return BitsFloat(sign | 0x7f800000u | (mantissa << 13));
  return BitsFloat(sign | ((exponent + 112) << 23) | (mantissa << 13));
}

absl::Status EncodeTensor(const ImageBatch& images, v1::DType dtype, absl::string_view field,
                          v1::Tensor* tensor) {
  const int element_bytes = ElementBytes(dtype);
  if (element_bytes == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".dtype: expected FLOAT32 or FLOAT16, got ", DTypeName(dtype)));
  }
  const size_t count = size_t(images.batch) * images.image_size();
  if (images.batch < 0 || images.data.size() != count) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": shape [", images.batch, ",", images.channels, ",", images.height, ",",
        images.width, "] needs ", count, " floats, data has ", images.data.size()));
  }
  if (int64_t(count) * element_bytes >= kMaxTensorBytes) {
    return absl::ResourceExhaustedError(
        absl::StrCat(field, ": ", count * element_bytes, " bytes exceed the 2 GiB protobuf limit"));
  }
  tensor->Clear();
  // An empty batch is the absent tensor, the one DecodeTensor reads back as an empty batch.
  if (images.batch == 0 && images.data.empty()) return absl::OkStatus();
  for (int dim : {images.batch, images.channels, images.height, images.width}) {
    tensor->add_shape(dim);
  }
  tensor->set_dtype(dtype);
  std::string* data = tensor->mutable_data();
  data->resize(count * element_bytes);
  if (dtype == v1::FLOAT32) {
    if (count > 0) std::memcpy(data->data(), images.data.data(), data->size());
  } else {
    char* out = data->data();
    for (size_t i = 0; i < count; ++i) {
      const uint16_t half = FloatToHalf(images.data[i]);
      out[2 * i] = char(half & 0xffu);
      out[2 * i + 1] = char(half >> 8);
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<ImageBatch> DecodeTensor(const v1::Tensor& tensor, absl::string_view field) {
  if (tensor.shape().empty() && tensor.data().empty() && tensor.dtype() == v1::DTYPE_UNSPECIFIED) {
    return ImageBatch();
  }
  if (tensor.shape_size() != 4) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".shape: expected 4 dimensions [B,C,H,W], got ", ShapeString(tensor)));
  }
  const int element_bytes = ElementBytes(tensor.dtype());
  if (element_bytes == 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ".dtype: expected FLOAT32 or FLOAT16, got ", DTypeName(tensor.dtype())));
  }
  int64_t count = 1;
  for (int i = 0; i < 4; ++i) {
    const int64_t dim = tensor.shape(i);
    if (dim < 1 || dim > kMaxTensorBytes / (count * element_bytes)) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".shape[", i, "] = ", dim, ": expected a positive dimension with ",
                       "the whole tensor under 2 GiB, shape ", ShapeString(tensor)));
    }
    count *= dim;
  }
  const int64_t expected_bytes = count * element_bytes;
  if (int64_t(tensor.data().size()) != expected_bytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".data: shape ", ShapeString(tensor), " of ", DTypeName(tensor.dtype()),
                     " needs ", expected_bytes, " bytes, got ", tensor.data().size()));
  }
  ImageBatch images(int(tensor.shape(0)), int(tensor.shape(1)), int(tensor.shape(2)),
                    int(tensor.shape(3)));
  const char* in = tensor.data().data();
  if (tensor.dtype() == v1::FLOAT32) {
    std::memcpy(images.data.data(), in, size_t(expected_bytes));
  } else {
    for (int64_t i = 0; i < count; ++i) {
      const uint16_t half = uint16_t(uint8_t(in[2 * i]) | uint16_t(uint8_t(in[2 * i + 1])) << 8);
      images.data[i] = HalfToFloat(half);
    }
  }
  return images;
}

}  // namespace pb
