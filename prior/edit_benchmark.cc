#include "prior/edit_benchmark.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <atomic>
#include <map>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "common/atomic_file.h"
#include "common/progress.h"
#include "coordinator/edit_loop.h"
#include "prior/oracle_stage.h"
#include "prior/pattern_match.h"
#include "nlohmann/json.hpp"
#include "prior/prior_dataset.h"
#include "renderer/rasterizer.h"
#include "scorer/colour_words.h"

namespace pb {
namespace {

using Json = nlohmann::json;
namespace fs = std::filesystem;

std::string Cell(double v, int digits = 3) { return absl::StrFormat("%.*f", digits, v); }

}  // namespace

std::vector<char> SeenFaces(const Mesh& mesh, const CameraSampling& cameras, int views, int resolution) {
  std::vector<char> seen(mesh.faces.size(), 0);
  RasterOptions ro;
  ro.threads = 1;
  for (const Camera& camera : SampleCameras(cameras, kSeenCamerasSeed, views))
    for (int f : Rasterize(mesh, camera, resolution, resolution, ro).face)
      if (f >= 0) seen[f] = 1;
  return seen;
}

std::vector<char> OuterFaces(const Mesh& mesh) {
  // Around the middle of its box, from every elevation (the edit's cameras stay above the horizon).
  Vec3 lo = mesh.positions.empty() ? Vec3{0, 0, 0} : mesh.positions[0], hi = lo;
  for (const Vec3& p : mesh.positions)
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)},
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  CameraSampling sphere;
  sphere.elevation_min = -90, sphere.elevation_max = 90;
  sphere.target = (lo + hi) * 0.5f;
  const float extent = Length(hi - lo);
  sphere.radius_min = 1.2f * extent, sphere.radius_max = 1.6f * extent;
  return SeenFaces(mesh, sphere, 512);
}

absl::StatusOr<EditScores> ScoreFields(const Mesh& mesh, const BenchTask& task, const FieldFunction& fields,
                                       const FaceSets& face_sets) {
  for (const auto* flags : {&face_sets.outer, &face_sets.seen})
    if (!flags->empty() && flags->size() != mesh.faces.size())
      return absl::InvalidArgumentError("face sets: one flag per face of the mesh");
  ASSIGN_OR_RETURN(const PartFrame part, FindPart(mesh, task.part));
  std::string colour;
  Pattern pattern;
  RETURN_IF_ERROR(ParseStyle(task.style, &colour, &pattern));
  static constexpr float kBary[7][3] = {{1 / 3.f, 1 / 3.f, 1 / 3.f}, {0.6f, 0.2f, 0.2f}, {0.2f, 0.6f, 0.2f},
                                        {0.2f, 0.2f, 0.6f},          {0.5f, 0.5f, 0},    {0, 0.5f, 0.5f},
                                        {0.5f, 0, 0.5f}};
  std::vector<Vec3> points;
  std::vector<int> faces;
  std::vector<double> weight;
  std::vector<char> inside, seen, outer;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Tri& t = mesh.faces[f];
    const double w = FaceArea(mesh, f) / 7.0;
    const bool in = InPart(part, mesh.face_labels[f]);
    for (const auto& b : kBary) {
      points.push_back(mesh.positions[t[0]] * b[0] + mesh.positions[t[1]] * b[1] + mesh.positions[t[2]] * b[2]);
      faces.push_back(f);
      weight.push_back(w);
      inside.push_back(in);
      seen.push_back(face_sets.seen.empty() || face_sets.seen[f]);
      outer.push_back(face_sets.outer.empty() || face_sets.outer[f]);
    }
  }
  const EditModel::FieldSamples v = fields(points, faces);
  if (v.p.size() != points.size() || v.texture.size() != points.size())
    return absl::InternalError("field function returned the wrong number of samples");
  EditScores s;
  double inter = 0, uni = 0, inter_seen = 0, uni_seen = 0, inter_all = 0, uni_all = 0, outside_w = 0, leak = 0;
  double predicted_w = 0;
  const Vec3 c = StyleColourRgb(colour), white = kPatternSecondColour;
  Vec3 fg_sum{0, 0, 0}, all_sum{0, 0, 0};
  double fg_w = 0, part_w = 0;
  PaintedPart part_paint;
  std::vector<double> seen_weight;
  const Vec3 axis = c - white;
  const float axis2 = std::max(1e-6f, Dot(axis, axis));
  for (size_t i = 0; i < points.size(); ++i) {
    const bool pred = v.p[i] > 0.5f;
    if (pred && inside[i]) inter_all += weight[i];
    if (pred || inside[i]) uni_all += weight[i];
    // The rest only on the outer surface: what is inside the mesh no render shows.
    if (!outer[i]) continue;
    const double w = weight[i];
    if (pred && inside[i]) inter += w, inter_seen += seen[i] * w;
    if (pred) predicted_w += w;
    if (pred || inside[i]) uni += w, uni_seen += seen[i] * w;
    const Vec3 tex = v.texture[i];
    if (!inside[i]) {
      outside_w += w;
      leak += w * v.p[i] * Length(tex - kGrayColour);
      continue;
    }
    part_w += w;
    all_sum += tex * float(w);
    if (pattern == Pattern::kSolid || Length(tex - c) < Length(tex - white)) {
      fg_sum += tex * float(w);
      fg_w += w;
    }
    part_paint.points.push_back(points[i]);
    part_paint.value.push_back(Dot(tex - white, axis) / axis2);
    part_paint.weight.push_back(w);
    seen_weight.push_back(seen[i] * w);
  }
  s.iou = uni > 0 ? inter / uni : 0;
  s.iou_seen = uni_seen > 0 ? inter_seen / uni_seen : 0;
  s.iou_all_faces = uni_all > 0 ? inter_all / uni_all : 0;
  s.precision = predicted_w > 0 ? inter / predicted_w : 0;
  s.recall = part_w > 0 ? inter / part_w : 0;
  s.leakage = outside_w > 0 ? leak / outside_w : 0;
  const Vec3 painted = fg_w > 0 ? fg_sum / float(fg_w) : all_sum / float(std::max(part_w, 1e-12));
  s.colour_error = Length(painted - c);
  if (pattern != Pattern::kSolid) {
    s.pattern_score = TrainedPosePatternScore(pattern, part, part_paint);
    s.pattern_any_pose = AnyPosePatternScore(pattern, part, part_paint);
    const ScaleFit scale = AnyScalePatternFit(pattern, part, part_paint);
    s.pattern_any_scale = scale.score;
    s.pattern_period = scale.period;
    part_paint.weight = std::move(seen_weight);
    s.pattern_seen = TrainedPosePatternScore(pattern, part, part_paint);
  }
  return s;
}

