#include "coordinator/edit_loop.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <thread>
#include <nlohmann/json.hpp>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/atomic_file.h"
#include "common/exception_guard.h"
#include "common/image_io.h"
#include "common/progress.h"
#include "common/rng.h"
#include "coordinator/internal/checkpoint_state.h"
#include "renderer/preview.h"
#include "scorer/scorer_client.h"

namespace pb {
namespace {

using Json = nlohmann::ordered_json;
using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

constexpr int kSnapshotViews = 3;
constexpr int kSnapshotTile = 128;
constexpr float kSnapshotRadius = 1.1f;  // closer than training views: the object fills the tile
constexpr uint64_t kCameraStream = 0xCA3E7A;

double Since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// One view of an NCHW batch as an HWC image, box-filtered down to at most `max_size`.
Image ViewImage(const ImageBatch& batch, int view, int max_size) {
  const int factor = std::max(1, (batch.height + max_size - 1) / max_size);
  const int h = batch.height / factor, w = batch.width / factor;
  Image img(w, h, 3);
  const float* src = batch.image(view);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        float sum = 0;
        for (int dy = 0; dy < factor; ++dy)
          for (int dx = 0; dx < factor; ++dx)
            sum += src[(size_t(c) * batch.height + y * factor + dy) * batch.width + x * factor + dx];
        // Quantized as a PNG would be, so a resumed run rebuilds progress.png bit for bit.
        img.at(x, y, c) = std::round(std::clamp(sum / (factor * factor), 0.f, 1.f) * 255.f) / 255.f;
      }
  return img;
}

// Which branches are scored and which fields step, per the composition ablation and phase.
struct Phase {
  std::array<bool, kNumBranches> scored{true, true, true};
  ApplyOptions apply;
};

}  // namespace

struct EditLoop::State {
  EditConfig config;
  BranchPrompts prompts;
  std::vector<std::unique_ptr<CascadeStage>> stages;
  std::unique_ptr<EditRenderer> model;
  int step = 0;
  EditTimings timings;
  StepReport last;
  std::vector<Image> snapshot_rows;

  int SnapshotInterval() const { return config.snapshots > 0 ? std::max(1, config.steps / config.snapshots) : 0; }

  Phase PhaseAt(int k) const {
    Phase p;
    p.scored[kBackgroundBranch] = config.model.background_branch;
    if (config.composition == Composition::kInSeries) {
      if (k < config.steps / 2) {  // localization first ...
        p.scored[kTextureBranch] = false;
        p.apply.update_texture = false;
      } else {  // ... then the texture inside the frozen localization
        p.scored[kLocalizationBranch] = p.scored[kBackgroundBranch] = false;
        p.apply.update_localization = p.apply.update_background = false;
      }
    }
    return p;
  }

  bool StageActive(int i) const {
    switch (config.stages) {
      case StageSelection::kStage1Only:
        return i == 0;
      case StageSelection::kStage2Only:
        return i == 1;
      case StageSelection::kCascade:
      default:
        return true;
    }
  }

  const std::string& Prompt(int branch) const {
    return branch == kLocalizationBranch ? prompts.localization
                                         : branch == kTextureBranch ? prompts.texture : prompts.background;
  }

  absl::Status Snapshot() {
    const auto t0 = Clock::now();
    const std::vector<Camera> cams = TurntableCameras(kSnapshotViews, 30.f, kSnapshotRadius, config.cameras.target);
    ASSIGN_OR_RETURN(const BranchImages imgs, model->Render(cams));
    std::vector<Image> tiles;
    for (int br = 0; br < kNumBranches; ++br)
      for (int v = 0; v < kSnapshotViews; ++v)
        tiles.push_back(imgs.images[br].empty() ? Image(kSnapshotTile, kSnapshotTile, 3, 1.f)
                                                : ViewImage(imgs.images[br].back(), v, kSnapshotTile));
    snapshot_rows.push_back(ContactSheet(tiles, int(tiles.size())));
    timings.snapshot += Since(t0);
    return absl::OkStatus();
  }

