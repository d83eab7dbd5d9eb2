// The renderer's request decoding (renderer_requests.h) on fuzz bytes read both as a
// paintbrush.v1.RenderRequest (DecodeCameras) and as an ApplyRequest (DecodeGradients).
// Checks: errors are InvalidArgument; what decodes matches the message (one camera per camera,
// every field of view in (0, 180); every stage of every sent branch, in its shape).
#include "renderer/internal/renderer_requests.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

namespace v1 = paintbrush::v1;
using pb::fuzz::Require;

void FuzzRender(const uint8_t* data, size_t size) {
  v1::RenderRequest request;
  if (!request.ParseFromArray(data, int(size))) return;
  const absl::StatusOr<std::vector<pb::Camera>> cameras = pb::DecodeCameras(request.cameras());
  if (!cameras.ok()) {
    Require(cameras.status().code() == absl::StatusCode::kInvalidArgument, "DecodeCameras: not InvalidArgument");
    return;
  }
  Require(int(cameras->size()) == request.cameras_size(), "DecodeCameras dropped or added a camera");
  for (const pb::Camera& camera : *cameras)
    Require(camera.fov_y_deg > 0 && camera.fov_y_deg < 180, "DecodeCameras let a field of view through");
}

void FuzzApply(const uint8_t* data, size_t size) {
  v1::ApplyRequest request;
  if (!request.ParseFromArray(data, int(size))) return;
  const absl::StatusOr<pb::BranchImages> gradients = pb::DecodeGradients(request.gradients());
  if (!gradients.ok()) {
    Require(gradients.status().code() == absl::StatusCode::kInvalidArgument, "DecodeGradients: not InvalidArgument");
    return;
  }
  for (const v1::BranchImages& branch : request.gradients()) {
    const std::vector<pb::ImageBatch>& stages = gradients->images[branch.branch()];
    Require(int(stages.size()) == branch.stages_size(), "DecodeGradients dropped or added a stage");
    for (int s = 0; s < branch.stages_size(); ++s) {
      const pb::ImageBatch& image = stages[s];
      if (branch.stages(s).shape_size() == 0) {
        Require(image.data.empty(), "a stage without a shape decoded to data");
        continue;
      }
      Require(image.batch == branch.stages(s).shape(0) && image.channels == branch.stages(s).shape(1) &&
                  image.height == branch.stages(s).shape(2) && image.width == branch.stages(s).shape(3) &&
                  image.data.size() == size_t(image.batch) * image.image_size(),
              "a decoded stage does not have its message's shape");
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FuzzRender(data, size);
  FuzzApply(data, size);
  return 0;
}