absl::StatusOr<EditScores> ScoreEdit(EditModel& model, const BenchTask& task, const CameraSampling& cameras) {
  return ScoreFields(
      model.mesh(), task,
      [&model](const std::vector<Vec3>& points, const std::vector<int>&) { return model.EvaluateFields(points); },
      [&] {
        FaceSets sets{OuterFaces(model.mesh()), SeenFaces(model.mesh(), cameras)};
        for (size_t f = 0; f < sets.outer.size(); ++f) sets.outer[f] |= sets.seen[f];
        return sets;
      }());
}

std::vector<BenchMethod> DefaultBenchMethods() {
  return {
      {"sds", [](EditConfig& c) { c.stages = StageSelection::kStage1Only; }},
      {"csd", [](EditConfig&) {}},
      {"series", [](EditConfig& c) { c.composition = Composition::kInSeries; }},
      {"independent", [](EditConfig& c) { c.composition = Composition::kIndependent; }},
      {"no-background", [](EditConfig& c) { c.model.background_branch = false; }},
  };
}

namespace {

absl::StatusOr<std::unique_ptr<EditLoop>> ConfiguredEditLoop(const EditConfig& config) {
  ASSIGN_OR_RETURN(auto stages, CreateLocalStages(config));
  return EditLoop::Create(config, std::move(stages));
}

}  // namespace

EditConfig TaskEditConfig(const EditConfig& base, const BenchTask& task) {
  EditConfig config = base;
  config.mesh = absl::StrCat("builtin:creature?seed=", task.mesh_seed);
  config.prompt = PromptSpec{};
  config.prompt.object = "creature";
  config.prompt.edit = task.part;
  config.prompt.style = task.style;
  return config;
}

