// A paintbrush.v1.ScoreRequest from the wire: DecodeScoreRequest, then ValidateScoreRequest
// against a base stage (4x4) and a stage 2 (8x8 over 4x4), then the analytic backends score
// what validation let through. Checks: float16 values survive a round trip, a decoded request
// encodes back to the same tensors, and a valid request scores to [B,3,R,R] finite residuals.
#include <cmath>
#include <cstring>
#include <memory>
#include <vector>

#include "common/tensor_codec.h"
#include "scorer/cascade_stage.h"
#include "scorer/score_request_codec.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

namespace v1 = paintbrush::v1;
using pb::fuzz::Require;

std::vector<std::unique_ptr<pb::CascadeStage>> CreateStages() {
  std::vector<std::unique_ptr<pb::CascadeStage>> stages;
  for (const char* type : {"gaussian", "region"}) {
    for (int stage : {1, 2}) {
      pb::StageConfig config;
      config.type = type;
      config.stage = stage;
      config.resolution = 4 * stage;
      config.lower_resolution = stage == 1 ? 0 : 4;
      config.params["max_batch"] = "8";
      stages.push_back(std::move(pb::CreateStage(config)).value());
    }
  }
  return stages;
}

bool SameBits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
}

void CheckHalves(const v1::Tensor& tensor, const pb::ImageBatch& images) {
  if (tensor.dtype() != v1::FLOAT16) return;
  for (float v : images.data)
    if (!std::isnan(v)) Require(pb::HalfToFloat(pb::FloatToHalf(v)) == v, "a float16 value changed on re-encoding");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::vector<std::unique_ptr<pb::CascadeStage>> stages = CreateStages();
  v1::ScoreRequest message;
  if (!message.ParseFromArray(data, int(size))) return 0;
  const absl::StatusOr<pb::ScoreRequest> request = pb::DecodeScoreRequest(message);
  if (!request.ok()) {
    Require(request.status().code() == absl::StatusCode::kInvalidArgument, "decode failed with another code");
    return 0;
  }
  CheckHalves(message.images(), request->images);
  CheckHalves(message.lower_images(), request->lower_images);

  v1::ScoreRequest again;
  Require(pb::EncodeScoreRequest(*request, v1::FLOAT32, &again).ok(), "a decoded request does not encode");
  const absl::StatusOr<pb::ScoreRequest> round = pb::DecodeScoreRequest(again);
  Require(round.ok(), "a re-encoded request does not decode");
  Require(round->images.SameShape(request->images) && SameBits(round->images.data, request->images.data),
          "images changed in an encode/decode round trip");
  Require(round->lower_images.SameShape(request->lower_images) &&
              SameBits(round->lower_images.data, request->lower_images.data),
          "lower_images changed in an encode/decode round trip");

  for (const auto& stage : stages) {
    const pb::StageInfo& info = stage->info();
    if (!pb::ValidateScoreRequest(info, *request).ok()) continue;
    const absl::StatusOr<pb::ImageBatch> residuals = stage->Score(*request);
    Require(residuals.ok(), "a stage failed on a request that ValidateScoreRequest accepted");
    Require(residuals->batch == request->images.batch && residuals->channels == 3 &&
                residuals->height == info.resolution && residuals->width == info.resolution &&
                residuals->data.size() == size_t(residuals->batch) * residuals->image_size(),
            "residuals are not [B,3,R,R]");
    for (float v : residuals->data) Require(std::isfinite(v), "a residual is not finite");
  }
  return 0;
}
