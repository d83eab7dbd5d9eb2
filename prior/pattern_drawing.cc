#include "prior/pattern_drawing.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/rng.h"
#include "prior/pattern_match.h"
#include "prior/prior_dataset.h"
#include "renderer/rasterizer.h"
#include "scorer/tiny_prior.h"

namespace pb {
namespace {

constexpr uint64_t kDrawingStream = 0xD8A3;

// The painted part as the top stage sees it: each pixel of the part is a surface point.
struct PartPixels {
  std::vector<int> index;  // pixel y * R + x
  std::vector<Vec3> points;
};

PartPixels FindPartPixels(const Mesh& mesh, const PartFrame& part, const Camera& camera, int resolution) {
  RasterOptions ro;
  ro.threads = 1;
  const RasterBuffers rb = Rasterize(mesh, camera, resolution, resolution, ro);
  PartPixels out;
  for (int i = 0; i < resolution * resolution; ++i)
    if (rb.face[i] >= 0 && InPart(part, mesh.face_labels[rb.face[i]])) {
      out.index.push_back(i);
      out.points.push_back(rb.point[i]);
    }
  return out;
}

// The part's pixels as a painting: how far each is from white towards the style colour.
// `rgb(i, c)` reads channel c of pixel i.
template <typename Rgb>
PaintedPart Painted(const PartPixels& pixels, Vec3 colour, Rgb rgb) {
  const Vec3 white = kPatternSecondColour, axis = colour - white;
  const double axis2 = std::max(1e-6f, Dot(axis, axis));
  PaintedPart painted;
  painted.points = pixels.points;
  for (int i : pixels.index) {
    const Vec3 c{rgb(i, 0), rgb(i, 1), rgb(i, 2)};
    painted.value.push_back(Dot(c - white, axis) / axis2);
    painted.weight.push_back(1.0);
  }
  return painted;
}

// Bilinear (half-pixel centres, edges clamped) of image 0 of `low` at `size`, channel c of pixel i.
float Upsampled(const ImageBatch& low, int size, int i, int c) {
  const int r = low.width;
  const float scale = float(r) / float(size);
  const float fx = std::clamp((i % size + 0.5f) * scale - 0.5f, 0.f, float(r - 1));
  const float fy = std::clamp((i / size + 0.5f) * scale - 0.5f, 0.f, float(r - 1));
  const int x0 = int(fx), y0 = int(fy), x1 = std::min(x0 + 1, r - 1), y1 = std::min(y0 + 1, r - 1);
  const float ax = fx - x0, ay = fy - y0;
  const float* p = low.data.data() + size_t(c) * r * r;
  return (1 - ay) * ((1 - ax) * p[y0 * r + x0] + ax * p[y0 * r + x1]) + ay * ((1 - ax) * p[y1 * r + x0] + ax * p[y1 * r + x1]);
}

}  // namespace

absl::StatusOr<std::vector<PatternDrawing>> EvaluatePatternDrawing(const std::string& folder,
                                                                   const DrawingEvalOptions& o) {
  if (o.renders_per_pattern < 1 || o.samples < 1 || o.samples > 256 || o.min_part_pixels < 1)
    return absl::InvalidArgumentError("eval-prior drawings: renders and samples must be >= 1 (samples at most 256)");
  ASSIGN_OR_RETURN(const TinyPriorConfig prior, ReadTinyPriorConfig(folder));
  const int low = prior.stages[0].resolution, high = prior.stages[1].resolution;
  const auto& parts = SemanticPartNames();
  const auto& colours = StyleColourNames();
  std::vector<PatternDrawing> results;
  for (Pattern pattern : {Pattern::kStriped, Pattern::kDotted, Pattern::kCheckered}) {
    PatternDrawing& result = results.emplace_back();
    result.pattern = PatternWords()[int(pattern)];
    result.by_part.assign(parts.size(), {0, 0, 0});
    double log_periods = 0, given_log_periods = 0, near_log_periods = 0, far_log_periods = 0;
    const CameraSampling cameras;
    const float middle_radius = 0.5f * (cameras.radius_min + cameras.radius_max);
    for (int i = 0; result.renders < o.renders_per_pattern; ++i) {
      if (i >= 20 * o.renders_per_pattern)
        return absl::InternalError(absl::StrCat("eval-prior drawings: fewer than ", o.min_part_pixels,
                                                " part pixels in nearly every view of the ", result.pattern, " renders"));
      Rng rng(NoiseKey(o.seed, uint64_t(i), uint64_t(pattern), kDrawingStream));
      const uint64_t mesh_seed = o.mesh_seed_base + uint64_t(i);
      ASSIGN_OR_RETURN(const Mesh mesh, NormalizedCreature(mesh_seed));
      PaintSpec truth;
      truth.part = parts[rng.UniformInt(0, int(parts.size()) - 1)];
      truth.colour = colours[rng.UniformInt(0, int(colours.size()) - 1)];
      truth.pattern = pattern;
      const Camera camera = SampleCameras(cameras, rng.Next(), 1)[0];
      PriorSampleOptions sampling = o.sampling;
      sampling.seed = rng.Next();
      ASSIGN_OR_RETURN(const PartFrame part, FindPart(mesh, truth.part));
      const PartPixels pixels = FindPartPixels(mesh, part, camera, high);
      if (int(pixels.index.size()) < o.min_part_pixels) continue;
      ASSIGN_OR_RETURN(const Image render, RenderPainted(mesh, mesh_seed, camera, truth, high));
      const ImageBatch given = BoxDownsampled(render, high / low, o.samples);
      PaintSpec plain = truth;
      plain.pattern = Pattern::kSolid;
      ASSIGN_OR_RETURN(const ImageBatch drawn, SampleTinyStage2(folder, Caption(truth), given, sampling));
      ASSIGN_OR_RETURN(const ImageBatch unworded, SampleTinyStage2(folder, Caption(plain), given, sampling));
      const Vec3 colour = StyleColourRgb(truth.colour);
      const size_t plane = size_t(high) * high;
      auto sample = [&](const ImageBatch& b, int k) {
        return Painted(pixels, colour, [&](int p, int c) { return b.image(k)[c * plane + p]; });
      };
      const PaintedPart upsampled = Painted(pixels, colour, [&](int p, int c) { return Upsampled(given, high, p, c); });
      const double t = TrainedPosePatternScore(
          pattern, part, Painted(pixels, colour, [&](int p, int c) { return render.at(p % high, p / high, c); }));
      const double g = TrainedPosePatternScore(pattern, part, upsampled);
      double d = 0, d_any = 0, d_scale = 0, log_period = 0, u = 0;
      for (int k = 0; k < drawn.batch; ++k) {
        const PaintedPart painted = sample(drawn, k);
        d += TrainedPosePatternScore(pattern, part, painted) / drawn.batch;
        d_any += AnyPosePatternScore(pattern, part, painted) / drawn.batch;
        const ScaleFit fit = AnyScalePatternFit(pattern, part, painted);
        d_scale += fit.score / drawn.batch;
        log_period += std::log(fit.period) / drawn.batch;
      }
      for (int k = 0; k < unworded.batch; ++k) u += TrainedPosePatternScore(pattern, part, sample(unworded, k)) / unworded.batch;
      result.truth += t;
      result.given += g;
      result.drawn += d;
      result.unworded += u;
      result.given_any_pose += AnyPosePatternScore(pattern, part, upsampled);
      result.drawn_any_pose += d_any;
      result.drawn_any_scale += d_scale;
      log_periods += log_period;
      if (camera.radius < middle_radius) {
        near_log_periods += log_period, ++result.near_renders;
      } else {
        far_log_periods += log_period, ++result.far_renders;
      }
      given_log_periods += std::log(AnyScalePatternFit(pattern, part, upsampled).period);
      auto& cell = result.by_part[std::find(parts.begin(), parts.end(), truth.part) - parts.begin()];
      cell[0] += 1, cell[1] += d, cell[2] += g;
      ++result.renders;
      if (o.progress) o.progress(int(results.size() - 1) * o.renders_per_pattern + result.renders, 3 * o.renders_per_pattern);
    }
    for (double* v : {&result.truth, &result.given, &result.drawn, &result.unworded, &result.given_any_pose,
                      &result.drawn_any_pose, &result.drawn_any_scale})
      *v /= result.renders;
    result.drawn_period = std::exp(log_periods / result.renders);
    result.given_period = std::exp(given_log_periods / result.renders);
    if (result.near_renders) result.drawn_period_near = std::exp(near_log_periods / result.near_renders);
    if (result.far_renders) result.drawn_period_far = std::exp(far_log_periods / result.far_renders);
  }
  return results;
}

std::string PatternDrawingTable(const std::vector<PatternDrawing>& results) {
  const auto& parts = SemanticPartNames();
  std::string md =
      "Drawing: the pattern score of stage-2 samples over the true low-resolution image (1 = the "
      "training pattern, 0 = none of it), on the painted part's pixels:\n\n"
      "| pattern | renders | true render | given image, upsampled | drawn | drawn without the pattern word | "
      "given, any pose | drawn, any pose | drawn, any scale | its period (× trained) | given image's period | "
      "its period, nearer / farther views (renders) |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  auto period = [](double p) { return p > 0 ? absl::StrFormat("%.2f", p) : std::string("-"); };
  for (const PatternDrawing& r : results)
    absl::StrAppend(&md, absl::StrFormat("| %s | %d | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.2f | %.2f | %s / %s (%d / %d) |\n",
                                         r.pattern, r.renders, r.truth, r.given, r.drawn, r.unworded, r.given_any_pose,
                                         r.drawn_any_pose, r.drawn_any_scale, r.drawn_period, r.given_period,
                                         period(r.drawn_period_near), period(r.drawn_period_far), r.near_renders,
                                         r.far_renders));
  md += "\nDrawn / given image by part (renders):\n\n| pattern |";
  for (const std::string& p : parts) absl::StrAppend(&md, " ", p, " |");
  md += "\n|---|";
  for (size_t p = 0; p < parts.size(); ++p) md += "---|";
  md += "\n";
  for (const PatternDrawing& r : results) {
    absl::StrAppend(&md, "| ", r.pattern, " |");
    for (const auto& [n, d, g] : r.by_part)
      absl::StrAppend(&md, n ? absl::StrFormat(" %.2f / %.2f (%d) |", d / n, g / n, int(n)) : std::string(" - |"));
    md += "\n";
  }
  return md;
}

}  // namespace pb
