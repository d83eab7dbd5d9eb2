#include "coordinator/pooled_renderer.h"

#include <utility>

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

PooledRenderer::PooledRenderer(std::string address, RemoteEditSpec spec, RendererClientOptions options)
    : address_(std::move(address)), spec_(std::move(spec)), options_(options) {
  spec_.replace = true;  // a restarted coordinator finds its edits still open there
}

PooledRenderer::~PooledRenderer() = default;

absl::Status PooledRenderer::Note(absl::Status status) {
  if (!status.ok() && RendererFault(status)) failed_ = true;
  return status;
}

absl::Status PooledRenderer::EnsureOpen() {
  if (remote_ != nullptr) return absl::OkStatus();
  auto remote = RemoteRenderer::Connect(address_, spec_, options_);
  if (!remote.ok()) return Note(remote.status());
  remote_ = std::move(remote).value();
  spec_ = RemoteEditSpec();  // the RemoteRenderer keeps what it needs to open the edit again
  return absl::OkStatus();
}

absl::StatusOr<BranchImages> PooledRenderer::Render(const std::vector<Camera>& cameras) {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->Render(cameras);
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::StatusOr<ApplyStats> PooledRenderer::Apply(const BranchImages& gradients, const ApplyOptions& options) {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->Apply(gradients, options);
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::StatusOr<std::string> PooledRenderer::SaveCheckpoint() {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->SaveCheckpoint();
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::Status PooledRenderer::LoadCheckpoint(const std::string& bytes) {
  if (remote_ != nullptr) return Note(remote_->LoadCheckpoint(bytes));
  spec_.checkpoint = bytes;  // opened with these bytes: a resume costs one Open
  return EnsureOpen();
}

absl::Status PooledRenderer::Export(const std::string& out_dir, int resolution, const ExportOptions& options) {
  RETURN_IF_ERROR(EnsureOpen());
  RemoteExportOptions o;
  o.resolution = resolution;
  o.files = options;
  auto files = remote_->Export(o);
  if (!files.ok()) return Note(files.status());
  return WriteExportedFiles(out_dir, *files);  // a local failure, not the renderer's
}

int PooledRenderer::step() const { return remote_ ? remote_->step() : 0; }

RendererFacts PooledRenderer::facts() const {
  if (remote_ != nullptr) return remote_->facts();
  RendererFacts f;
  f.location = address_;
  return f;
}

void PooledRenderer::Close() {
  if (remote_ != nullptr) (void)remote_->Close();
  remote_.reset();
}

}  // namespace pb