absl::StatusOr<std::unique_ptr<EditLoop>> OracleEditLoop(EditConfig config, const BenchTask& task, int phases) {
  config.scorer = kOraclePrior;
  config.stage_types.clear();
  config.stage_params.clear();
  ASSIGN_OR_RETURN(Mesh mesh, LoadMesh(config.mesh, config.mesh_limits));
  ASSIGN_OR_RETURN(std::unique_ptr<EditModel> model,
                   EditModel::Create(std::move(mesh), ModelConfigFor(config, config.stage_resolutions)));
  auto truth = std::make_shared<OracleTask>();
  truth->mesh = model->mesh();
  truth->mesh_seed = task.mesh_seed;
  truth->part = task.part;
  truth->style = task.style;
  ASSIGN_OR_RETURN(truth->prompts, BuildPrompts(config.prompt));
  truth->render_resolution = config.stage_resolutions.back() * config.model.supersample;
  auto cameras = std::make_shared<CameraLog>();
  std::vector<std::unique_ptr<CascadeStage>> stages;
  for (size_t i = 0; i < config.stage_resolutions.size(); ++i) {
    StageConfig sc;
    sc.type = kOraclePrior;
    sc.stage = int(i) + 1;
    sc.resolution = config.stage_resolutions[i];
    sc.lower_resolution = i > 0 ? config.stage_resolutions[i - 1] : 0;
    sc.schedule = config.schedule;
    if (phases != 1) sc.params[kOraclePhasesParam] = absl::StrCat(phases);
    ASSIGN_OR_RETURN(auto stage, CreateOracleStage(sc, truth, cameras));
    stages.push_back(std::move(stage));
  }
  return EditLoop::Create(config, std::move(stages), RecordCameras(CreateLocalRenderer(std::move(model)), cameras));
}

