#include "prior/oracle_stage.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "prior/prior_dataset.h"

namespace pb {

void CameraLog::Set(const std::vector<Camera>& cameras) {
  std::lock_guard<std::mutex> lock(mu_);
  cameras_ = cameras;
}

std::vector<Camera> CameraLog::Get() const {
  std::lock_guard<std::mutex> lock(mu_);
  return cameras_;
}

namespace {

class CameraRecorder : public EditRenderer {
 public:
  CameraRecorder(std::unique_ptr<EditRenderer> inner, std::shared_ptr<CameraLog> log)
      : inner_(std::move(inner)), log_(std::move(log)) {}
  absl::StatusOr<BranchImages> Render(const std::vector<Camera>& cameras) override {
    log_->Set(cameras);
    return inner_->Render(cameras);
  }
  absl::StatusOr<ApplyStats> Apply(const BranchImages& g, const ApplyOptions& o) override { return inner_->Apply(g, o); }
  absl::StatusOr<std::string> SaveCheckpoint() override { return inner_->SaveCheckpoint(); }
  absl::Status LoadCheckpoint(const std::string& bytes) override { return inner_->LoadCheckpoint(bytes); }
  absl::Status Export(const std::string& dir, int res, const ExportOptions& o) override {
    return inner_->Export(dir, res, o);
  }
  int step() const override { return inner_->step(); }
  RendererFacts facts() const override { return inner_->facts(); }
  EditModel* local_model() override { return inner_->local_model(); }

 private:
  std::unique_ptr<EditRenderer> inner_;
  std::shared_ptr<CameraLog> log_;
};

class OracleStage : public CascadeStage {
 public:
  OracleStage(StageInfo info, std::shared_ptr<const OracleTask> task, std::shared_ptr<const CameraLog> cameras,
              PaintSpec texture)
      : info_(std::move(info)), task_(std::move(task)), cameras_(std::move(cameras)), texture_(std::move(texture)) {}

  const StageInfo& info() const override { return info_; }

  absl::StatusOr<ImageBatch> Score(const ScoreRequest& r) override {
    RETURN_IF_ERROR(ValidateScoreRequest(info_, r));
    const OracleTask& task = *task_;
    PaintSpec spec = texture_;
    if (r.prompt == task.prompts.localization) spec.look = Look::kLocalization;
    else if (r.prompt == task.prompts.background) spec.look = Look::kBackground;
    else if (r.prompt != task.prompts.texture)
      return absl::InvalidArgumentError(absl::StrCat("oracle: prompt \"", r.prompt, "\" is none of the task's"));
    const std::vector<Camera> cameras = cameras_->Get();
    if (int(cameras.size()) != r.images.batch)
      return absl::FailedPreconditionError(
          absl::StrCat("oracle: ", r.images.batch, " views but the last render had ", cameras.size(), " cameras"));
    const int res = info_.resolution, factor = task.render_resolution / res;
    const size_t plane = size_t(res) * res, n = 3 * plane;
    std::vector<float> truth(n), x(n), eps(n), z(n);
    ImageBatch out(r.images.batch, 3, res, res);
    for (int b = 0; b < r.images.batch; ++b) {
      ASSIGN_OR_RETURN(const Image full,
                       RenderPainted(task.mesh, task.mesh_seed, cameras[b], spec, task.render_resolution));
      // Area-downsampled as the edit renders its lower stages, to NCHW in [-1, 1].
      for (int y = 0; y < res; ++y)
        for (int xx = 0; xx < res; ++xx)
          for (int c = 0; c < 3; ++c) {
            float sum = 0;
            for (int dy = 0; dy < factor; ++dy)
              for (int dx = 0; dx < factor; ++dx) sum += full.at(xx * factor + dx, y * factor + dy, c);
            truth[c * plane + size_t(y) * res + xx] = 2.f * sum / float(factor * factor) - 1.f;
          }
      const int t = r.t[b];
      NoiseView(info_.schedule, r.images.image(b), t, r.noise_seeds[b], kNoiseT, n, x.data(), eps.data(), z.data());
      const double a = info_.schedule.SqrtAlpha(t), s = info_.schedule.SqrtSigma(t);
      float* residual = out.image(b);
      for (size_t i = 0; i < n; ++i) residual[i] = float((z[i] - a * truth[i]) / s - eps[i]);
    }
    return out;
  }

 private:
  const StageInfo info_;
  const std::shared_ptr<const OracleTask> task_;
  const std::shared_ptr<const CameraLog> cameras_;
  const PaintSpec texture_;  // the texture look; the other looks change only `look`
};

}  // namespace

std::unique_ptr<EditRenderer> RecordCameras(std::unique_ptr<EditRenderer> renderer, std::shared_ptr<CameraLog> log) {
  return std::make_unique<CameraRecorder>(std::move(renderer), std::move(log));
}

absl::StatusOr<std::unique_ptr<CascadeStage>> CreateOracleStage(const StageConfig& config,
                                                              std::shared_ptr<const OracleTask> task,
                                                              std::shared_ptr<const CameraLog> cameras) {
  if (!config.params.empty())
    return absl::InvalidArgumentError(absl::StrCat("params: the oracle takes none (got '", config.params.begin()->first, "')"));
  if (config.resolution < 1 || task->render_resolution % config.resolution != 0)
    return absl::InvalidArgumentError(absl::StrCat("oracle: stage resolution ", config.resolution,
                                                   " does not divide the render resolution ", task->render_resolution));
  PaintSpec texture;
  texture.look = Look::kTexture;
  texture.part = task->part;
  RETURN_IF_ERROR(ParseStyle(task->style, &texture.colour, &texture.pattern));
  RETURN_IF_ERROR(FindPart(task->mesh, task->part).status());
  StageInfo info;
  info.stage = config.stage;
  info.resolution = config.resolution;
  info.lower_resolution = config.lower_resolution;
  ASSIGN_OR_RETURN(info.schedule, MakeSchedule(config.schedule));
  info.model_id = absl::StrCat("oracle:", task->part, " ", task->style, " seed=", task->mesh_seed);
  return std::make_unique<OracleStage>(std::move(info), std::move(task), std::move(cameras), std::move(texture));
}

}  // namespace pb
