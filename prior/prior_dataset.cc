#include "prior/prior_dataset.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <set>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "common/rng.h"
#include "renderer/rasterizer.h"
#include "renderer/shading.h"

namespace pb {
namespace {

constexpr Vec3 kHighlight{0.8f, 1.0f, 0.0f};  // ModelConfig::highlight
constexpr Vec3 kGray{0.71f, 0.71f, 0.71f};      // ModelConfig::gray

float Frac(float x) { return x - std::floor(x); }

Vec3 HsvToRgb(float h, float s, float v) {
  const float c = v * s, hp = h / 60.f, x = c * (1 - std::fabs(std::fmod(hp, 2.f) - 1)), m = v - c;
  Vec3 rgb{0, 0, 0};
  if (hp < 1) rgb = {c, x, 0};
  else if (hp < 2) rgb = {x, c, 0};
  else if (hp < 3) rgb = {0, c, x};
  else if (hp < 4) rgb = {0, x, c};
  else if (hp < 5) rgb = {x, 0, c};
  else rgb = {c, 0, x};
  return rgb + Vec3{m, m, m};
}

Vec3 Clamp01(Vec3 c) {
  return {std::clamp(c.x, 0.f, 1.f), std::clamp(c.y, 0.f, 1.f), std::clamp(c.z, 0.f, 1.f)};
}

}  // namespace

const std::vector<std::string>& StyleColourNames() {
  static const std::vector<std::string> names = {"red", "green", "blue", "purple", "orange", "black"};
  return names;
}

Vec3 StyleColourRgb(const std::string& name) {
  static const std::vector<std::pair<std::string, Vec3>> kColours = {
      {"red", {0.9f, 0.1f, 0.1f}},    {"green", {0.1f, 0.7f, 0.2f}},  {"blue", {0.1f, 0.3f, 0.9f}},
      {"purple", {0.5f, 0.2f, 0.7f}}, {"orange", {1.0f, 0.5f, 0.0f}}, {"black", {0.0f, 0.0f, 0.0f}}};
  for (const auto& [n, c] : kColours)
    if (n == name) return c;
  return kGray;
}

const std::vector<std::string>& PatternWords() {
  static const std::vector<std::string> words = {"", "striped", "dotted", "checkered"};
  return words;
}

const std::vector<std::string>& SemanticPartNames() {
  static const std::vector<std::string> names = {"body", "head", "legs", "tail"};
  return names;
}

std::string StyleWords(const std::string& colour, Pattern pattern) {
  const std::string& word = PatternWords()[int(pattern)];
  return word.empty() ? colour : absl::StrCat(colour, " ", word);
}

absl::Status ParseStyle(const std::string& style, std::string* colour, Pattern* pattern) {
  const std::vector<std::string> words = absl::StrSplit(style, ' ', absl::SkipEmpty());
  if (words.empty() || words.size() > 2)
    return absl::InvalidArgumentError(absl::StrCat("style \"", style, "\": expected \"COLOUR [PATTERN]\""));
  const auto& colours = StyleColourNames();
  if (std::find(colours.begin(), colours.end(), words[0]) == colours.end())
    return absl::InvalidArgumentError(absl::StrCat("style \"", style, "\": unknown colour \"", words[0],
                                                   "\"; known: ", absl::StrJoin(colours, ", ")));
  *colour = words[0];
  *pattern = Pattern::kSolid;
  if (words.size() == 2) {
    const auto& patterns = PatternWords();
    const auto it = std::find(patterns.begin() + 1, patterns.end(), words[1]);
    if (it == patterns.end())
      return absl::InvalidArgumentError(absl::StrCat("style \"", style, "\": unknown pattern \"", words[1],
                                                     "\"; known: striped, dotted, checkered"));
    *pattern = Pattern(it - patterns.begin());
  }
  return absl::OkStatus();
}

std::string Caption(const PaintSpec& spec) {
  switch (spec.look) {
    case Look::kTexture:
      return absl::StrCat("a 3d render of a gray creature with ", StyleWords(spec.colour, spec.pattern), " ",
                          spec.part);
    case Look::kLocalization:
      return absl::StrCat("a 3d render of a gray creature with yellow ", spec.part);
    case Look::kBackground:
      return absl::StrCat("a 3d render of a creature with yellow ", spec.part);
  }
  return "";
}

absl::StatusOr<PartFrame> FindPart(const Mesh& mesh, const std::string& part) {
  PartFrame frame;
  for (size_t l = 0; l < mesh.label_names.size(); ++l) {
    const std::string& name = mesh.label_names[l];
    if (name == part || (part == "legs" && absl::StartsWith(name, "leg_"))) frame.labels.push_back(int(l));
  }
  if (frame.labels.empty() || mesh.face_labels.size() != mesh.faces.size())
    return absl::InvalidArgumentError(absl::StrCat("mesh ", mesh.source, " has no part \"", part,
                                                   "\"; parts: ", absl::StrJoin(SemanticPartNames(), ", ")));
  // Area-weighted centre and covariance of the part's face centroids; the principal axis by
  // power iteration (the parts are elongated, so it converges fast).
  double area = 0;
  Vec3 centre{0, 0, 0};
  std::vector<std::pair<Vec3, float>> samples;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    if (!InPart(frame, mesh.face_labels[f])) continue;
    const Tri& t = mesh.faces[f];
    const Vec3 c = (mesh.positions[t[0]] + mesh.positions[t[1]] + mesh.positions[t[2]]) / 3.f;
    const float a = FaceArea(mesh, f);
    samples.push_back({c, a});
    centre = centre + c * a;
    area += a;
  }
  centre = centre / float(area);
  double cov[3][3] = {};
  for (const auto& [c, a] : samples) {
    const float d[3] = {c.x - centre.x, c.y - centre.y, c.z - centre.z};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) cov[i][j] += a * d[i] * d[j];
  }
  double v[3] = {0.3, 0.5, 0.8};
  for (int it = 0; it < 64; ++it) {
    double w[3] = {};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) w[i] += cov[i][j] * v[j];
    const double n = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    if (n < 1e-20) break;
    for (int i = 0; i < 3; ++i) v[i] = w[i] / n;
  }
  // A fixed sign: the largest component positive.
  int big = 0;
  for (int i = 1; i < 3; ++i)
    if (std::fabs(v[i]) > std::fabs(v[big])) big = i;
  const float sign = v[big] < 0 ? -1.f : 1.f;
  frame.centre = centre;
  frame.axis = Normalize(Vec3{float(v[0]) * sign, float(v[1]) * sign, float(v[2]) * sign});
  return frame;
}

