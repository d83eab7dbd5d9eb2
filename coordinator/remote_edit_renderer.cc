#include "coordinator/remote_edit_renderer.h"

#include <utility>

#include "common/atomic_file.h"

namespace pb {
namespace {

// Errors that say the renderer (or the way to it) failed, not the edit. Deterministic
// refusals are not among them: INVALID_ARGUMENT, and RESOURCE_EXHAUSTED for an edit over a
// renderer's whole budget (a renderer that is only full answers UNAVAILABLE).
bool RendererFault(const absl::Status& s) {
  return absl::IsUnavailable(s) || absl::IsDeadlineExceeded(s) || absl::IsCancelled(s) || absl::IsAborted(s) ||
         absl::IsUnknown(s) || absl::IsNotFound(s);
}

}  // namespace

RemoteEditRenderer::RemoteEditRenderer(std::string address, RemoteEditSpec spec, RendererClientOptions options)
    : address_(std::move(address)), spec_(std::move(spec)), options_(options) {
  spec_.replace = true;  // a restarted coordinator finds its edits still open there
}

RemoteEditRenderer::~RemoteEditRenderer() = default;

absl::Status RemoteEditRenderer::Note(absl::Status status) {
  if (!status.ok() && RendererFault(status)) failed_ = true;
  return status;
}

absl::Status RemoteEditRenderer::EnsureOpen() {
  if (remote_ != nullptr) return absl::OkStatus();
  auto remote = RemoteRenderer::Connect(address_, spec_, options_);
  if (!remote.ok()) return Note(remote.status());
  remote_ = std::move(remote).value();
  spec_.checkpoint.clear();  // sent once; the renderer holds the state now
  return absl::OkStatus();
}

absl::StatusOr<BranchImages> RemoteEditRenderer::Render(const std::vector<Camera>& cameras) {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->Render(cameras);
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::StatusOr<ApplyStats> RemoteEditRenderer::Apply(const BranchImages& gradients, const ApplyOptions& options) {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->Apply(gradients, options);
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::StatusOr<std::string> RemoteEditRenderer::SaveCheckpoint() {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->SaveCheckpoint();
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::Status RemoteEditRenderer::LoadCheckpoint(const std::string& bytes) {
  remote_.reset();  // the next call reopens the edit from these bytes
  spec_.checkpoint = bytes;
  return EnsureOpen();
}

absl::Status RemoteEditRenderer::Export(const std::string& out_dir, int resolution, const ExportOptions& options) {
  RETURN_IF_ERROR(EnsureOpen());
  RemoteExportOptions o;
  o.resolution = resolution;
  o.files = options;
  auto files = remote_->Export(o);
  if (!files.ok()) return Note(files.status());
  RETURN_IF_ERROR(EnsureWritableDir(out_dir));
  // RemoteRenderer::Export has refused any name that is not a plain file name.
  for (const auto& [name, data] : *files) RETURN_IF_ERROR(WriteFileAtomic(out_dir + "/" + name, data));
  return absl::OkStatus();
}

int RemoteEditRenderer::step() const { return remote_ ? remote_->step() : 0; }

RendererFacts RemoteEditRenderer::facts() const {
  RendererFacts f;
  f.location = address_;
  if (remote_ == nullptr) return f;
  const RemoteEditInfo& info = remote_->info();
  f.mesh_source = info.mesh_source;
  f.vertices = info.vertices;
  f.faces = info.faces;
  f.degenerate_skipped = info.degenerate_skipped;
  f.atlas_charts = info.atlas_charts;
  f.atlas_utilization = info.atlas_utilization;
  f.num_parameters = info.num_parameters;
  return f;
}

void RemoteEditRenderer::Close() {
  if (remote_ != nullptr) (void)remote_->Close();
  remote_.reset();
}

}  // namespace pb
