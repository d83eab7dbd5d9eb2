/** @file pooled_renderer.h
 *  @brief One edit on a renderer picked from the pool: the RemoteRenderer, opened on first use,
 *  plus the failover bookkeeping (was a failure the renderer's, so that the edit moves on). */
#pragma once

#include <memory>
#include <string>

#include "common/status.h"
#include "renderer/edit_renderer.h"
#include "renderer/remote_renderer.h"

namespace pb {

/// One edit on a renderer process. Opens lazily on first use, with the checkpoint given to
/// LoadCheckpoint if that came first (so a resume costs one Open); a later LoadCheckpoint
/// reopens. `failed_on_renderer()` tells whether the last error came from the renderer.
class PooledRenderer final : public EditRenderer {
 public:
  PooledRenderer(std::string address, RemoteEditSpec spec, RendererClientOptions options);
  ~PooledRenderer() override;

  absl::StatusOr<BranchImages> Render(const std::vector<Camera>& cameras) override;
  absl::StatusOr<ApplyStats> Apply(const BranchImages& gradients, const ApplyOptions& options) override;
  absl::StatusOr<std::string> SaveCheckpoint() override;
  absl::Status LoadCheckpoint(const std::string& bytes) override;
  absl::Status Export(const std::string& out_dir, int resolution, const ExportOptions& options) override;
  int step() const override;
  RendererFacts facts() const override;

  /// Frees the edit on the renderer (best effort).
  void Close();
  const std::string& address() const { return address_; }
  bool failed_on_renderer() const { return failed_; }

 private:
  absl::Status EnsureOpen();
  absl::Status Note(absl::Status status);

  const std::string address_;
  RemoteEditSpec spec_;
  const RendererClientOptions options_;
  std::unique_ptr<RemoteRenderer> remote_;
  bool failed_ = false;
};

}  // namespace pb