bool InPart(const PartFrame& part, int label) {
  return std::find(part.labels.begin(), part.labels.end(), label) != part.labels.end();
}

float PatternValue(Pattern pattern, const PartFrame& part, Vec3 p, Vec3 phase) {
  const Vec3 d = p - part.centre;
  switch (pattern) {
    case Pattern::kSolid:
      return 1;
    case Pattern::kStriped:
      return Frac(Dot(d, part.axis) / kStripePeriod + phase.x) < 0.5f ? 1.f : 0.f;
    case Pattern::kDotted: {
      const Vec3 q{Frac(d.x / kDotSpacing + phase.x) - 0.5f, Frac(d.y / kDotSpacing + phase.y) - 0.5f,
                   Frac(d.z / kDotSpacing + phase.z) - 0.5f};
      return Length(q) * kDotSpacing < kDotRadius ? 0.f : 1.f;  // white dots on the colour
    }
    case Pattern::kCheckered: {
      const int64_t k = int64_t(std::floor(d.x / kCheckerCell + 2 * phase.x)) +
                        int64_t(std::floor(d.y / kCheckerCell + 2 * phase.y)) +
                        int64_t(std::floor(d.z / kCheckerCell + 2 * phase.z));
      return (k & 1) == 0 ? 1.f : 0.f;
    }
  }
  return 1;
}

Vec3 CreatureBaseColour(uint64_t mesh_seed, int label) {
  Rng rng(mesh_seed * 7919 + 17);
  // Hues outside 35..85 degrees, so the base never reads as the highlight yellow.
  float hue = float(rng.Uniform(0, 310));
  if (hue >= 35) hue += 50;
  const float sat = float(rng.Uniform(0.35, 0.8)), val = float(rng.Uniform(0.35, 0.85));
  const Vec3 base = HsvToRgb(hue, sat, val);
  // Legs a shade darker than body, head and tail.
  const bool leg = label >= 2 && label <= 5;
  return leg ? base * 0.8f : base;
}

absl::StatusOr<Mesh> NormalizedCreature(uint64_t mesh_seed) {
  ASSIGN_OR_RETURN(Mesh mesh, LoadMesh(absl::StrCat("builtin:creature?seed=", mesh_seed)));
  NormalizeMesh(mesh);
  ComputeNormals(mesh);
  return mesh;
}

