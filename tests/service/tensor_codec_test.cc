#include "common/tensor_codec.h"
#include "scorer/score_request_codec.h"

#include <cmath>
#include <cstring>
#include <limits>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/service/service_test_util.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;
using ::testing::HasSubstr;

uint32_t Bits(float f) {
  uint32_t b;
  std::memcpy(&b, &f, 4);
  return b;
}

bool IsHalfNaN(uint16_t h) { return (h & 0x7c00u) == 0x7c00u && (h & 0x3ffu) != 0; }

TEST(HalfTest, EveryHalfRoundTripsThroughFloat) {
  for (uint32_t h = 0; h < 0x10000u; ++h) {
    if (IsHalfNaN(uint16_t(h))) {
      EXPECT_TRUE(std::isnan(HalfToFloat(uint16_t(h))));
      EXPECT_TRUE(IsHalfNaN(FloatToHalf(HalfToFloat(uint16_t(h)))));
      continue;
    }
    ASSERT_EQ(FloatToHalf(HalfToFloat(uint16_t(h))), h) << std::hex << h;
  }
}

TEST(HalfTest, KnownValues) {
  EXPECT_EQ(HalfToFloat(0x3c00), 1.f);
  EXPECT_EQ(HalfToFloat(0xc000), -2.f);
  EXPECT_EQ(HalfToFloat(0x7bff), 65504.f);               // largest finite
  EXPECT_EQ(HalfToFloat(0x0400), std::ldexp(1.f, -14));  // smallest normal
  EXPECT_EQ(HalfToFloat(0x0001), std::ldexp(1.f, -24));  // smallest subnormal
  EXPECT_EQ(Bits(HalfToFloat(0x8000)), 0x80000000u);     // -0
  EXPECT_EQ(HalfToFloat(0x7c00), std::numeric_limits<float>::infinity());
  EXPECT_EQ(FloatToHalf(std::numeric_limits<float>::quiet_NaN()) & 0x7c00u, 0x7c00u);
  EXPECT_TRUE(IsHalfNaN(FloatToHalf(std::numeric_limits<float>::quiet_NaN())));
}

// Between two adjacent halves a and b: below the midpoint gives a, above gives b, and the
// midpoint itself gives the one with an even mantissa.
TEST(HalfTest, RoundsToNearestEven) {
  for (uint32_t h = 0; h < 0x7bffu; ++h) {
    const float a = HalfToFloat(uint16_t(h)), b = HalfToFloat(uint16_t(h + 1));
    const float mid = 0.5f * (a + b);  // exact: halves carry 11 significant bits
    ASSERT_EQ(FloatToHalf(std::nextafter(mid, a)), h);
    ASSERT_EQ(FloatToHalf(std::nextafter(mid, b)), h + 1);
    ASSERT_EQ(FloatToHalf(mid), (h & 1u) ? h + 1 : h) << std::hex << h;
    ASSERT_EQ(FloatToHalf(-mid), 0x8000u | ((h & 1u) ? h + 1 : h));
  }
}

TEST(HalfTest, OverflowAndUnderflow) {
  // 65520 is the midpoint between 65504 (odd mantissa) and 2^16: it rounds up to infinity.
  EXPECT_EQ(FloatToHalf(std::nextafter(65520.f, 0.f)), 0x7bffu);
  EXPECT_EQ(FloatToHalf(65520.f), 0x7c00u);
  EXPECT_EQ(FloatToHalf(-1e10f), 0xfc00u);
  // 2^-25 is the midpoint between 0 and the smallest subnormal: ties to even gives 0.
  EXPECT_EQ(FloatToHalf(std::ldexp(1.f, -25)), 0x0000u);
  EXPECT_EQ(FloatToHalf(std::nextafter(std::ldexp(1.f, -25), 1.f)), 0x0001u);
  EXPECT_EQ(FloatToHalf(std::numeric_limits<float>::denorm_min()), 0x0000u);
  EXPECT_EQ(FloatToHalf(-std::numeric_limits<float>::denorm_min()), 0x8000u);
}

TEST(TensorCodecTest, Float32RoundTripIsBitwise) {
  ImageBatch images(2, 3, 4, 5);
  for (size_t i = 0; i < images.data.size(); ++i) images.data[i] = std::sin(float(i)) * 1e-3f;
  images.data[7] = -0.f;
  v1::Tensor tensor;
  ASSERT_TRUE(EncodeTensor(images, v1::FLOAT32, "images", &tensor).ok());
  EXPECT_THAT(tensor.shape(), ::testing::ElementsAre(2, 3, 4, 5));
  EXPECT_EQ(tensor.data().size(), images.data.size() * 4);
  absl::StatusOr<ImageBatch> back = DecodeTensor(tensor, "images");
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_TRUE(back->SameShape(images));
  EXPECT_EQ(std::memcmp(back->data.data(), images.data.data(), images.data.size() * 4), 0);
}

TEST(TensorCodecTest, Float16IsLittleEndianAndWithinHalfAnUlp) {
  ImageBatch images(1, 3, 2, 2);
  for (size_t i = 0; i < images.data.size(); ++i) images.data[i] = 0.1f * float(i) - 0.3f;
  images.data[0] = 1.f;  // 0x3c00: bytes 00 3c
  v1::Tensor tensor;
  ASSERT_TRUE(EncodeTensor(images, v1::FLOAT16, "residuals", &tensor).ok());
  ASSERT_EQ(tensor.data().size(), images.data.size() * 2);
  EXPECT_EQ(uint8_t(tensor.data()[0]), 0x00);
  EXPECT_EQ(uint8_t(tensor.data()[1]), 0x3c);
  absl::StatusOr<ImageBatch> back = DecodeTensor(tensor, "residuals");
  ASSERT_TRUE(back.ok()) << back.status();
  for (size_t i = 0; i < images.data.size(); ++i) {
    const float x = images.data[i];
    // Half spacing at |x| < 1 is at most 2^-11; rounding errs by at most half of it.
    EXPECT_LE(std::abs(back->data[i] - x), std::ldexp(1.f, -12)) << i;
  }
}

