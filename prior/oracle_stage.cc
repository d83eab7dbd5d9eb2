#include "prior/oracle_stage.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/rng.h"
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
              PaintSpec texture, std::vector<Vec3> phases)
      : info_(std::move(info)),
        task_(std::move(task)),
        cameras_(std::move(cameras)),
        texture_(std::move(texture)),
        phases_(std::move(phases)) {}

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
    const int res = info_.resolution;
    const size_t n = 3 * size_t(res) * res;
    // Only the texture look shows the pattern, so only it is a mixture.
    const std::vector<Vec3> phases = spec.look == Look::kTexture ? phases_ : std::vector<Vec3>{Vec3{0, 0, 0}};
    std::vector<std::vector<float>> truths(phases.size(), std::vector<float>(n));
    std::vector<float> truth(n), x(n), eps(n), z(n);
    std::vector<double> log_w(phases.size());
    ImageBatch out(r.images.batch, 3, res, res);
    for (int b = 0; b < r.images.batch; ++b) {
      for (size_t k = 0; k < phases.size(); ++k) {
        spec.phase = phases[k];
        RETURN_IF_ERROR(RenderTruth(cameras[b], spec, truths[k]));
      }
      const int t = r.t[b];
      NoiseView(info_.schedule, r.images.image(b), t, r.noise_seeds[b], kNoiseT, n, x.data(), eps.data(), z.data());
      const double a = info_.schedule.SqrtAlpha(t), s = info_.schedule.SqrtSigma(t);
      // Posterior over the mixture's components given z_t: N(z_t; a x_k, s^2 I), equal priors.
      for (size_t k = 0; k < phases.size(); ++k) {
        double d2 = 0;
        for (size_t i = 0; i < n; ++i) d2 += (z[i] - a * truths[k][i]) * (z[i] - a * truths[k][i]);
        log_w[k] = -d2 / (2 * s * s);
      }
      const double top = *std::max_element(log_w.begin(), log_w.end());
      double total = 0;
      for (double& w : log_w) total += (w = std::exp(w - top));
      std::fill(truth.begin(), truth.end(), 0.f);
      for (size_t k = 0; k < phases.size(); ++k)
        for (size_t i = 0; i < n; ++i) truth[i] += float(log_w[k] / total) * truths[k][i];
      float* residual = out.image(b);
      for (size_t i = 0; i < n; ++i) residual[i] = float((z[i] - a * truth[i]) / s - eps[i]);
    }
    return out;
  }

 private:
  // The truth of `spec` from `camera`, area-downsampled as the edit renders its lower stages,
  // NCHW in [-1, 1].
  absl::Status RenderTruth(const Camera& camera, const PaintSpec& spec, std::vector<float>& truth) const {
    const OracleTask& task = *task_;
    const int res = info_.resolution, factor = task.render_resolution / res;
    const size_t plane = size_t(res) * res;
    ASSIGN_OR_RETURN(const Image full, RenderPainted(task.mesh, task.mesh_seed, camera, spec, task.render_resolution));
    for (int y = 0; y < res; ++y)
      for (int xx = 0; xx < res; ++xx)
        for (int c = 0; c < 3; ++c) {
          float sum = 0;
          for (int dy = 0; dy < factor; ++dy)
            for (int dx = 0; dx < factor; ++dx) sum += full.at(xx * factor + dx, y * factor + dy, c);
          truth[c * plane + size_t(y) * res + xx] = 2.f * sum / float(factor * factor) - 1.f;
        }
    return absl::OkStatus();
  }

  const StageInfo info_;
  const std::shared_ptr<const OracleTask> task_;
  const std::shared_ptr<const CameraLog> cameras_;
  const PaintSpec texture_;  // the texture look; the other looks change only `look`
  const std::vector<Vec3> phases_;  // the texture look's mixture ({0}: the point mass)
};

}  // namespace

std::unique_ptr<EditRenderer> RecordCameras(std::unique_ptr<EditRenderer> renderer, std::shared_ptr<CameraLog> log) {
  return std::make_unique<CameraRecorder>(std::move(renderer), std::move(log));
}

absl::StatusOr<std::unique_ptr<CascadeStage>> CreateOracleStage(const StageConfig& config,
                                                              std::shared_ptr<const OracleTask> task,
                                                              std::shared_ptr<const CameraLog> cameras) {
  int count = 1;
  for (const auto& [key, value] : config.params) {
    if (key != kOraclePhasesParam)
      return absl::InvalidArgumentError(absl::StrCat("params: the oracle takes only '", kOraclePhasesParam, "' (got '", key, "')"));
    if (!absl::SimpleAtoi(value, &count) || count < 1 || count > 64)
      return absl::InvalidArgumentError(absl::StrCat("params: ", kOraclePhasesParam, " must be an integer in [1, 64] (got '", value, "')"));
  }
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
  std::vector<Vec3> phases{Vec3{0, 0, 0}};
  if (count > 1 && texture.pattern != Pattern::kSolid) {
    phases.clear();
    Rng rng(0x0a11ce);
    for (int k = 0; k < count; ++k)
      phases.push_back(texture.pattern == Pattern::kStriped
                           ? Vec3{float(k) / float(count), 0, 0}
                           : Vec3{float(rng.Uniform()), float(rng.Uniform()), float(rng.Uniform())});
  }
  info.model_id = absl::StrCat("oracle:", task->part, " ", task->style, " seed=", task->mesh_seed,
                               phases.size() > 1 ? absl::StrCat(" phases=", phases.size()) : "");
  return std::make_unique<OracleStage>(std::move(info), std::move(task), std::move(cameras), std::move(texture),
                                       std::move(phases));
}

}  // namespace pb