  CheckpointState ToCheckpointState() const {
    CheckpointState st;
    st.step = step;
    st.losses = last.losses;
    st.grad_norm = last.grad_norm;
    st.render_seconds = timings.render;
    st.stage_seconds = timings.stage;
    st.apply_seconds = timings.apply;
    st.checkpoint_seconds = timings.checkpoint;
    st.snapshot_seconds = timings.snapshot;
    st.snapshot_rows = int(snapshot_rows.size());
    return st;
  }

  absl::Status WriteCheckpoint(const std::string& out_dir) {
    const auto t0 = Clock::now();
    const fs::path dir = fs::path(out_dir) / "checkpoint";
    RETURN_IF_ERROR(EnsureWritableDir(dir.string()));
    ASSIGN_OR_RETURN(const std::string bytes, model->SaveCheckpoint());
    const std::string model_name = absl::StrCat("model-", step, ".pt");
    RETURN_IF_ERROR(WriteFileAtomic((dir / model_name).string(), bytes));
    for (size_t r = 0; r < snapshot_rows.size(); ++r) {
      const fs::path row = dir / absl::StrCat("snapshot-", r, ".png");
      if (!fs::exists(row)) RETURN_IF_ERROR(WritePng(row.string(), snapshot_rows[r]));
    }
    // state.json is the commit point: it names the model file, written completely before it.
    CheckpointState state = ToCheckpointState();
    state.model_file = model_name;
    state.config_json = EditConfigToJson(config);
    RETURN_IF_ERROR(WriteFileAtomic((dir / "state.json").string(), CheckpointStateToJson(state)));
    for (const auto& entry : fs::directory_iterator(dir)) {
      const std::string name = entry.path().filename().string();
      if (name.rfind("model-", 0) == 0 && name != model_name) fs::remove(entry.path());
    }
    timings.checkpoint += Since(t0);
    return absl::OkStatus();
  }
};

EditLoop::EditLoop(std::unique_ptr<State> state) : s_(std::move(state)) {}
EditLoop::~EditLoop() = default;
int EditLoop::step() const { return s_->step; }
const EditTimings& EditLoop::timings() const { return s_->timings; }
EditRenderer& EditLoop::renderer() { return *s_->model; }
EditModel* EditLoop::local_model() { return s_->model->local_model(); }

absl::StatusOr<std::vector<std::unique_ptr<CascadeStage>>> CreateLocalStages(const EditConfig& config,
                                                                         const ClientOptions& remote_options) {
  std::vector<std::unique_ptr<CascadeStage>> stages;
  for (size_t i = 0; i < config.stage_resolutions.size(); ++i) {
    StageConfig sc;
    sc.type = config.stage_types.empty() ? config.scorer : config.stage_types[i];
    sc.stage = int(i) + 1;
    sc.resolution = config.stage_resolutions[i];
    sc.lower_resolution = i > 0 ? config.stage_resolutions[i - 1] : 0;
    sc.schedule = config.schedule;
    if (sc.type == "grpc") {
      auto remote = ConnectScorer(ScorerTarget(config.stage_addresses[i]), remote_options);
      if (!remote.ok())
        return absl::Status(remote.status().code(),
                            absl::StrCat("guidance stage ", i + 1, " (grpc): ", remote.status().message()));
      if ((*remote)->info().stage != sc.stage)
        return absl::InvalidArgumentError(absl::StrCat("guidance stage ", i + 1, ": ", config.stage_addresses[i],
                                                       " serves stage ", (*remote)->info().stage));
      stages.push_back(std::move(remote).value());
      continue;
    }
    if (!config.stage_params.empty()) sc.params = config.stage_params[i];
    // Classifier-free guidance belongs to learned backends; the analytic mocks have none.
    if ((sc.type == "torchscript" || sc.type == "tiny") && !sc.params.count("guidance_scale"))
      sc.params["guidance_scale"] = absl::StrCat(config.guidance_scale);
    // The edit's thread count bounds its learned stages too (they run in threads of their own).
    if ((sc.type == "torchscript" || sc.type == "tiny") && config.model.threads > 0 && !sc.params.count("num_threads"))
      sc.params["num_threads"] = absl::StrCat(config.model.threads);
    auto stage = CreateStage(sc);
    if (!stage.ok())
      return absl::Status(stage.status().code(),
                          absl::StrCat("guidance stage ", i + 1, " (", sc.type, "): ", stage.status().message()));
    stages.push_back(std::move(stage).value());
  }
  return stages;
}