namespace {

struct Row {
  std::string task, method, error;
  uint64_t seed = 0;
  EditScores scores;
  bool patterned = false;
};

// The scores a table shows; the pattern score only over patterned tasks.
struct Metric {
  const char* header;
  const char* csv;
  double EditScores::*field;
  bool patterned_only;
  int digits;
};
constexpr Metric kMetrics[] = {{"IoU", "iou", &EditScores::iou, false, 3},
                               {"IoU (seen)", "iou_seen", &EditScores::iou_seen, false, 3},
                               {"IoU (all faces)", "iou_all_faces", &EditScores::iou_all_faces, false, 3},
                               {"colour error", "colour_error", &EditScores::colour_error, false, 3},
                               {"leakage", "leakage", &EditScores::leakage, false, 3},
                               {"pattern score", "pattern_score", &EditScores::pattern_score, true, 3},
                               {"pattern (seen)", "pattern_seen", &EditScores::pattern_seen, true, 3},
                               {"pattern (any pose)", "pattern_any_pose", &EditScores::pattern_any_pose, true, 3},
                               {"pattern (any scale)", "pattern_any_scale", &EditScores::pattern_any_scale, true, 3},
                               {"its period (× trained)", "pattern_period", &EditScores::pattern_period, true, 2},
                               {"precision", "precision", &EditScores::precision, false, 3},
                               {"recall", "recall", &EditScores::recall, false, 3},
                               {"seconds", "seconds", &EditScores::seconds, false, 0}};

struct Moments {
  double mean = 0, sd = 0;
  size_t n = 0;
};
Moments MeanSd(const std::vector<double>& v) {
  Moments m;
  m.n = v.size();
  if (v.empty()) return m;
  for (double x : v) m.mean += x;
  m.mean /= double(v.size());
  if (v.size() > 1) {
    for (double x : v) m.sd += (x - m.mean) * (x - m.mean);
    m.sd = std::sqrt(m.sd / double(v.size() - 1));  // the sample standard deviation
  }
  return m;
}
// "0.512 ± 0.031"; the mean alone for one value; empty for none.
std::string MeanSdCell(const std::vector<double>& v, int digits) {
  const Moments m = MeanSd(v);
  if (m.n == 0) return "";
  return m.n == 1 ? Cell(m.mean, digits) : absl::StrCat(Cell(m.mean, digits), " ± ", Cell(m.sd, digits));
}

std::string Tables(const std::vector<Row>& rows, const std::vector<std::string>& methods,
                   const std::vector<uint64_t>& seeds, std::string* csv) {
  auto header = [](const std::vector<std::string>& first) {
    std::string h, rule;
    for (const std::string& f : first) absl::StrAppend(&h, "| ", f, " "), absl::StrAppend(&rule, "|---");
    for (const Metric& m : kMetrics) absl::StrAppend(&h, "| ", m.header, " "), absl::StrAppend(&rule, "|---");
    return absl::StrCat(h, "| edits |\n", rule, "|---|\n");
  };
  // The CSV has every edit; the Markdown, per (task, method), the mean ± sd over seeds.
  *csv = "task,method,seed";
  for (const Metric& m : kMetrics) absl::StrAppend(csv, ",", m.csv);
  absl::StrAppend(csv, ",error\n");
  std::vector<std::string> tasks;
  for (const Row& r : rows) {
    if (std::find(tasks.begin(), tasks.end(), r.task) == tasks.end()) tasks.push_back(r.task);
    absl::StrAppend(csv, r.task, ",", r.method, ",", r.seed);
    for (const Metric& m : kMetrics)
      absl::StrAppend(csv, ",", r.error.empty() && (r.patterned || !m.patterned_only) ? Cell(r.scores.*m.field, m.digits + 1) : "");
    absl::StrAppend(csv, ",", r.error.empty() ? "" : absl::StrCat("\"", absl::StrReplaceAll(r.error, {{"\"", "\"\""}, {"\n", " "}}), "\""), "\n");
  }
  std::string md = header({"task", "method"});
  std::string failures;
  for (const std::string& t : tasks)
    for (const std::string& method : methods) {
      std::vector<const Row*> ok;
      int total = 0;
      for (const Row& r : rows) {
        if (r.task != t || r.method != method) continue;
        ++total;
        if (r.error.empty()) ok.push_back(&r);
        else absl::StrAppend(&failures, "- ", r.task, ", ", r.method, ", seed ", r.seed, ": ",
                             absl::StrReplaceAll(r.error, {{"\n", " "}}), "\n");
      }
      if (total == 0) continue;
      absl::StrAppend(&md, "| ", t, " | ", method);
      for (const Metric& m : kMetrics) {
        std::vector<double> v;
        for (const Row* r : ok)
          if (r->patterned || !m.patterned_only) v.push_back(r->scores.*m.field);
        absl::StrAppend(&md, " | ", MeanSdCell(v, m.digits));
      }
      absl::StrAppend(&md, " | ", ok.size(), total > int(ok.size()) ? absl::StrCat(" of ", total) : "", " |\n");
    }
  // Per method: the mean over tasks of each seed's edits, then mean ± sd over seeds, so the sd
  // is the seed-to-seed spread of the number a method is judged by.
  absl::StrAppend(&md, "\n", header({"method (mean over tasks; ± sd over seeds)"}));
  for (const std::string& method : methods) {
    std::vector<std::vector<double>> per_metric(std::size(kMetrics));
    int edits = 0;
    for (uint64_t seed : seeds) {
      for (size_t k = 0; k < std::size(kMetrics); ++k) {
        const Metric& m = kMetrics[k];
        std::vector<double> v;
        for (const Row& r : rows)
          if (r.method == method && r.seed == seed && r.error.empty() && (r.patterned || !m.patterned_only))
            v.push_back(r.scores.*m.field);
        if (!v.empty()) per_metric[k].push_back(MeanSd(v).mean);
      }
      for (const Row& r : rows) edits += r.method == method && r.seed == seed && r.error.empty();
    }
    if (edits == 0) continue;
    absl::StrAppend(&md, "| ", method);
    for (size_t k = 0; k < std::size(kMetrics); ++k) absl::StrAppend(&md, " | ", MeanSdCell(per_metric[k], kMetrics[k].digits));
    absl::StrAppend(&md, " | ", edits, " |\n");
    for (const char* stat : {"mean", "sd"}) {
      absl::StrAppend(csv, "all,", method, ",", stat);
      for (size_t k = 0; k < std::size(kMetrics); ++k) {
        const Moments mo = MeanSd(per_metric[k]);
        absl::StrAppend(csv, ",", mo.n == 0 ? "" : Cell(stat[0] == 'm' ? mo.mean : mo.sd, kMetrics[k].digits + 1));
      }
      absl::StrAppend(csv, ",\n");
    }
  }
  if (!failures.empty()) absl::StrAppend(&md, "\nFailed edits:\n\n", failures);
  return md;
}

}  // namespace

