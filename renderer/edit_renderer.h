/** @file edit_renderer.h
 *  @brief What the edit loop needs of an edit's model: render branches, apply image gradients,
 *  checkpoint, export; the renderer side's CascadeStage. In process (CreateLocalRenderer over an
 *  EditModel) or one edit on a renderer service (RemoteRenderer::Connect). */
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "renderer/camera.h"
#include "renderer/edit_model.h"
#include "renderer/texture_export.h"

namespace pb {

/// Facts about the edit's mesh and model, for edit.json.
struct RendererFacts {
  std::string mesh_source;
  int64_t vertices = 0, faces = 0, degenerate_skipped = 0;
  int atlas_charts = 0;
  double atlas_utilization = 0;
  int64_t num_parameters = 0;
  std::string location;  // "in-process" or the renderer's address
};

class EditRenderer {
 public:
  virtual ~EditRenderer() = default;
  virtual absl::StatusOr<BranchImages> Render(const std::vector<Camera>& cameras) = 0;
  virtual absl::StatusOr<ApplyStats> Apply(const BranchImages& gradients, const ApplyOptions& options) = 0;
  virtual absl::StatusOr<std::string> SaveCheckpoint() = 0;
  /// Replaces fields, optimizer state and step with a checkpoint's.
  virtual absl::Status LoadCheckpoint(const std::string& bytes) = 0;
  /// Bakes the maps at `resolution` and writes the output files into `out_dir`, each atomically.
  virtual absl::Status Export(const std::string& out_dir, int resolution, const ExportOptions& options) = 0;
  virtual int step() const = 0;
  virtual RendererFacts facts() const = 0;
  /// The in-process model, or nullptr on a renderer service.
  virtual EditModel* local_model() { return nullptr; }
};

/// Wraps an in-process model.
std::unique_ptr<EditRenderer> CreateLocalRenderer(std::unique_ptr<EditModel> model);

}  // namespace pb
