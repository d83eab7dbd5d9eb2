#include "coordinator/edit_benchmark.h"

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
#include "coordinator/edit_loop.h"
#include "nlohmann/json.hpp"
#include "renderer/prior_dataset.h"
#include "scorer/colour_words.h"

namespace pb {
namespace {

using Json = nlohmann::json;
namespace fs = std::filesystem;

// Weighted Pearson correlation of a and b (0 when either is constant).
double Correlation(const std::vector<double>& a, const std::vector<double>& b, const std::vector<double>& w) {
  double sw = 0, ma = 0, mb = 0;
  for (size_t i = 0; i < a.size(); ++i) sw += w[i], ma += w[i] * a[i], mb += w[i] * b[i];
  if (sw <= 0) return 0;
  ma /= sw, mb /= sw;
  double cab = 0, caa = 0, cbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double da = a[i] - ma, db = b[i] - mb;
    cab += w[i] * da * db, caa += w[i] * da * da, cbb += w[i] * db * db;
  }
  if (caa < 1e-9 * sw || cbb < 1e-9 * sw) return 0;
  return cab / std::sqrt(caa * cbb);
}

// The pattern's phases searched: 16 along the stripes' axis, 6^3 for the 3D lattices.
std::vector<Vec3> Phases(Pattern pattern) {
  std::vector<Vec3> phases;
  if (pattern == Pattern::kStriped) {
    for (int i = 0; i < 16; ++i) phases.push_back({i / 16.f, 0, 0});
  } else {
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j)
        for (int k = 0; k < 6; ++k) phases.push_back({i / 6.f, j / 6.f, k / 6.f});
  }
  return phases;
}

std::string Cell(double v, int digits = 3) { return absl::StrFormat("%.*f", digits, v); }

}  // namespace

absl::StatusOr<EditScores> ScoreFields(const Mesh& mesh, const BenchTask& task, const FieldFunction& fields) {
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
  std::vector<char> inside;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Tri& t = mesh.faces[f];
    const double w = FaceArea(mesh, f) / 7.0;
    const bool in = InPart(part, mesh.face_labels[f]);
    for (const auto& b : kBary) {
      points.push_back(mesh.positions[t[0]] * b[0] + mesh.positions[t[1]] * b[1] + mesh.positions[t[2]] * b[2]);
      faces.push_back(f);
      weight.push_back(w);
      inside.push_back(in);
    }
  }
  const EditModel::FieldSamples v = fields(points, faces);
  if (v.p.size() != points.size() || v.texture.size() != points.size())
    return absl::InternalError("field function returned the wrong number of samples");
  EditScores s;
  double inter = 0, uni = 0, outside_w = 0, leak = 0;
  const Vec3 c = StyleColourRgb(colour), white = kPatternSecondColour;
  Vec3 fg_sum{0, 0, 0}, all_sum{0, 0, 0};
  double fg_w = 0, part_w = 0;
  std::vector<double> a, wa;
  std::vector<Vec3> part_points;
  const Vec3 axis = c - white;
  const float axis2 = std::max(1e-6f, Dot(axis, axis));
  for (size_t i = 0; i < points.size(); ++i) {
    const bool pred = v.p[i] > 0.5f;
    const double w = weight[i];
    if (pred && inside[i]) inter += w;
    if (pred || inside[i]) uni += w;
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
    a.push_back(Dot(tex - white, axis) / axis2);
    wa.push_back(w);
    part_points.push_back(points[i]);
  }
  s.iou = uni > 0 ? inter / uni : 0;
  s.leakage = outside_w > 0 ? leak / outside_w : 0;
  const Vec3 painted = fg_w > 0 ? fg_sum / float(fg_w) : all_sum / float(std::max(part_w, 1e-12));
  s.colour_error = Length(painted - c);
  if (pattern != Pattern::kSolid) {
    double best = -1;
    std::vector<double> f(part_points.size());
    for (const Vec3& phase : Phases(pattern)) {
      for (size_t i = 0; i < part_points.size(); ++i) f[i] = PatternValue(pattern, part, part_points[i], phase);
      best = std::max(best, Correlation(a, f, wa));
    }
    s.pattern_score = best;
  }
  return s;
}

