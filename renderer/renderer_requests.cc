#include "renderer/internal/renderer_requests.h"

#include <array>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/tensor_codec.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

absl::StatusOr<Vec3> DecodeVec3(const google::protobuf::RepeatedField<float>& values,
                                const std::string& field) {
  if (values.size() != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": expected 3 values, got ", values.size()));
  }
  for (int i = 0; i < 3; ++i)
    if (!std::isfinite(values[i]) || std::abs(values[i]) > 1e6f)
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "]: expected a finite value within +-1e6, got ", values[i]));
  return Vec3{values[0], values[1], values[2]};
}

}  // namespace

absl::StatusOr<std::vector<Camera>> DecodeCameras(
    const google::protobuf::RepeatedPtrField<v1::Camera>& messages) {
  // As many as an edit may have views (views is at most 64); each a camera that looks somewhere.
  constexpr int kMaxCameras = 64;
  if (messages.empty() || messages.size() > kMaxCameras)
    return absl::InvalidArgumentError(
        absl::StrCat("cameras: expected 1 to ", kMaxCameras, ", got ", messages.size()));
  std::vector<Camera> cameras;
  for (int i = 0; i < messages.size(); ++i) {
    const v1::Camera& m = messages[i];
    const std::string name = absl::StrCat("cameras[", i, "]");
    Camera camera;
    ASSIGN_OR_RETURN(camera.eye, DecodeVec3(m.eye(), name + ".eye"));
    ASSIGN_OR_RETURN(camera.target, DecodeVec3(m.target(), name + ".target"));
    ASSIGN_OR_RETURN(camera.up, DecodeVec3(m.up(), name + ".up"));
    const Vec3 view = camera.target - camera.eye;
    if (!(Length(view) > 1e-6f))
      return absl::InvalidArgumentError(absl::StrCat(name, ": eye and target coincide"));
    if (!(Length(Cross(view, camera.up)) > 1e-6f * Length(view) * Length(camera.up)))
      return absl::InvalidArgumentError(absl::StrCat(name, ".up: zero or along the view direction"));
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
      const std::string name = absl::StrCat("gradients[", i, "].stages[", s, "]");
      ASSIGN_OR_RETURN(ImageBatch stage, DecodeTensor(messages[i].stages(s), name));
      // A NaN would spread into every parameter through Adam; refuse it before the step.
      for (size_t k = 0; k < stage.data.size(); ++k)
        if (!std::isfinite(stage.data[k]))
          return absl::InvalidArgumentError(absl::StrCat(name, ": value ", k, " is ", stage.data[k]));
      gradients.images[branch].push_back(std::move(stage));
    }
  }
  return gradients;
}

}  // namespace pb