absl::StatusOr<std::string> RunEditBenchmark(const BenchOptions& o) {
  if (o.tasks.empty()) return absl::InvalidArgumentError("bench-edits: no tasks");
  if (o.prior != kTinyPrior && o.prior != kOraclePrior)
    return absl::InvalidArgumentError(
        absl::StrCat("bench-edits: unknown prior \"", o.prior, "\" (valid: ", kTinyPrior, ", ", kOraclePrior, ")"));
  if (o.oracle_phases != 1 && o.prior != kOraclePrior)
    return absl::InvalidArgumentError("bench-edits: oracle phases are for the oracle prior only");
  std::vector<BenchMethod> methods;
  for (const BenchMethod& m : DefaultBenchMethods())
    if (o.methods.empty() || std::find(o.methods.begin(), o.methods.end(), m.name) != o.methods.end())
      methods.push_back(m);
  for (const std::string& name : o.methods)
    if (std::none_of(methods.begin(), methods.end(), [&](const BenchMethod& m) { return m.name == name; }))
      return absl::InvalidArgumentError(
          absl::StrCat("bench-edits: unknown method \"", name, "\" (valid: sds, csd, series, independent, no-background)"));
  const std::vector<uint64_t> seeds = o.seeds.empty() ? std::vector<uint64_t>{o.base.seed} : o.seeds;
  std::vector<uint64_t> sorted = seeds;
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
    return absl::InvalidArgumentError("bench-edits: a seed appears twice");
  RETURN_IF_ERROR(EnsureWritableDir(o.out));
  std::vector<std::string> method_names;
  for (const BenchMethod& m : methods) method_names.push_back(m.name);
  struct Job {
    const BenchTask* task;
    const BenchMethod* method;
    uint64_t seed;
    bool patterned;
  };
  std::vector<Job> jobs;
  for (const BenchTask& task : o.tasks) {
    std::string colour;
    Pattern pattern;
    RETURN_IF_ERROR(ParseStyle(task.style, &colour, &pattern));
    for (const BenchMethod& method : methods)
      for (uint64_t seed : seeds) jobs.push_back({&task, &method, seed, pattern != Pattern::kSolid});
  }
  // Rows keep the (task, method, seed) order whatever order the jobs finish in.
  std::vector<Row> rows(jobs.size());
  std::vector<bool> done(jobs.size(), false);
  std::mutex mu;
  std::atomic<size_t> next{0};
  absl::Status write_error;
  auto run_job = [&](size_t k) {
    const BenchTask& task = *jobs[k].task;
    const BenchMethod& method = *jobs[k].method;
    Row row{task.name, method.name, "", jobs[k].seed, {}, jobs[k].patterned};
    EditConfig config = TaskEditConfig(o.base, task);
    config.seed = jobs[k].seed;
    method.apply(config);
    if (!o.quiet) {
      std::lock_guard<std::mutex> lock(mu);
      std::fprintf(stderr, "[%zu/%zu] %s, %s, seed %llu\n", k + 1, jobs.size(), task.name.c_str(), method.name.c_str(),
                   static_cast<unsigned long long>(jobs[k].seed));
    }
    const auto t0 = std::chrono::steady_clock::now();
    absl::Status status = [&]() -> absl::Status {
      RETURN_IF_ERROR(ValidateEditConfig(config));
      ASSIGN_OR_RETURN(auto loop, o.prior == kOraclePrior ? OracleEditLoop(config, task, o.oracle_phases) : ConfiguredEditLoop(config));
      const bool bar = !o.quiet && o.jobs == 1;
      if (o.keep_outputs) {
        RunOptions run;
        run.progress_bar = bar;
        run.out_dir = (fs::path(o.out) / task.name / method.name / absl::StrCat("seed-", jobs[k].seed)).string();
        ASSIGN_OR_RETURN(const EditResult result, loop->Run(run));
        if (!result.finished) return absl::AbortedError("edit stopped before its last step");
      } else {
        // Run() is the edit with its output folder (checkpoints, export); with no outputs the
        // benchmark only needs the optimized fields, so it steps the loop itself.
        ProgressBar progress("edit", config.steps, 0, bar ? stderr : nullptr);
        while (loop->step() < config.steps) {
          RETURN_IF_ERROR(loop->Step().status());
          progress.Update(loop->step());
        }
        progress.Finish();
      }
      ASSIGN_OR_RETURN(row.scores, ScoreEdit(*loop->local_model(), task, config.cameras));
      return absl::OkStatus();
    }();
    row.scores.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // A failed edit is a row of the table; the others still run.
    if (!status.ok()) row.error = std::string(status.message());
    std::lock_guard<std::mutex> lock(mu);
    rows[k] = row;
    done[k] = true;
    std::vector<Row> finished;
    for (size_t i = 0; i < rows.size(); ++i)
      if (done[i]) finished.push_back(rows[i]);
    std::string csv;
    const std::string md = Tables(finished, method_names, seeds, &csv);
    absl::Status st = WriteFileAtomic((fs::path(o.out) / "table.md").string(), md);
    if (st.ok()) st = WriteFileAtomic((fs::path(o.out) / "table.csv").string(), csv);
    if (!st.ok() && write_error.ok()) write_error = st;
  };
  std::vector<std::thread> workers;
  for (int w = 0; w < std::max(1, o.jobs); ++w)
    workers.emplace_back([&] {
      for (size_t k = next++; k < jobs.size(); k = next++) run_job(k);
    });
  for (auto& w : workers) w.join();
  RETURN_IF_ERROR(write_error);
  std::string csv;
  return Tables(rows, method_names, seeds, &csv);
}

}  // namespace pb
