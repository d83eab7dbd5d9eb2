#include "renderer/renderer_client.h"

#include <grpcpp/grpcpp.h>

#include <utility>

#include "absl/strings/str_cat.h"
#include "paintbrush/v1/renderer.grpc.pb.h"
#include "scorer/tensor_codec.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

absl::Status FromGrpcStatus(const grpc::Status& status, const std::string& target) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(absl::StatusCode(int(status.error_code())),
                      absl::StrCat("renderer ", target, ": ", status.error_message()));
}

void SetVec3(const Vec3& v, google::protobuf::RepeatedField<float>* field) {
  field->Add(v.x);
  field->Add(v.y);
  field->Add(v.z);
}

absl::Status EncodeBranches(const BranchImages& images, const char* what,
                            google::protobuf::RepeatedPtrField<v1::BranchImages>* messages) {
  for (int branch = 0; branch < kNumBranches; ++branch) {
    if (images.images[branch].empty()) continue;
    v1::BranchImages* message = messages->Add();
    message->set_branch(branch);
    for (size_t s = 0; s < images.images[branch].size(); ++s) {
      RETURN_IF_ERROR(EncodeTensor(images.images[branch][s], v1::FLOAT32,
                                   absl::StrCat(what, ".", BranchName(branch), "[", s, "]"),
                                   message->add_stages()));
    }
  }
  return absl::OkStatus();
}

}  // namespace

struct RemoteRenderer::Impl {
  std::string target;
  std::string edit_id;
  RendererClientOptions options;
  std::unique_ptr<v1::Renderer::Stub> stub;
  int step = 0;
  int64_t num_parameters = 0;
  int atlas_charts = 0;

  void SetDeadline(grpc::ClientContext& context, absl::Duration timeout) const {
    context.set_deadline(absl::ToChronoTime(absl::Now() + timeout));
  }
  absl::Status Check(const grpc::Status& status) const { return FromGrpcStatus(status, target); }
};

RemoteRenderer::RemoteRenderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RemoteRenderer::~RemoteRenderer() = default;

absl::StatusOr<std::unique_ptr<RemoteRenderer>> RemoteRenderer::Open(
    const std::string& target, const RemoteEditSpec& spec, const RendererClientOptions& options) {
  if (options.max_message_bytes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_message_bytes: expected > 0, got ", options.max_message_bytes));
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_message_bytes);
  args.SetMaxSendMessageSize(options.max_message_bytes);
  auto impl = std::make_unique<Impl>();
  impl->target = target;
  impl->edit_id = spec.edit_id;
  impl->options = options;
  impl->stub = v1::Renderer::NewStub(
      grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args));

  v1::OpenRequest request;
  request.set_edit_id(spec.edit_id);
  request.set_model_config_json(spec.config_json);
  request.set_mesh(spec.mesh_bytes);
  request.set_mesh_name(spec.mesh_name);
  request.set_checkpoint(spec.checkpoint);
  request.mutable_stage_resolutions()->Assign(spec.stage_resolutions.begin(),
                                              spec.stage_resolutions.end());
  grpc::ClientContext context;
  impl->SetDeadline(context, options.open_timeout);
  v1::OpenResponse response;
  RETURN_IF_ERROR(impl->Check(impl->stub->Open(&context, request, &response)));
  impl->step = response.step();
  impl->num_parameters = response.num_parameters();
  impl->atlas_charts = response.atlas_charts();
  return std::unique_ptr<RemoteRenderer>(new RemoteRenderer(std::move(impl)));
}

