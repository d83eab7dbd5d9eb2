#include "renderer/remote_renderer.h"

#include <grpcpp/grpcpp.h>

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"
#include "common/atomic_file.h"
#include "common/tensor_codec.h"
#include "paintbrush/v1/renderer.grpc.pb.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

// "renderer HOST:PORT: Render of edit "a": ...", whether the message came from the server
// (which puts `edit "a": ` in front, dropped here as said once) or from the channel
// ("failed to connect", "Deadline Exceeded").
absl::Status CallError(absl::StatusCode code, const std::string& target, const char* call,
                       const std::string& edit_id, absl::string_view message) {
  absl::ConsumePrefix(&message, absl::StrCat("edit \"", edit_id, "\": "));
  return absl::Status(
      code, absl::StrCat("renderer ", target, ": ", call, " of edit \"", edit_id, "\": ", message));
}

// A file name from Export is joined to the caller's output folder: a plain name only.
bool IsPlainFileName(const std::string& name) {
  return !name.empty() && name != "." && name != ".." &&
         name.find_first_of("/\\") == std::string::npos && name.find('\0') == std::string::npos;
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
      if (images.images[branch][s].batch == 0) {  // nothing from this stage: an empty Tensor
        message->add_stages();
        continue;
      }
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
  RemoteEditSpec spec;  // what LoadCheckpoint opens again (without a checkpoint)
  RendererClientOptions options;
  std::unique_ptr<v1::Renderer::Stub> stub;
  RemoteEditInfo info;

  void SetDeadline(grpc::ClientContext& context, absl::Duration timeout) const {
    context.set_deadline(absl::ToChronoTime(absl::Now() + timeout));
  }
  absl::Status Check(const grpc::Status& status, const char* call) const {
    if (status.ok()) return absl::OkStatus();
    return CallError(absl::StatusCode(int(status.error_code())), target, call, edit_id,
                     status.error_message());
  }
  // A response this client cannot use: the server broke the contract.
  absl::Status BadResponse(const char* call, absl::string_view what) const {
    return CallError(absl::StatusCode::kInternal, target, call, edit_id,
                     absl::StrCat("bad response: ", what));
  }
  // A request this client could not build (e.g. a gradient that does not encode).
  absl::Status BadRequest(const char* call, const absl::Status& status) const {
    return CallError(status.code(), target, call, edit_id, status.message());
  }
};

RemoteRenderer::RemoteRenderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RemoteRenderer::~RemoteRenderer() = default;

absl::StatusOr<std::unique_ptr<RemoteRenderer>> RemoteRenderer::Connect(
    const std::string& target, const RemoteEditSpec& spec, const RendererClientOptions& options) {
  if (options.max_message_bytes < 1) {
    return CallError(
        absl::StatusCode::kInvalidArgument, target, "Open", spec.edit_id,
        absl::StrCat("max_message_bytes: expected > 0, got ", options.max_message_bytes));
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_message_bytes);
  args.SetMaxSendMessageSize(options.max_message_bytes);
  absl::StatusOr<std::shared_ptr<grpc::Channel>> channel =
      MakeChannel(target, options.tls, std::move(args));
  if (!channel.ok()) {
    return CallError(channel.status().code(), target, "Open", spec.edit_id,
                     channel.status().message());
  }
  auto impl = std::make_unique<Impl>();
  impl->target = target;
  impl->edit_id = spec.edit_id;
  impl->spec = spec;
  impl->spec.checkpoint.clear();
  impl->options = options;
  impl->stub = v1::Renderer::NewStub(*std::move(channel));

  v1::OpenRequest request;
  request.set_edit_id(spec.edit_id);
  request.set_model_config_json(spec.config_json);
  request.set_mesh(spec.mesh_bytes);
  request.set_mesh_name(spec.mesh_name);
  request.set_checkpoint(spec.checkpoint);
  request.mutable_stage_resolutions()->Assign(spec.stage_resolutions.begin(),
                                              spec.stage_resolutions.end());
  request.set_replace(spec.replace);
  grpc::ClientContext context;
  impl->SetDeadline(context, options.open_timeout);
  v1::OpenResponse response;
  RETURN_IF_ERROR(impl->Check(impl->stub->Open(&context, request, &response), "Open"));
  RemoteEditInfo& info = impl->info;
  info.num_parameters = response.num_parameters();
  info.atlas_charts = response.atlas_charts();
  info.atlas_utilization = response.atlas_utilization();
  info.mesh_source = response.mesh_source();
  info.vertices = response.vertices();
  info.faces = response.faces();
  info.degenerate_skipped = response.degenerate_skipped();
  info.step = response.step();
  return std::unique_ptr<RemoteRenderer>(new RemoteRenderer(std::move(impl)));
}