absl::StatusOr<EditScores> ScoreEdit(EditModel& model, const BenchTask& task) {
  return ScoreFields(model.mesh(), task,
                     [&model](const std::vector<Vec3>& points, const std::vector<int>&) { return model.EvaluateFields(points); });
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

struct Row {
  std::string task, method, error;
  EditScores scores;
  bool patterned = false;
};

std::string Tables(const std::vector<Row>& rows, const std::vector<std::string>& methods, std::string* csv) {
  *csv = "task,method,iou,colour_error,leakage,pattern_score,seconds,error\n";
  std::string md = "| task | method | IoU | colour error | leakage | pattern score | seconds |\n"
                   "|---|---|---|---|---|---|---|\n";
  for (const Row& r : rows) {
    const EditScores& s = r.scores;
    const std::string pat = r.patterned ? Cell(s.pattern_score) : "";
    if (!r.error.empty()) {
      const std::string quoted = absl::StrReplaceAll(r.error, {{"\"", "\"\""}, {"\n", " "}});
      const std::string cell = absl::StrReplaceAll(r.error, {{"|", "\\|"}, {"\n", " "}});
      absl::StrAppend(csv, r.task, ",", r.method, ",,,,,,\"", quoted, "\"\n");
      absl::StrAppend(&md, "| ", r.task, " | ", r.method, " | failed: ", cell, " | | | | |\n");
      continue;
    }
    absl::StrAppend(csv, r.task, ",", r.method, ",", Cell(s.iou), ",", Cell(s.colour_error), ",", Cell(s.leakage),
                    ",", pat, ",", Cell(s.seconds, 1), ",\n");
    absl::StrAppend(&md, "| ", r.task, " | ", r.method, " | ", Cell(s.iou), " | ", Cell(s.colour_error), " | ",
                    Cell(s.leakage), " | ", pat, " | ", Cell(s.seconds, 0), " |\n");
  }
  // Per method over every task (pattern score over the patterned tasks only).
  absl::StrAppend(&md, "\n| method (mean over tasks) | IoU | colour error | leakage | pattern score | edits |\n",
                  "|---|---|---|---|---|---|\n");
  for (const std::string& m : methods) {
    double iou = 0, col = 0, leak = 0, pat = 0;
    int n = 0, np = 0;
    for (const Row& r : rows) {
      if (r.method != m || !r.error.empty()) continue;
      iou += r.scores.iou, col += r.scores.colour_error, leak += r.scores.leakage, ++n;
      if (r.patterned) pat += r.scores.pattern_score, ++np;
    }
    if (n == 0) continue;
    absl::StrAppend(&md, "| ", m, " | ", Cell(iou / n), " | ", Cell(col / n), " | ", Cell(leak / n), " | ",
                    np ? Cell(pat / np) : "", " | ", n, " |\n");
    absl::StrAppend(csv, "all,", m, ",", Cell(iou / n), ",", Cell(col / n), ",", Cell(leak / n), ",",
                    np ? Cell(pat / np) : "", ",,\n");
  }
  return md;
}

}  // namespace

absl::StatusOr<std::string> RunEditBenchmark(const BenchOptions& o) {
  if (o.tasks.empty()) return absl::InvalidArgumentError("bench-edits: no tasks");
  std::vector<BenchMethod> methods;
  for (const BenchMethod& m : DefaultBenchMethods())
    if (o.methods.empty() || std::find(o.methods.begin(), o.methods.end(), m.name) != o.methods.end())
      methods.push_back(m);
  for (const std::string& name : o.methods)
    if (std::none_of(methods.begin(), methods.end(), [&](const BenchMethod& m) { return m.name == name; }))
      return absl::InvalidArgumentError(
          absl::StrCat("bench-edits: unknown method \"", name, "\" (valid: sds, csd, series, independent, no-background)"));
  RETURN_IF_ERROR(EnsureWritableDir(o.out));
  std::vector<std::string> method_names;
  for (const BenchMethod& m : methods) method_names.push_back(m.name);
  struct Job {
    const BenchTask* task;
    const BenchMethod* method;
    bool patterned;
  };
  std::vector<Job> jobs;
  for (const BenchTask& task : o.tasks) {
    std::string colour;
    Pattern pattern;
    RETURN_IF_ERROR(ParseStyle(task.style, &colour, &pattern));
    for (const BenchMethod& method : methods) jobs.push_back({&task, &method, pattern != Pattern::kSolid});
  }
  // Rows keep the (task, method) order whatever order the jobs finish in.
  std::vector<Row> rows(jobs.size());
  std::vector<bool> done(jobs.size(), false);
  std::mutex mu;
  std::atomic<size_t> next{0};
  absl::Status write_error;
  auto run_job = [&](size_t k) {
    const BenchTask& task = *jobs[k].task;
    const BenchMethod& method = *jobs[k].method;
    Row row{task.name, method.name, "", {}, jobs[k].patterned};
    EditConfig config = o.base;
    config.mesh = absl::StrCat("builtin:creature?seed=", task.mesh_seed);
    config.prompt = PromptSpec{};
    config.prompt.object = "creature";
    config.prompt.edit = task.part;
    config.prompt.style = task.style;
    method.apply(config);
    if (!o.quiet) {
      std::lock_guard<std::mutex> lock(mu);
      std::fprintf(stderr, "[%zu/%zu] %s, %s\n", k + 1, jobs.size(), task.name.c_str(), method.name.c_str());
    }
    const auto t0 = std::chrono::steady_clock::now();
    absl::Status status = [&]() -> absl::Status {
      RETURN_IF_ERROR(ValidateEditConfig(config));
      ASSIGN_OR_RETURN(auto stages, MakeLocalStages(config));
      ASSIGN_OR_RETURN(auto loop, EditLoop::Create(config, std::move(stages)));
      RunOptions run;
      run.progress_bar = !o.quiet && o.jobs == 1;
      if (o.keep_outputs) run.out_dir = (fs::path(o.out) / task.name / method.name).string();
      ASSIGN_OR_RETURN(const EditResult result, loop->Run(run));
      if (!result.finished) return absl::AbortedError("edit stopped before its last step");
      ASSIGN_OR_RETURN(row.scores, ScoreEdit(*loop->local_model(), task));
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
    const std::string md = Tables(finished, method_names, &csv);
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
  return Tables(rows, method_names, &csv);
}

}  // namespace pb