TEST(TensorCodecTest, AbsentTensorIsAnEmptyBatch) {
  absl::StatusOr<ImageBatch> empty = DecodeTensor(v1::Tensor(), "lower_images");
  ASSERT_TRUE(empty.ok());
  EXPECT_EQ(empty->batch, 0);
  EXPECT_TRUE(empty->data.empty());
}

// Found by tests/fuzz/score_request_fuzzer: an empty batch used to encode as shape [0,0,0,0]
// (through a memcpy from a null pointer), which DecodeTensor then refused.
TEST(TensorCodecTest, EmptyBatchEncodesAsTheAbsentTensor) {
  for (v1::DType dtype : {v1::FLOAT32, v1::FLOAT16}) {
    v1::Tensor tensor;
    tensor.add_shape(5);
    ASSERT_TRUE(EncodeTensor(ImageBatch(), dtype, "images", &tensor).ok());
    EXPECT_EQ(tensor.shape_size(), 0);
    EXPECT_EQ(tensor.dtype(), v1::DTYPE_UNSPECIFIED);
    EXPECT_TRUE(tensor.data().empty());
    absl::StatusOr<ImageBatch> back = DecodeTensor(tensor, "images");
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->batch, 0);
  }
}

struct BadTensor {
  std::vector<int64_t> shape;
  v1::DType dtype;
  size_t bytes;
  std::string message;
};

TEST(TensorCodecTest, RejectsMalformedTensorsNamingTheField) {
  const std::vector<BadTensor> cases = {
      {{3, 64, 64}, v1::FLOAT32, 3 * 64 * 64 * 4, "images.shape: expected 4 dimensions"},
      {{1, 3, 0, 64}, v1::FLOAT32, 0, "images.shape[2] = 0"},
      {{1, -3, 64, 64}, v1::FLOAT32, 0, "images.shape[1] = -3"},
      {{1 << 20, 1 << 20, 64, 64}, v1::FLOAT16, 0, "images.shape[1]"},
      {{1, 3, 8, 8},
       v1::DTYPE_UNSPECIFIED,
       3 * 8 * 8 * 4,
       "images.dtype: expected FLOAT32 or FLOAT16"},
      {{1, 3, 8, 8}, v1::DType(7), 3 * 8 * 8 * 4, "images.dtype"},
      {{1, 3, 8, 8},
       v1::FLOAT32,
       3 * 8 * 8 * 2,
       "images.data: shape [1,3,8,8] of FLOAT32 needs 768 bytes, got 384"},
      {{1, 3, 8, 8}, v1::FLOAT16, 3 * 8 * 8 * 4, "images.data"},
  };
  for (const BadTensor& c : cases) {
    v1::Tensor tensor;
    for (int64_t d : c.shape) tensor.add_shape(d);
    tensor.set_dtype(c.dtype);
    tensor.set_data(std::string(c.bytes, '\0'));
    absl::StatusOr<ImageBatch> decoded = DecodeTensor(tensor, "images");
    ASSERT_FALSE(decoded.ok()) << c.message;
    EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(decoded.status().message()), HasSubstr(c.message));
  }
}

TEST(TensorCodecTest, ScoreRequestRoundTrips) {
  for (int stage : {1, 2}) {
    const ScoreRequest request =
        test::MakeRequest(stage, 3, stage == 1 ? 16 : 32, stage == 1 ? 0 : 16, "a cow");
    for (v1::DType dtype : {v1::FLOAT32, v1::FLOAT16}) {
      v1::ScoreRequest message;
      ASSERT_TRUE(EncodeScoreRequest(request, dtype, &message).ok());
      EXPECT_EQ(message.has_lower_images(), stage > 1);
      absl::StatusOr<ScoreRequest> back = DecodeScoreRequest(message);
      ASSERT_TRUE(back.ok()) << back.status();
      EXPECT_EQ(back->stage, request.stage);
      EXPECT_EQ(back->prompt, request.prompt);
      EXPECT_EQ(back->t, request.t);
      EXPECT_EQ(back->s, request.s);
      EXPECT_EQ(back->noise_seeds, request.noise_seeds);
      // The pattern's pixels are multiples of 1/64: exact in float16 too.
      ASSERT_TRUE(back->images.SameShape(request.images));
      EXPECT_EQ(back->images.data, request.images.data);
      ASSERT_TRUE(back->lower_images.SameShape(request.lower_images));
      EXPECT_EQ(back->lower_images.data, request.lower_images.data);
    }
  }
}

TEST(TensorCodecTest, EncodeRejectsInconsistentBatchesAndDtypes) {
  ImageBatch images(1, 3, 4, 4);
  images.data.pop_back();
  v1::Tensor tensor;
  absl::Status st = EncodeTensor(images, v1::FLOAT32, "residuals", &tensor);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(st.message()), HasSubstr("residuals: shape [1,3,4,4] needs 48 floats"));
  st = EncodeTensor(ImageBatch(1, 3, 4, 4), v1::DTYPE_UNSPECIFIED, "residuals", &tensor);
  EXPECT_THAT(std::string(st.message()), HasSubstr("residuals.dtype"));
}

}  // namespace
}  // namespace pb
