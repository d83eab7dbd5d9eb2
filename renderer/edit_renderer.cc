#include "renderer/edit_renderer.h"

namespace pb {
namespace {

class LocalRenderer final : public EditRenderer {
 public:
  explicit LocalRenderer(std::unique_ptr<EditModel> model) : model_(std::move(model)) {}

  absl::StatusOr<BranchImages> Render(const std::vector<Camera>& cameras) override { return model_->Render(cameras); }
  absl::StatusOr<ApplyStats> Apply(const BranchImages& gradients, const ApplyOptions& options) override {
    return model_->Apply(gradients, options);
  }
  absl::StatusOr<std::string> SaveCheckpoint() override { return model_->SaveCheckpoint(); }
  absl::Status LoadCheckpoint(const std::string& bytes) override { return model_->LoadCheckpoint(bytes); }
  absl::Status Export(const std::string& out_dir, int resolution, const ExportOptions& options) override {
    ASSIGN_OR_RETURN(const TextureMaps maps, model_->BakeMaps(resolution));
    return ExportTextureMaps(out_dir, maps, model_->mesh(), model_->normalization(), options);
  }
  int step() const override { return model_->step(); }
  RendererFacts facts() const override {
    const Mesh& mesh = model_->mesh();
    RendererFacts f;
    f.mesh_source = mesh.source;
    f.vertices = int64_t(mesh.positions.size());
    f.faces = int64_t(mesh.faces.size());
    f.degenerate_skipped = mesh.degenerate_skipped;
    f.atlas_charts = model_->atlas_stats().charts;
    f.atlas_utilization = model_->atlas_stats().utilization;
    f.num_parameters = model_->num_parameters();
    f.location = "in-process";
    return f;
  }
  EditModel* local_model() override { return model_.get(); }

 private:
  std::unique_ptr<EditModel> model_;
};

}  // namespace

std::unique_ptr<EditRenderer> CreateLocalRenderer(std::unique_ptr<EditModel> model) {
  return std::make_unique<LocalRenderer>(std::move(model));
}

}  // namespace pb