absl::StatusOr<BranchImages> RemoteRenderer::Render(const std::vector<Camera>& cameras) {
  v1::RenderRequest request;
  request.set_edit_id(impl_->edit_id);
  request.set_step(impl_->info.step);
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
  RETURN_IF_ERROR(impl_->Check(impl_->stub->Render(&context, request, &response), "Render"));
  BranchImages images;
  for (const v1::BranchImages& branch : response.branches()) {
    if (branch.branch() < 0 || branch.branch() >= kNumBranches ||
        !images.images[branch.branch()].empty()) {
      return impl_->BadResponse("Render", absl::StrCat("branch ", branch.branch(),
                                                       " is not a branch (0..2) or given twice"));
    }
    for (int s = 0; s < branch.stages_size(); ++s) {
      absl::StatusOr<ImageBatch> stage =
          DecodeTensor(branch.stages(s), absl::StrCat(BranchName(branch.branch()), "[", s, "]"));
      if (!stage.ok()) return impl_->BadResponse("Render", stage.status().message());
      images.images[branch.branch()].push_back(std::move(*stage));
    }
  }
  return images;
}

absl::StatusOr<ApplyStats> RemoteRenderer::Apply(const BranchImages& gradients,
                                                 const ApplyOptions& options) {
  v1::ApplyRequest request;
  request.set_edit_id(impl_->edit_id);
  request.set_step(impl_->info.step);
  if (absl::Status encoded = EncodeBranches(gradients, "gradients", request.mutable_gradients());
      !encoded.ok()) {
    return impl_->BadRequest("Apply", encoded);
  }
  request.set_update_localization(options.update_localization);
  request.set_update_texture(options.update_texture);
  request.set_update_background(options.update_background);
  grpc::ClientContext context;
  impl_->SetDeadline(context, impl_->options.timeout);
  v1::ApplyResponse response;
  RETURN_IF_ERROR(impl_->Check(impl_->stub->Apply(&context, request, &response), "Apply"));
  impl_->info.step = response.step();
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
  RETURN_IF_ERROR(
      impl_->Check(impl_->stub->Checkpoint(&context, request, &response), "Checkpoint"));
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
  RETURN_IF_ERROR(impl_->Check(impl_->stub->Export(&context, request, &response), "Export"));
  std::map<std::string, std::string> files;
  for (v1::File& file : *response.mutable_files()) {
    if (!IsPlainFileName(file.name()) || files.count(file.name())) {
      return impl_->BadResponse(
          "Export", absl::StrCat("file name \"", file.name(), "\" is not a plain name or repeats"));
    }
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
  return impl_->Check(impl_->stub->Close(&context, request, &response), "Close");
}

absl::Status RemoteRenderer::LoadCheckpoint(const std::string& bytes) {
  RemoteEditSpec spec = impl_->spec;
  spec.checkpoint = bytes;
  spec.replace = true;
  ASSIGN_OR_RETURN(std::unique_ptr<RemoteRenderer> reopened, Connect(impl_->target, spec, impl_->options));
  impl_ = std::move(reopened->impl_);
  return absl::OkStatus();
}

absl::Status RemoteRenderer::Export(const std::string& out_dir, int resolution,
                                    const ExportOptions& options) {
  RemoteExportOptions o;
  o.resolution = resolution;
  o.files = options;
  ASSIGN_OR_RETURN(const auto files, Export(o));
  return WriteExportedFiles(out_dir, files);
}

RendererFacts RemoteRenderer::facts() const {
  const RemoteEditInfo& i = impl_->info;  // what Open answered, in RendererFacts' order
  return RendererFacts{i.mesh_source,  i.vertices,          i.faces,          i.degenerate_skipped,
                       i.atlas_charts, i.atlas_utilization, i.num_parameters, impl_->target};
}

absl::Status WriteExportedFiles(const std::string& out_dir,
                                const std::map<std::string, std::string>& files) {
  RETURN_IF_ERROR(EnsureWritableDir(out_dir));
  // RemoteRenderer::Export has refused any name that is not a plain file name.
  for (const auto& [name, data] : files) RETURN_IF_ERROR(WriteFileAtomic(out_dir + "/" + name, data));
  return absl::OkStatus();
}

const RemoteEditInfo& RemoteRenderer::info() const { return impl_->info; }
int RemoteRenderer::step() const { return impl_->info.step; }
int64_t RemoteRenderer::num_parameters() const { return impl_->info.num_parameters; }
int RemoteRenderer::atlas_charts() const { return impl_->info.atlas_charts; }

}  // namespace pb
