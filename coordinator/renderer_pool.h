/** @file renderer_pool.h
 *  @brief The renderer processes a coordinator spreads its edits over, and the EditRenderer
 *  that drives one edit on one of them. An edit is pinned to its renderer (the model lives
 *  there); when that renderer fails, the edit reopens on another one from its checkpoint. */
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "common/status.h"
#include "coordinator/edit_renderer.h"
#include "renderer/renderer_client.h"

namespace pb {

class RendererPool {
 public:
  /// `targets`: "host:port" entries, or dns:///name:port entries that resolve to several
  /// addresses (a headless Service), re-resolved on every pick.
  explicit RendererPool(std::vector<std::string> targets, absl::Duration down_time = absl::Seconds(5));

  /// The address with the fewest edits placed on it by this pool that is not marked down
  /// (ties: the least recently picked); counts the placement. UNAVAILABLE when none is up.
  absl::StatusOr<std::string> Acquire();
  void Release(const std::string& address);
  /// A failed call: skip `address` for down_time.
  void MarkDown(const std::string& address);
  /// Edits placed per address.
  std::map<std::string, int> load() const;

 private:
  std::vector<std::string> Resolve() const;
  const std::vector<std::string> targets_;
  const absl::Duration down_time_;
  mutable std::mutex mutex_;
  std::map<std::string, int> load_;
  std::map<std::string, absl::Time> down_until_, last_pick_;
};

/// One edit on a renderer process. Opens lazily on first use, with the checkpoint given to
/// LoadCheckpoint if that came first (so a resume costs one Open); a later LoadCheckpoint
/// reopens. `failed_on_renderer()` tells whether the last error came from the renderer.
class RemoteEditRenderer final : public EditRenderer {
 public:
  RemoteEditRenderer(std::string address, RemoteEditSpec spec, RendererClientOptions options);
  ~RemoteEditRenderer() override;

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