absl::Status CheckStageReadsPrompts(int stage, const StageInfo& info, const BranchPrompts& prompts) {
  const absl::Status st = CheckPromptWords(info, {prompts.texture, prompts.localization, prompts.background});
  if (st.ok()) return st;
  return absl::InvalidArgumentError(absl::StrCat("prompt: guidance stage ", stage, ": ", st.message()));
}

namespace {

// The edit's prompts, once every stage can read them.
absl::StatusOr<BranchPrompts> PromptsTheStagesRead(const EditConfig& config,
                                                   const std::vector<std::unique_ptr<CascadeStage>>& stages) {
  ASSIGN_OR_RETURN(BranchPrompts prompts, BuildPrompts(config.prompt));
  for (size_t i = 0; i < stages.size(); ++i) RETURN_IF_ERROR(CheckStageReadsPrompts(int(i) + 1, stages[i]->info(), prompts));
  return prompts;
}

// The resolution of each stage, as its scorer reports it, once they agree with the config.
absl::StatusOr<std::vector<int>> StageResolutions(const EditConfig& config,
                                                  const std::vector<std::unique_ptr<CascadeStage>>& stages) {
  RETURN_IF_ERROR(ValidateEditConfig(config));
  if (stages.size() != config.stage_resolutions.size())
    return absl::InvalidArgumentError(
        absl::StrCat(stages.size(), " scorer stages for ", config.stage_resolutions.size(), " cascade stages"));
  std::vector<int> resolutions;
  for (size_t i = 0; i < stages.size(); ++i) {
    const StageInfo& info = stages[i]->info();
    if (info.stage != int(i) + 1)
      return absl::InvalidArgumentError(absl::StrCat("scorer for stage ", i + 1, " reports stage ", info.stage));
    resolutions.push_back(info.resolution);
  }
  return resolutions;
}

}  // namespace