absl::StatusOr<BranchImages> RemoteRenderer::Render(const std::vector<Camera>& cameras) {
  v1::RenderRequest request;
  request.set_edit_id(impl_->edit_id);
  request.set_step(impl_->step);
  for (const Camera& camera : cameras) {
    v1::Camera* message = request.add_cameras();
    SetVec3(camera.eye, message->mutable_eye());
    SetVec3(camera.target, message->mutable_target());
    SetVec3(camera.up, message->mutable_up());
    message->set_fov_y_deg(camera.fov_y_deg);
  }
  grpc::ClientContext context;
  impl_->SetDeadline(context, impl_->options.timeout);
  v1::RenderResponse response;
  RETURN_IF_ERROR(impl_->Check(impl_->stub->Render(&context, request, &response)));
  BranchImages images;
  for (const v1::BranchImages& branch : response.branches()) {
    if (branch.branch() < 0 || branch.branch() >= kNumBranches) {
      return absl::InternalError(
          absl::StrCat("renderer ", impl_->target, ": bad response: branch ", branch.branch()));
    }
    for (int s = 0; s < branch.stages_size(); ++s) {
      absl::StatusOr<ImageBatch> stage =
          DecodeTensor(branch.stages(s), absl::StrCat(BranchName(branch.branch()), "[", s, "]"));
      if (!stage.ok()) {
        return absl::InternalError(
            absl::StrCat("renderer ", impl_->target, ": bad response: ", stage.status().message()));
      }
      images.images[branch.branch()].push_back(std::move(*stage));
    }
  }
  return images;
}

absl::StatusOr<ApplyStats> RemoteRenderer::Apply(const BranchImages& gradients,
                                                 const ApplyOptions& options) {
  v1::ApplyRequest request;
  request.set_edit_id(impl_->edit_id);
  request.set_step(impl_->step);
  RETURN_IF_ERROR(EncodeBranches(gradients, "gradients", request.mutable_gradients()));
  request.set_update_localization(options.update_localization);
  request.set_update_texture(options.update_texture);
  request.set_update_background(options.update_background);
  grpc::ClientContext context;
  impl_->SetDeadline(context, impl_->options.timeout);
  v1::ApplyResponse response;
  RETURN_IF_ERROR(impl_->Check(impl_->stub->Apply(&context, request, &response)));
  impl_->step = response.step();
  ApplyStats stats;
  stats.grad_norm = response.grad_norm();
  stats.step = response.step();
  return stats;
}

absl::StatusOr<std::string> RemoteRenderer::SaveCheckpoint() {
  v1::CheckpointRequest request;
  request.set_edit_id(impl_->edit_id);
  grpc::ClientContext context;
  impl_->SetDeadline(context, impl_->options.timeout);
  v1::CheckpointResponse response;
  RETURN_IF_ERROR(impl_->Check(impl_->stub->Checkpoint(&context, request, &response)));
  return std::move(*response.mutable_checkpoint());
}

absl::StatusOr<std::map<std::string, std::string>> RemoteRenderer::Export(
    const RemoteExportOptions& options) {
  v1::ExportRequest request;
  request.set_edit_id(impl_->edit_id);
  request.set_resolution(options.resolution);
  request.set_threshold(options.files.threshold);
  request.set_dilate_texels(options.files.dilate_texels);
  request.set_glb(options.files.write_glb);
  grpc::ClientContext context;
  impl_->SetDeadline(context, impl_->options.export_timeout);
  v1::ExportResponse response;
  RETURN_IF_ERROR(impl_->Check(impl_->stub->Export(&context, request, &response)));
  std::map<std::string, std::string> files;
  for (v1::File& file : *response.mutable_files()) {
    files[file.name()] = std::move(*file.mutable_data());
  }
  return files;
}

absl::Status RemoteRenderer::Close() {
  v1::CloseRequest request;
  request.set_edit_id(impl_->edit_id);
  grpc::ClientContext context;
  impl_->SetDeadline(context, impl_->options.timeout);
  v1::CloseResponse response;
  return impl_->Check(impl_->stub->Close(&context, request, &response));
}

int RemoteRenderer::step() const { return impl_->step; }
int64_t RemoteRenderer::num_parameters() const { return impl_->num_parameters; }
int RemoteRenderer::atlas_charts() const { return impl_->atlas_charts; }

}  // namespace pb
