#include "renderer/renderer_requests.h"

#include <array>

#include "absl/strings/str_cat.h"
#include "scorer/tensor_codec.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

absl::StatusOr<Vec3> DecodeVec3(const google::protobuf::RepeatedField<float>& values,
                                const std::string& field) {
  if (values.size() != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": expected 3 values, got ", values.size()));
  }
  return Vec3{values[0], values[1], values[2]};
}

}  // namespace

absl::StatusOr<std::vector<Camera>> DecodeCameras(
    const google::protobuf::RepeatedPtrField<v1::Camera>& messages) {
  std::vector<Camera> cameras;
  for (int i = 0; i < messages.size(); ++i) {
    const v1::Camera& m = messages[i];
    const std::string name = absl::StrCat("cameras[", i, "]");
    Camera camera;
    ASSIGN_OR_RETURN(camera.eye, DecodeVec3(m.eye(), name + ".eye"));
    ASSIGN_OR_RETURN(camera.target, DecodeVec3(m.target(), name + ".target"));
    ASSIGN_OR_RETURN(camera.up, DecodeVec3(m.up(), name + ".up"));
    if (!(m.fov_y_deg() > 0.f && m.fov_y_deg() < 180.f)) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ".fov_y_deg: expected (0, 180), got ", m.fov_y_deg()));
    }
    camera.fov_y_deg = m.fov_y_deg();
    cameras.push_back(camera);
  }
  return cameras;
}

absl::StatusOr<BranchImages> DecodeGradients(
    const google::protobuf::RepeatedPtrField<v1::BranchImages>& messages) {
  BranchImages gradients;
  std::array<bool, kNumBranches> seen{};
  for (int i = 0; i < messages.size(); ++i) {
    const int branch = messages[i].branch();
    if (branch < 0 || branch >= kNumBranches || seen[branch]) {
      return absl::InvalidArgumentError(absl::StrCat(
          "gradients[", i, "].branch: ", branch, " is ",
          branch < 0 || branch >= kNumBranches ? "not a branch (0..2)" : "given twice"));
    }
    seen[branch] = true;
    for (int s = 0; s < messages[i].stages_size(); ++s) {
      // No shape: that stage sent nothing this step (its weight was 0).
      if (messages[i].stages(s).shape_size() == 0) {
        gradients.images[branch].emplace_back();
        continue;
      }
      ASSIGN_OR_RETURN(
          ImageBatch stage,
          DecodeTensor(messages[i].stages(s), absl::StrCat("gradients[", i, "].stages[", s, "]")));
      gradients.images[branch].push_back(std::move(stage));
    }
  }
  return gradients;
}

}  // namespace pb