absl::StatusOr<std::unique_ptr<EditLoop>> EditLoop::Create(const EditConfig& config,
                                                           std::vector<std::unique_ptr<CascadeStage>> stages) {
  ASSIGN_OR_RETURN(std::vector<int> resolutions, StageResolutions(config, stages));
  RETURN_IF_ERROR(PromptsTheStagesRead(config, stages).status());  // before the mesh and the fields are built
  const ModelConfig mc = ModelConfigFor(config, std::move(resolutions));
  ASSIGN_OR_RETURN(Mesh mesh, LoadMesh(config.mesh, config.mesh_limits));
  for (const std::string& w : mesh.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  ASSIGN_OR_RETURN(std::unique_ptr<EditModel> model, EditModel::Create(std::move(mesh), mc));
  return Create(config, std::move(stages), CreateLocalRenderer(std::move(model)));
}

absl::StatusOr<std::unique_ptr<EditLoop>> EditLoop::Create(const EditConfig& config,
                                                           std::vector<std::unique_ptr<CascadeStage>> stages,
                                                           std::unique_ptr<EditRenderer> renderer) {
  RETURN_IF_ERROR(StageResolutions(config, stages).status());
  if (renderer == nullptr) return absl::InvalidArgumentError("EditLoop: no renderer");
  auto s = std::make_unique<State>();
  s->config = config;
  ASSIGN_OR_RETURN(s->prompts, PromptsTheStagesRead(config, stages));
  s->model = std::move(renderer);
  s->stages = std::move(stages);
  s->timings.stage.assign(s->stages.size(), 0);
  s->last.losses.assign(s->stages.size(), {0, 0, 0});
  return std::unique_ptr<EditLoop>(new EditLoop(std::move(s)));
}

absl::StatusOr<EditConfig> EditLoop::ReadCheckpointConfig(const std::string& dir) {
  const std::string path = (fs::path(dir) / "checkpoint" / "state.json").string();
  ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  ASSIGN_OR_RETURN(const CheckpointState state, ParseCheckpointState(text, path));
  EditConfig config;
  if (absl::Status st = MergeEditConfig(state.config_json, path + ": config", config); !st.ok())
    return absl::DataLossError(st.message());
  return config;
}

absl::Status EditLoop::Resume(const std::string& dir) {
  State& s = *s_;
  const fs::path cdir = fs::path(dir) / "checkpoint";
  const std::string path = (cdir / "state.json").string();
  ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  // Everything is checked and read before anything changes, so a refused checkpoint leaves the
  // loop as it was.
  ASSIGN_OR_RETURN(const CheckpointState state, ParseCheckpointState(text, path));
  RETURN_IF_ERROR(CheckCheckpointFitsEdit(state, int(s.stages.size()), s.config.steps, path));
  const std::string model_path = (cdir / state.model_file).string();
  ASSIGN_OR_RETURN(const std::string bytes, ReadFile(model_path));
  std::vector<Image> rows;
  for (int r = 0; r < state.snapshot_rows; ++r) {
    const std::string row = (cdir / absl::StrCat("snapshot-", r, ".png")).string();
    auto image = ReadImage(row);
    if (!image.ok()) return absl::DataLossError(absl::StrCat(path, ": snapshot_rows: ", image.status().message()));
    rows.push_back(std::move(image).value());
  }
  if (absl::Status st = s.model->LoadCheckpoint(bytes); !st.ok())
    return absl::DataLossError(absl::StrCat(model_path, ": ", st.message()));
  if (state.step != s.model->step())
    return absl::DataLossError(absl::StrCat(path, ": step ", state.step, " but the model file is at ", s.model->step()));
  s.step = state.step;
  s.timings.render = state.render_seconds;
  s.timings.stage = state.stage_seconds;
  s.timings.apply = state.apply_seconds;
  s.timings.checkpoint = state.checkpoint_seconds;
  s.timings.snapshot = state.snapshot_seconds;
  s.last.losses = state.losses;
  s.last.grad_norm = state.grad_norm;
  s.snapshot_rows = std::move(rows);
  return absl::OkStatus();
}

absl::StatusOr<StepReport> EditLoop::Step() {
  State& s = *s_;
  const EditConfig& c = s.config;
  const int k = s.step;
  const Phase phase = s.PhaseAt(k);

  auto t0 = Clock::now();
  const std::vector<Camera> cams = SampleCameras(c.cameras, NoiseKey(c.seed, k, 0, kCameraStream), c.views);
  ASSIGN_OR_RETURN(const BranchImages render, s.model->Render(cams));
  s.timings.render += Since(t0);

  StepReport report;
  report.total = c.steps;
  report.losses.assign(s.stages.size(), {0, 0, 0});
  BranchImages grads;
  for (int br = 0; br < kNumBranches; ++br) grads.images[br].resize(render.images[br].size());

  // Every (stage, branch) request of the step goes out at once: one ScoreMany per stage, so
  // remote pools see the whole step and can batch it. Stages that wait on a service overlap;
  // in-process ones run one after another on this thread, each with every core (side by side
  // they split the cores between two OpenMP teams: the demo's edit took 66-70 s, in turn
  // 47-49 s; docs/design.md).
  struct StageWork {
    double lambda = 0;
    std::vector<int> branches;
    std::vector<TimestepDraw> draws;
    std::vector<ScoreRequest> requests;
    std::vector<absl::StatusOr<ImageBatch>> residuals;
    double seconds = 0;
  };
  std::vector<StageWork> work(s.stages.size());
  for (size_t i = 0; i < s.stages.size(); ++i) {
    StageWork& w = work[i];
    w.lambda = c.lambdas[i].At(k, c.steps);
    if (!s.StageActive(int(i)) || w.lambda == 0) continue;  // a zero weight contributes nothing
    const DistillationSettings settings = c.distillation.At(k, c.steps);
    for (int br = 0; br < kNumBranches; ++br) {
      if (!phase.scored[br] || render.images[br].empty()) continue;
      if (!c.branch_weights.empty() && c.branch_weights[i][br] == 0) continue;
      const TimestepDraw draw = DrawTimesteps(settings, c.seed, k, int(i) + 1, br, c.views);
      ScoreRequest req;
      req.stage = int(i) + 1;
      req.images = render.images[br][i];
      if (i > 0) req.lower_images = render.images[br][i - 1];
      req.t = draw.t;
      if (i > 0) req.s = draw.s;
      req.prompt = s.Prompt(br);
      req.noise_seeds = draw.noise_seeds;
      w.branches.push_back(br);
      w.draws.push_back(draw);
      w.requests.push_back(std::move(req));
    }
  }
  auto score_stage = [&s, &work](size_t i) {
    StageWork& w = work[i];
    const auto start = Clock::now();
    std::vector<const ScoreRequest*> requests;
    for (const ScoreRequest& r : w.requests) requests.push_back(&r);
    w.residuals = s.stages[i]->ScoreMany(requests);
    w.seconds = Since(start);
  };
  std::vector<std::thread> threads;
  for (size_t i = 0; i < work.size(); ++i)
    if (!work[i].requests.empty() && !s.stages[i]->ComputesHere()) threads.emplace_back(score_stage, i);
  for (size_t i = 0; i < work.size(); ++i)
    if (!work[i].requests.empty() && s.stages[i]->ComputesHere()) score_stage(i);
  for (std::thread& t : threads) t.join();

  for (size_t i = 0; i < work.size(); ++i) {
    StageWork& w = work[i];
    if (w.requests.empty()) continue;
    s.timings.stage[i] += w.seconds;
    if (w.residuals.size() != w.requests.size())
      return absl::InternalError(absl::StrCat("stage ", i + 1, ": ", w.residuals.size(), " residuals for ",
                                              w.requests.size(), " requests"));
    for (size_t j = 0; j < w.requests.size(); ++j) {
      const int br = w.branches[j];
      if (!w.residuals[j].ok())
        return absl::Status(w.residuals[j].status().code(),
                            absl::StrCat("step ", k, ", stage ", i + 1, ", ", BranchName(br),
                                         " branch: ", w.residuals[j].status().message()));
      const double weight = c.branch_weights.empty() ? 1.0 : c.branch_weights[i][br];
      ASSIGN_OR_RETURN(StageGradient g, ImageGradient(*w.residuals[j], w.draws[j].t, s.stages[i]->info().schedule,
                                                      w.lambda * weight, c.distillation));
      grads.images[br][i] = std::move(g.gradient);
      report.losses[i][br] = g.loss;
    }
  }

  t0 = Clock::now();
  ASSIGN_OR_RETURN(const ApplyStats stats, s.model->Apply(grads, phase.apply));
  s.timings.apply += Since(t0);
  s.step = stats.step;
  report.step = s.step;
  report.grad_norm = stats.grad_norm;
  s.last = report;
  return report;
}

absl::StatusOr<EditResult> EditLoop::Run(const RunOptions& options) {
  State& s = *s_;
  const EditConfig& c = s.config;
  if (options.out_dir.empty()) return absl::InvalidArgumentError("Run: no output folder");
  RETURN_IF_ERROR(EnsureWritableDir(options.out_dir));

  const int end = options.stop_after >= 0 ? std::min(options.stop_after, c.steps) : c.steps;
  ProgressBar bar("edit", c.steps, s.step, options.progress_bar ? stderr : nullptr);
  const int interval = s.SnapshotInterval();
  while (s.step < end && !(options.should_stop && options.should_stop())) {
    ASSIGN_OR_RETURN(const StepReport r, Step());
    if (interval > 0 && s.step % interval == 0 && int(s.snapshot_rows.size()) < c.snapshots)
      RETURN_IF_ERROR(s.Snapshot());
    if (c.checkpoint_every > 0 && s.step % c.checkpoint_every == 0) RETURN_IF_ERROR(s.WriteCheckpoint(options.out_dir));
    if (options.on_step) options.on_step(r);
    std::string status;
    for (size_t i = 0; i < r.losses.size(); ++i)
      absl::StrAppendFormat(&status, "s%d=%.4g ", i + 1, r.losses[i][0] + r.losses[i][1] + r.losses[i][2]);
    bar.Update(s.step, status);
  }
  EditResult result;
  result.steps_done = s.step;
  result.last = s.last;
  if (s.step < c.steps) {  // stopped on purpose: leave a resumable checkpoint, no outputs
    RETURN_IF_ERROR(s.WriteCheckpoint(options.out_dir));
    result.timings = s.timings;
    return result;
  }
  if (options.progress_bar) std::fprintf(stderr, "\n");
  RETURN_IF_ERROR(s.WriteCheckpoint(options.out_dir));

  auto t0 = Clock::now();
  RETURN_IF_ERROR(s.model->Export(options.out_dir, c.export_resolution, c.export_options));
  if (!s.snapshot_rows.empty())
    RETURN_IF_ERROR(WritePng((fs::path(options.out_dir) / "progress.png").string(), ContactSheet(s.snapshot_rows, 1)));
  s.timings.export_ += Since(t0);

  // edit.json last: its presence marks a complete output folder.
  Json stage_timings = Json::object();
  Json losses = Json::object();
  Json scorers = Json::array();
  for (size_t i = 0; i < s.stages.size(); ++i) {
    const std::string name = absl::StrCat("stage", i + 1);
    stage_timings[name] = s.timings.stage[i];
    losses[name] = {{"localization", s.last.losses[i][0]}, {"texture", s.last.losses[i][1]},
                    {"background", s.last.losses[i][2]}};
    scorers.push_back(s.stages[i]->info().model_id);
  }
  const RendererFacts facts = s.model->facts();
  Json timings{{"render", s.timings.render}, {"scoring", stage_timings}, {"apply", s.timings.apply},
               {"checkpoint", s.timings.checkpoint}, {"snapshot", s.timings.snapshot}, {"export", s.timings.export_}};
  if (const EditModel* local = s.model->local_model()) {
    // Finer split of render/apply, for the steps run by this process (a resume restarts it).
    const ModelTimings& mt = local->timings();
    timings["this_process"] = {{"rasterize", mt.rasterize}, {"fields_forward", mt.forward},
                               {"backward", mt.backward}, {"adam", mt.adam}};
  }
  const Json edit{
      {"config", Json::parse(EditConfigToJson(c))},
      {"seed", c.seed},
      {"steps", s.step},
      {"prompts", {{"localization", s.prompts.localization}, {"texture", s.prompts.texture},
                   {"background", s.prompts.background}}},
      {"scorers", scorers},
      {"mesh", {{"source", facts.mesh_source}, {"vertices", facts.vertices}, {"faces", facts.faces},
                {"degenerate_skipped", facts.degenerate_skipped}, {"atlas_charts", facts.atlas_charts},
                {"atlas_utilization", facts.atlas_utilization}}},
      {"parameters", facts.num_parameters},
      {"final_losses", losses},
      {"final_grad_norm", s.last.grad_norm},
      {"timings_seconds", timings},
  };
  RETURN_IF_ERROR(WriteFileAtomic((fs::path(options.out_dir) / "edit.json").string(),
                                  edit.dump(2, ' ', false, Json::error_handler_t::replace)));
  result.finished = true;
  result.timings = s.timings;
  return result;
}

absl::StatusOr<EditResult> RunLocalEdit(const EditConfig& config, const RunOptions& options,
                                        const std::string& resume_dir, const ClientOptions& remote) {
  return GuardExceptions("edit", [&]() -> absl::StatusOr<EditResult> {
    ASSIGN_OR_RETURN(auto stages, CreateLocalStages(config, remote));
    ASSIGN_OR_RETURN(auto loop, EditLoop::Create(config, std::move(stages)));
    if (!resume_dir.empty()) RETURN_IF_ERROR(loop->Resume(resume_dir));
    return loop->Run(options);
  });
}

}  // namespace pb
