#include "prior/prior_evaluation.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/rng.h"
#include "prior/prior_dataset.h"

namespace pb {
namespace {

constexpr uint64_t kEvalStream = 0xE7A1;

double MeanSquare(const ImageBatch& b) {
  double s = 0;
  for (float v : b.data) s += double(v) * v;
  return s / double(std::max<size_t>(1, b.data.size()));
}

// The captions that differ from `truth` in `attribute` alone; the truth's index in them.
std::vector<PaintSpec> Candidates(const PaintSpec& truth, const std::string& attribute, int* truth_index) {
  std::vector<PaintSpec> out;
  auto add = [&](PaintSpec s, bool is_truth) {
    if (is_truth) *truth_index = int(out.size());
    out.push_back(std::move(s));
  };
  if (attribute == "part")
    for (const std::string& p : SemanticPartNames()) {
      PaintSpec s = truth;
      s.part = p;
      add(s, p == truth.part);
    }
  if (attribute == "colour")
    for (const std::string& c : StyleColourNames()) {
      PaintSpec s = truth;
      s.colour = c;
      add(s, c == truth.colour);
    }
  if (attribute == "pattern")
    for (int p = 0; p < int(PatternWords().size()); ++p) {
      PaintSpec s = truth;
      s.pattern = Pattern(p);
      add(s, s.pattern == truth.pattern);
    }
  return out;
}

const char* LookName(Look look) {
  return look == Look::kTexture ? "texture" : look == Look::kLocalization ? "localization" : "background";
}

}  // namespace

absl::StatusOr<std::vector<AttributeAccuracy>> EvaluatePrior(CascadeStage& stage1, CascadeStage& stage2,
                                                             const PriorEvalOptions& o) {
  const int low = stage1.info().resolution, high = stage2.info().resolution;
  if (stage1.info().stage != 1 || stage2.info().stage != 2 || stage2.info().lower_resolution != low || high % low != 0)
    return absl::InvalidArgumentError(absl::StrCat("eval-prior: expected stage 1 and a stage 2 over it, got stages ",
                                                   stage1.info().stage, " (", low, " px) and ", stage2.info().stage,
                                                   " (", high, " px over ", stage2.info().lower_resolution, ")"));
  if (o.renders_per_look < 1 || o.draws < 1 || o.t_min < 0 || o.t_max < o.t_min || o.s_min < 0 || o.s_max < o.s_min)
    return absl::InvalidArgumentError("eval-prior: renders and draws must be >= 1, and t and s ranges ordered");
  std::vector<AttributeAccuracy> results;
  const auto& parts = SemanticPartNames();
  const auto& colours = StyleColourNames();
  int done = 0;
  for (Look look : {Look::kTexture, Look::kLocalization, Look::kBackground}) {
    std::vector<std::string> attributes = {"part"};
    if (look == Look::kTexture) attributes = {"part", "colour", "pattern"};
    const size_t first = results.size();
    for (const std::string& a : attributes) {
      AttributeAccuracy acc{LookName(look), a};
      if (a == "part") acc.labels = parts;
      if (a == "colour") acc.labels = colours;
      if (a == "pattern")
        for (const std::string& w : PatternWords()) acc.labels.push_back(w.empty() ? "none" : w);
      for (auto& m : acc.confusion) m.assign(acc.labels.size(), std::vector<int>(acc.labels.size(), 0));
      acc.by_part.assign(parts.size(), {0, 0, 0});
      results.push_back(std::move(acc));
    }
    for (int i = 0; i < o.renders_per_look; ++i, ++done) {
      if (o.progress) o.progress(done, 3 * o.renders_per_look);
      Rng rng(NoiseKey(o.seed, i, int(look), kEvalStream));
      const uint64_t mesh_seed = o.mesh_seed_base + uint64_t(i);
      ASSIGN_OR_RETURN(const Mesh mesh, NormalizedCreature(mesh_seed));
      PaintSpec truth;
      truth.look = look;
      truth.part = parts[rng.UniformInt(0, int(parts.size()) - 1)];
      truth.colour = colours[rng.UniformInt(0, int(colours.size()) - 1)];
      truth.pattern = look == Look::kTexture ? Pattern(rng.UniformInt(0, 3)) : Pattern::kSolid;
      const Camera camera = SampleCameras(CameraSampling{}, rng.Next(), 1)[0];
      ASSIGN_OR_RETURN(const Image render, RenderPainted(mesh, mesh_seed, camera, truth, high));
      // One set of draws per render, shared by every candidate, so they are compared on the same noise.
      ScoreRequest base;
      for (int d = 0; d < o.draws; ++d) {
        base.t.push_back(rng.UniformInt(o.t_min, o.t_max));
        base.s.push_back(rng.UniformInt(o.s_min, o.s_max));
        base.noise_seeds.push_back(rng.Next());
      }
      const ImageBatch high_images = BoxDownsampled(render, 1, o.draws), low_images = BoxDownsampled(render, high / low, o.draws);
      for (size_t k = 0; k < attributes.size(); ++k) {
        AttributeAccuracy& acc = results[first + k];
        int truth_index = -1;
        const std::vector<PaintSpec> candidates = Candidates(truth, attributes[k], &truth_index);
        acc.candidates = int(candidates.size());
        ++acc.renders;
        const size_t part_index = std::find(parts.begin(), parts.end(), truth.part) - parts.begin();
        ++acc.by_part[part_index][0];
        for (int stage = 1; stage <= 2; ++stage) {
          std::vector<ScoreRequest> requests(candidates.size(), base);
          std::vector<const ScoreRequest*> pointers;
          for (size_t c = 0; c < candidates.size(); ++c) {
            ScoreRequest& r = requests[c];
            r.stage = stage;
            r.prompt = Caption(candidates[c]);
            r.images = stage == 1 ? low_images : high_images;
            if (stage == 2) r.lower_images = low_images;
            else r.s.clear();
            pointers.push_back(&r);
          }
          const auto residuals = (stage == 1 ? stage1 : stage2).ScoreMany(pointers);
          int best = -1;
          double best_error = 0;
          for (size_t c = 0; c < candidates.size(); ++c) {
            if (!residuals[c].ok())
              return absl::Status(residuals[c].status().code(),
                                  absl::StrCat("eval-prior: stage ", stage, ": ", residuals[c].status().message()));
            const double e = MeanSquare(*residuals[c]);
            if (best < 0 || e < best_error) best = int(c), best_error = e;
          }
          acc.correct[stage - 1] += best == truth_index;
          acc.by_part[part_index][stage] += best == truth_index;
          ++acc.confusion[stage - 1][truth_index][best];
        }
      }
    }
  }
  if (o.progress) o.progress(done, done);
  return results;
}

std::string PriorEvalTable(const std::vector<AttributeAccuracy>& results) {
  std::string md = "| look | attribute | candidates (chance) | renders | stage 1 accuracy | stage 2 accuracy |\n"
                   "|---|---|---|---|---|---|\n";
  for (const AttributeAccuracy& a : results)
    absl::StrAppend(&md, absl::StrFormat("| %s | %s | %d (%.2f) | %d | %.2f | %.2f |\n", a.look, a.attribute,
                                         a.candidates, 1.0 / std::max(1, a.candidates), a.renders,
                                         double(a.correct[0]) / std::max(1, a.renders),
                                         double(a.correct[1]) / std::max(1, a.renders)));
  return md;
}

std::string PriorEvalDetails(const std::vector<AttributeAccuracy>& results) {
  const auto& parts = SemanticPartNames();
  std::string md = "Accuracy by the part the render paints (renders; stage 1 / stage 2):\n\n| look | attribute |";
  for (const std::string& p : parts) absl::StrAppend(&md, " ", p, " |");
  md += "\n|---|---|";
  for (size_t p = 0; p < parts.size(); ++p) md += "---|";
  md += "\n";
  auto rate = [](int k, int n) { return n ? absl::StrFormat("%.2f", double(k) / n) : std::string("-"); };
  for (const AttributeAccuracy& a : results) {
    absl::StrAppend(&md, "| ", a.look, " | ", a.attribute, " |");
    for (const auto& [n, c1, c2] : a.by_part) absl::StrAppend(&md, " ", n, ": ", rate(c1, n), " / ", rate(c2, n), " |");
    md += "\n";
  }
  for (const AttributeAccuracy& a : results)
    for (int stage = 1; stage <= 2; ++stage) {
      absl::StrAppend(&md, "\n", a.look, " look, ", a.attribute, ", stage ", stage, " (rows: the truth; columns: what it named):\n\n| |");
      for (const std::string& l : a.labels) absl::StrAppend(&md, " ", l, " |");
      md += "\n|---|";
      for (size_t l = 0; l < a.labels.size(); ++l) md += "---|";
      md += "\n";
      for (size_t t = 0; t < a.labels.size(); ++t) {
        absl::StrAppend(&md, "| ", a.labels[t], " |");
        for (int n : a.confusion[stage - 1][t]) absl::StrAppend(&md, " ", n, " |");
        md += "\n";
      }
    }
  return md;
}

}  // namespace pb
