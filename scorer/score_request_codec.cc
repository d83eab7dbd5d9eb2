#include "scorer/score_request_codec.h"

#include "common/tensor_codec.h"

namespace pb {

namespace v1 = paintbrush::v1;

absl::Status EncodeScoreRequest(const ScoreRequest& request, v1::DType image_dtype,
                                v1::ScoreRequest* message) {
  message->set_stage(request.stage);
  RETURN_IF_ERROR(EncodeTensor(request.images, image_dtype, "images", message->mutable_images()));
  if (request.lower_images.batch > 0 || !request.lower_images.data.empty()) {
    RETURN_IF_ERROR(EncodeTensor(request.lower_images, image_dtype, "lower_images",
                                 message->mutable_lower_images()));
  } else {
    message->clear_lower_images();
  }
  message->mutable_t()->Assign(request.t.begin(), request.t.end());
  message->mutable_s()->Assign(request.s.begin(), request.s.end());
  message->set_prompt(request.prompt);
  message->mutable_noise_seeds()->Assign(request.noise_seeds.begin(), request.noise_seeds.end());
  return absl::OkStatus();
}

absl::StatusOr<ScoreRequest> DecodeScoreRequest(const v1::ScoreRequest& message) {
  ScoreRequest request;
  request.stage = message.stage();
  ASSIGN_OR_RETURN(request.images, DecodeTensor(message.images(), "images"));
  ASSIGN_OR_RETURN(request.lower_images, DecodeTensor(message.lower_images(), "lower_images"));
  request.t.assign(message.t().begin(), message.t().end());
  request.s.assign(message.s().begin(), message.s().end());
  request.prompt = message.prompt();
  request.noise_seeds.assign(message.noise_seeds().begin(), message.noise_seeds().end());
  return request;
}

}  // namespace pb