absl::StatusOr<Image> RenderPainted(const Mesh& mesh, uint64_t mesh_seed, const Camera& camera,
                                    const PaintSpec& spec, int resolution) {
  ASSIGN_OR_RETURN(const PartFrame part, FindPart(mesh, spec.part));
  RasterOptions ro;
  ro.threads = 1;
  const RasterBuffers rb = Rasterize(mesh, camera, resolution, resolution, ro);
  const Vec3 style = StyleColourRgb(spec.colour);
  Image image(resolution, resolution, 3, 1.f);
  for (int i = 0; i < resolution * resolution; ++i) {
    const int f = rb.face[i];
    if (f < 0) continue;
    const int label = mesh.face_labels[f];
    const bool in_part = InPart(part, label);
    Vec3 c;
    switch (spec.look) {
      case Look::kTexture: {
        const float v = in_part ? PatternValue(spec.pattern, part, rb.point[i], spec.phase) : 0.f;
        c = in_part ? style * v + kPatternSecondColour * (1 - v) : kGray;
        break;
      }
      case Look::kLocalization:
        c = Clamp01((in_part ? kHighlight : kGray) * ShLight(rb.normal[i]));
        break;
      case Look::kBackground:
        c = in_part ? kHighlight : CreatureBaseColour(mesh_seed, label);
        break;
    }
    image.data[size_t(i) * 3 + 0] = c.x;
    image.data[size_t(i) * 3 + 1] = c.y;
    image.data[size_t(i) * 3 + 2] = c.z;
  }
  return image;
}

ImageBatch BoxDownsampled(const Image& hwc, int factor, int copies) {
  const int r = hwc.width / factor;
  ImageBatch out(copies, 3, r, r);
  for (int c = 0; c < 3; ++c)
    for (int y = 0; y < r; ++y)
      for (int x = 0; x < r; ++x) {
        float sum = 0;
        for (int k = 0; k < factor * factor; ++k) sum += hwc.at(x * factor + k % factor, y * factor + k / factor, c);
        out.data[(size_t(c) * r + y) * r + x] = sum / float(factor * factor);
      }
  for (int v = 1; v < copies; ++v) std::copy_n(out.image(0), out.image_size(), out.image(v));
  return out;
}

absl::StatusOr<PriorDataset> MakePriorDataset(const PriorDatasetOptions& o) {
  if (o.examples < 1 || o.resolution < 4 || o.mesh_seeds < 1)
    return absl::InvalidArgumentError("prior dataset: examples, resolution and mesh_seeds must be positive");
  if (uint64_t(o.mesh_seeds) > kHeldOutMeshSeedBase)
    return absl::InvalidArgumentError("prior dataset: mesh_seeds reaches the held-out seeds");
  const std::set<std::string> held_out(o.held_out_captions.begin(), o.held_out_captions.end());
  std::vector<Mesh> meshes(o.mesh_seeds);
  for (int s = 0; s < o.mesh_seeds; ++s) {
    ASSIGN_OR_RETURN(meshes[s], NormalizedCreature(uint64_t(s)));
  }
  PriorDataset data;
  data.resolution = o.resolution;
  const size_t image_bytes = size_t(o.resolution) * o.resolution * 3;
  data.pixels.assign(size_t(o.examples) * image_bytes, 255);
  data.captions.resize(o.examples);
  const auto& parts = SemanticPartNames();
  const auto& colours = StyleColourNames();
  std::atomic<int> next{0};
  std::atomic<bool> failed{false};
  absl::Status error;
  std::mutex error_mu;
  auto work = [&] {
    for (int i = next++; i < o.examples && !failed; i = next++) {
      Rng rng(o.seed * 1'000'003 + uint64_t(i));
      const int mesh_seed = rng.UniformInt(0, o.mesh_seeds - 1);
      PaintSpec spec;
      const double u = rng.Uniform();
      spec.look = u < o.texture_fraction                             ? Look::kTexture
                  : u < o.texture_fraction + o.localization_fraction ? Look::kLocalization
                                                                     : Look::kBackground;
      do {
        spec.part = parts[rng.UniformInt(0, int(parts.size()) - 1)];
        spec.colour = colours[rng.UniformInt(0, int(colours.size()) - 1)];
        spec.pattern = Pattern(rng.UniformInt(0, 3));
      } while (spec.look == Look::kTexture && held_out.count(Caption(spec)));
      const Camera camera = SampleCameras(CameraSampling{}, rng.Next(), 1)[0];
      auto image = RenderPainted(meshes[mesh_seed], uint64_t(mesh_seed), camera, spec, o.resolution);
      if (!image.ok()) {
        std::lock_guard<std::mutex> lock(error_mu);
        error = image.status();
        failed = true;
        return;
      }
      uint8_t* out = data.pixels.data() + size_t(i) * image_bytes;
      for (size_t k = 0; k < image_bytes; ++k)
        out[k] = uint8_t(std::lround(std::clamp(image->data[k], 0.f, 1.f) * 255.f));
      data.captions[i] = Caption(spec);
    }
  };
  const int threads = o.threads > 0 ? o.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(work);
  for (auto& t : pool) t.join();
  if (failed) return error;
  return data;
}

}  // namespace pb
