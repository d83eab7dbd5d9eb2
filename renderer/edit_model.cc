#include "renderer/edit_model.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <mutex>
#include <sstream>
#include <thread>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/exception_guard.h"
#include "renderer/neural_field.h"
#include "renderer/rasterizer.h"
#include "renderer/shading.h"
#include "renderer/texel_map.h"

namespace pb {
namespace {

// Debian's torch starts with one intra-op thread; use the cores unless told otherwise. The
// setting is per calling thread (OpenMP), and a renderer service calls from many gRPC threads,
// so every entry point sets it: the same thread count gives the same float reductions.
void UseIntraOpThreads(const ModelConfig& config) {
  const int want = config.threads > 0 ? config.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  if (at::get_num_threads() != want) at::set_num_threads(want);
}

constexpr int64_t kBakeChunk = 1 << 16;

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// torch's global RNG seeds the fields; serialize model creation so concurrent edits stay exact.
std::mutex& CreationMutex() {
  static std::mutex m;
  return m;
}

absl::Status ValidateField(const FieldConfig& f, const char* name) {
  if (f.encoding == FieldEncoding::kHashGrid) {
    const HashGridConfig& h = f.hashgrid;
    const int fl = h.features_per_level;
    if (h.levels < 1 || h.levels > 32 || !(fl == 1 || fl == 2 || fl == 4 || fl == 8))
      return absl::InvalidArgumentError(
          absl::StrCat(name, ".hashgrid: levels must be in [1, 32], features_per_level 1, 2, 4 or 8"));
    if (h.log2_table_size < 4 || h.log2_table_size > 24)
      return absl::InvalidArgumentError(absl::StrCat(name, ".hashgrid.log2_table_size must be in [4, 24]"));
    if (h.base_resolution < 1 || h.finest_resolution < h.base_resolution || h.finest_resolution > (1 << 20))
      return absl::InvalidArgumentError(
          absl::StrCat(name, ".hashgrid: need 1 <= base_resolution <= finest_resolution <= 2^20"));
    if (h.width < 1 || h.depth < 0)
      return absl::InvalidArgumentError(absl::StrCat(name, ".hashgrid: width must be >= 1, depth >= 0"));
    return absl::OkStatus();
  }
  if (f.fourier_features < 1 || f.width < 1 || f.depth < 0)
    return absl::InvalidArgumentError(absl::StrCat(name, ": fourier_features and width must be >= 1, depth >= 0"));
  if (!(f.sigma > 0) || !std::isfinite(f.sigma))
    return absl::InvalidArgumentError(absl::StrCat(name, ".sigma must be a positive number"));
  return absl::OkStatus();
}

// The cube a hash grid spans: the mesh's bounding box, squared up and padded by 2%.
FieldDomain DomainOf(const Mesh& mesh) {
  Vec3 lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
  for (const Vec3& p : mesh.positions) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  }
  const float size = std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z, 1e-6f}) * 1.02f;
  const Vec3 centre = (lo + hi) * 0.5f;
  return {centre - Vec3{size, size, size} * 0.5f, size};
}

// Instant-NGP's Adam for hash tables: beta2 0.99 and eps 1e-15, since a table entry's gradient is
// sparse and a larger eps would damp the entries few points touch.
torch::optim::AdamOptions AdamFor(const FieldConfig& field, double learning_rate) {
  auto options = torch::optim::AdamOptions(learning_rate);
  if (field.encoding == FieldEncoding::kHashGrid) options.betas({0.9, 0.99}).eps(1e-15);
  return options;
}

absl::Status ValidateConfig(const ModelConfig& c) {
  RETURN_IF_ERROR(ValidateField(c.localization, "localization"));
  RETURN_IF_ERROR(ValidateField(c.texture, "texture"));
  RETURN_IF_ERROR(ValidateField(c.background, "background"));
  if (c.stage_resolutions.empty()) return absl::InvalidArgumentError("stage_resolutions: at least one stage");
  const int top = c.stage_resolutions.back();
  for (size_t i = 0; i < c.stage_resolutions.size(); ++i) {
    const int r = c.stage_resolutions[i];
    if (r < 4 || r > 4096)
      return absl::InvalidArgumentError(absl::StrCat("stage_resolutions[", i, "] = ", r, ": must be in [4, 4096]"));
    if (i > 0 && r <= c.stage_resolutions[i - 1])
      return absl::InvalidArgumentError("stage_resolutions must be strictly ascending");
    if (top % r != 0)
      return absl::InvalidArgumentError(
          absl::StrCat("stage_resolutions[", i, "] = ", r, " must divide the highest resolution ", top));
  }
  if (c.chunk_points != 0 && (c.chunk_points < 256 || c.chunk_points > (1 << 26)))
    return absl::InvalidArgumentError("chunk_points must be 0 (automatic) or in [256, 2^26]");
  if (c.supersample < 1 || c.supersample > 8) return absl::InvalidArgumentError("supersample must be in [1, 8]");
  if (c.texture_resolution < 8 || c.texture_resolution > 8192)
    return absl::InvalidArgumentError("texture_resolution must be in [8, 8192]");
  if (!(c.learning_rate > 0) || !std::isfinite(c.learning_rate))
    return absl::InvalidArgumentError("learning_rate must be a positive number");
  return absl::OkStatus();
}

bool UvsUsable(const Mesh& mesh) {
  if (!mesh.has_uvs()) return false;
  for (const Vec2& uv : mesh.uvs)
    if (!(uv.x >= 0 && uv.x <= 1 && uv.y >= 0 && uv.y <= 1)) return false;
  return !UvTrianglesOverlap(mesh);
}

torch::Tensor Colour(Vec3 c) { return torch::tensor({c.x, c.y, c.z}, torch::kFloat32).view({1, 3}); }

// Bilinear sample with wrap-around, for resampling the mesh's own texture.
Vec3 SampleWrapped(const Image& img, Vec2 uv) {
  const float x = (uv.x - std::floor(uv.x)) * img.width - 0.5f;
  const float y = (1.f - (uv.y - std::floor(uv.y))) * img.height - 0.5f;
  const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
  const float fx = x - x0, fy = y - y0;
  auto px = [&](int xi, int yi, int c) {
    xi = ((xi % img.width) + img.width) % img.width;
    yi = ((yi % img.height) + img.height) % img.height;
    return img.at(xi, yi, std::min(c, img.channels - 1));
  };
  float out[3];
  for (int c = 0; c < 3; ++c)
    out[c] = (1 - fy) * ((1 - fx) * px(x0, y0, c) + fx * px(x0 + 1, y0, c)) +
             fy * ((1 - fx) * px(x0, y0 + 1, c) + fx * px(x0 + 1, y0 + 1, c));
  return {out[0], out[1], out[2]};
}

ImageBatch ToImageBatch(const torch::Tensor& t) {
  const torch::Tensor c = t.detach().contiguous();
  ImageBatch out(int(c.size(0)), int(c.size(1)), int(c.size(2)), int(c.size(3)));
  std::memcpy(out.data.data(), c.data_ptr<float>(), out.data.size() * sizeof(float));
  return out;
}

// The pixels of a Render that show the object, and where the fields are sampled for them.
struct VisiblePixels {
  std::vector<int64_t> pixel;   // b*R*R + row*R + col
  std::vector<float> points;    // surface mode: 3 per pixel
  std::vector<float> light;     // 1 per pixel, SH lighting from the camera-space normal
  std::vector<int64_t> corner;  // texel mode: 4 mapped-texel indices per pixel
  std::vector<float> weight;    // texel mode: 4 bilinear weights per pixel
};

// A tensor with its own copy of `v`'s elements.
template <typename T>
torch::Tensor FromVector(std::vector<T>& v, std::vector<int64_t> shape, c10::ScalarType type) {
  return torch::from_blob(v.data(), shape, type).clone();
}

}  // namespace

const char* BranchName(int branch) {
  static const char* kNames[kNumBranches] = {"localization", "texture", "background"};
  return branch >= 0 && branch < kNumBranches ? kNames[branch] : "unknown";
}

struct EditModel::Impl {
  ModelConfig config;
  Mesh source;  // normalized, original UVs and texture
  Mesh mesh;    // normalized, atlased
  Similarity normalization;
  AtlasStats atlas_stats;
  NeuralField loc{nullptr}, tex{nullptr}, bg{nullptr};
  std::unique_ptr<torch::optim::Adam> opt_loc, opt_tex, opt_bg;
  int step = 0;
  ModelTimings timings;

  std::array<std::vector<torch::Tensor>, kNumBranches> pending;  // graph of the last Render
  bool has_pending = false;
  // The last Render's field evaluation: its points, the branch colours per point as leaves the
  // images' graph starts from, and (when one chunk held every point) that chunk's own graph.
  torch::Tensor field_points;
  std::array<torch::Tensor, kNumBranches> colour_leaves, kept_colours;
  std::vector<int> coverage;

  std::unique_ptr<TexelMap> texel_map;  // texel mode only
  torch::Tensor texel_points;           // [M,3]

  absl::Status Backprop(const BranchImages& gradients);

  // Render's three parts: the visible pixels of every view (and `coverage`), their branch
  // colours from the fields, and the branch images at every stage resolution (kept pending).
  absl::StatusOr<VisiblePixels> RasterizeViews(const std::vector<Camera>& cameras, int R);
  absl::Status AddTexelCorners(Vec2 uv, VisiblePixels& v) const;
  std::array<torch::Tensor, kNumBranches> PixelColours(VisiblePixels& v);
  BranchImages CompositeImages(const std::array<torch::Tensor, kNumBranches>& colours,
                               const torch::Tensor& pix, int B, int R);

  // The branch colours at `points`, chunk_points at a time. One chunk keeps its graph; more are
  // evaluated without one and recomputed chunk by chunk in Backprop, so no more than one
  // chunk's activations are alive at once. Returns the leaves the images are built from.
  std::array<torch::Tensor, kNumBranches> EvaluateColours(const torch::Tensor& points) {
    const int64_t n = points.size(0), chunk = ChunkPoints(config);
    field_points = points;
    if (n <= chunk) {
      kept_colours = Composite(Evaluate(points));
    } else {
      torch::NoGradGuard no_grad;
      std::array<std::vector<torch::Tensor>, kNumBranches> parts;
      for (int64_t begin = 0; begin < n; begin += chunk) {
        const auto c = Composite(Evaluate(points.narrow(0, begin, std::min(chunk, n - begin))));
        for (int br = 0; br < kNumBranches; ++br)
          if (c[br].defined()) parts[br].push_back(c[br]);
      }
      for (int br = 0; br < kNumBranches; ++br) kept_colours[br] = parts[br].empty() ? torch::Tensor() : torch::cat(parts[br]);
    }
    for (int br = 0; br < kNumBranches; ++br)
      colour_leaves[br] = kept_colours[br].defined() ? kept_colours[br].detach().requires_grad_(true) : torch::Tensor();
    if (n > chunk) kept_colours = {};
    return colour_leaves;
  }

  // d loss / d colour per point (from the images' graph) through the fields, chunk by chunk.
  void BackpropFields(const std::array<torch::Tensor, kNumBranches>& colour_grads) {
    const int64_t n = field_points.size(0), chunk = ChunkPoints(config);
    for (int64_t begin = 0; begin < n; begin += chunk) {
      const int64_t count = std::min(chunk, n - begin);
      const auto colours = n <= chunk ? kept_colours : Composite(Evaluate(field_points.narrow(0, begin, count)));
      std::vector<torch::Tensor> outputs, grads;
      for (int br = 0; br < kNumBranches; ++br) {
        if (!colour_grads[br].defined() || !colours[br].defined() || !colours[br].requires_grad()) continue;
        outputs.push_back(colours[br]);
        grads.push_back(colour_grads[br].narrow(0, begin, count));
      }
      if (!outputs.empty()) torch::autograd::backward(outputs, grads);
    }
  }

  void ClearPending() {
    for (auto& p : pending) p.clear();
    has_pending = false;
    field_points = torch::Tensor();
    colour_leaves = kept_colours = {};
  }

  // Names and shapes of every parameter and buffer: torch's archive loader would silently
  // adopt tensors of another shape, so checkpoints carry this and loading compares it.
  std::string Signature() const {
    std::ostringstream sig;
    const std::pair<const char*, const NeuralField*> fields[] = {{"loc", &loc}, {"tex", &tex}, {"bg", &bg}};
    for (const auto& [name, f] : fields) {
      for (const auto& p : (*f)->named_parameters()) sig << name << "." << p.key() << p.value().sizes() << ";";
      for (const auto& b : (*f)->named_buffers()) sig << name << "." << b.key() << b.value().sizes() << ";";
    }
    return sig.str();
  }

  std::vector<torch::Tensor> Parameters() const {
    std::vector<torch::Tensor> all;
    for (const NeuralField* f : {&loc, &tex, &bg})
      for (const auto& p : (*f)->parameters()) all.push_back(p);
    return all;
  }

  // Per-point field values: localization probability [N,1], texture [N,3], background [N,3].
  struct FieldValues {
    torch::Tensor p, tex, bg;
  };
  FieldValues Evaluate(const torch::Tensor& points) {
    FieldValues v;
    v.p = torch::softmax(loc->forward(points), 1).narrow(1, 0, 1);
    v.tex = ApplyActivation(tex->forward(points), config.texture.activation);
    if (!config.background_branch) return v;
    v.bg = config.background_from_texture ? v.tex
                                          : ApplyActivation(bg->forward(points), config.background.activation);
    return v;
  }

  // The unlit branch colours per point (texel-mode composites these per texel, as the authors).
  std::array<torch::Tensor, kNumBranches> Composite(const FieldValues& v) {
    const torch::Tensor yellow = Colour(config.highlight), gray = Colour(config.gray);
    std::array<torch::Tensor, kNumBranches> out;
    out[kLocalizationBranch] = v.p * yellow + (1 - v.p) * gray;
    switch (config.texture_masking) {
      case TextureMasking::kMasked:
        out[kTextureBranch] = v.p * v.tex + (1 - v.p) * gray;
        break;
      case TextureMasking::kMaskedDetached: {
        const torch::Tensor p = v.p.detach();
        out[kTextureBranch] = p * v.tex + (1 - p) * gray;
        break;
      }
      case TextureMasking::kUnmasked:
        out[kTextureBranch] = v.tex;
        break;
    }
    if (config.background_branch) out[kBackgroundBranch] = v.p * yellow + (1 - v.p) * v.bg;
    return out;
  }
};

EditModel::EditModel(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
EditModel::~EditModel() = default;

absl::StatusOr<std::unique_ptr<EditModel>> EditModel::Create(Mesh mesh, const ModelConfig& config) {
  // torch throws (bad sizes, out of memory): the edit gets a Status, the process lives on.
  return GuardExceptions("EditModel::Create", [&]() -> absl::StatusOr<std::unique_ptr<EditModel>> {
    RETURN_IF_ERROR(ValidateConfig(config));
    RETURN_IF_ERROR(ValidateMesh(mesh));
    auto impl = std::make_unique<Impl>();
    impl->config = config;
    impl->normalization = NormalizeMesh(mesh, config.normalize);
    if (mesh.normals.empty()) ComputeNormals(mesh);
    impl->source = mesh;
    const bool reatlas = config.atlas_mode == AtlasMode::kAlways ||
                         (config.atlas_mode == AtlasMode::kAuto && !UvsUsable(mesh));
    if (config.atlas_mode == AtlasMode::kNever && !mesh.has_uvs())
      return absl::InvalidArgumentError(absl::StrCat(mesh.source, ": mesh has no UVs and atlas_mode is never"));
    if (reatlas) {
      impl->atlas_stats = BuildUvAtlas(mesh, config.atlas);
    } else {
      impl->atlas_stats.charts = -1;  // the mesh's own UVs
    }
    impl->mesh = std::move(mesh);
    UseIntraOpThreads(config);

    {
      std::lock_guard<std::mutex> lock(CreationMutex());
      torch::manual_seed(config.seed);
      const FieldDomain domain = DomainOf(impl->mesh);
      impl->loc = NeuralField(config.localization, 2, domain);
      impl->tex = NeuralField(config.texture, 3, domain);
      impl->bg = NeuralField(config.background, 3, domain);
    }
    const double lr = config.learning_rate;
    impl->opt_loc = std::make_unique<torch::optim::Adam>(impl->loc->parameters(), AdamFor(config.localization, lr));
    impl->opt_tex = std::make_unique<torch::optim::Adam>(impl->tex->parameters(), AdamFor(config.texture, lr));
    impl->opt_bg = std::make_unique<torch::optim::Adam>(impl->bg->parameters(), AdamFor(config.background, lr));

    if (config.sampling == SamplingMode::kTexel) {
      impl->texel_map = std::make_unique<TexelMap>(BuildTexelMap(impl->mesh, config.texture_resolution));
      const TexelMap& tm = *impl->texel_map;
      impl->texel_points = torch::empty({tm.size(), 3});
      std::memcpy(impl->texel_points.data_ptr<float>(), tm.point.data(), sizeof(float) * 3 * tm.size());
    }
    return std::unique_ptr<EditModel>(new EditModel(std::move(impl)));
  });
}

absl::StatusOr<BranchImages> EditModel::Render(const std::vector<Camera>& cameras) {
  // torch throws (bad sizes, out of memory): the edit gets a Status, the process lives on.
  return GuardExceptions("Render", [&]() -> absl::StatusOr<BranchImages> {
    UseIntraOpThreads(impl_->config);
    Impl& m = *impl_;
    if (cameras.empty()) return absl::InvalidArgumentError("Render: no cameras");
    const int B = int(cameras.size());
    const int R = m.config.stage_resolutions.back() * m.config.supersample;
    const auto t_raster = std::chrono::steady_clock::now();
    ASSIGN_OR_RETURN(VisiblePixels visible, m.RasterizeViews(cameras, R));
    m.timings.rasterize += SecondsSince(t_raster);
    const auto t_forward = std::chrono::steady_clock::now();
    const int64_t N = int64_t(visible.pixel.size());
    if (N == 0) return absl::FailedPreconditionError("Render: the object is not visible from any camera");
    const torch::Tensor pix = FromVector(visible.pixel, {N}, torch::kInt64);
    BranchImages out = m.CompositeImages(m.PixelColours(visible), pix, B, R);
    m.timings.forward += SecondsSince(t_forward);
    return out;
  });
}

absl::StatusOr<VisiblePixels> EditModel::Impl::RasterizeViews(const std::vector<Camera>& cameras, int R) {
  const int B = int(cameras.size());
  const bool texel = config.sampling == SamplingMode::kTexel;
  VisiblePixels v;
  coverage.assign(B, 0);
  RasterOptions ro;
  ro.threads = config.threads;
  for (int b = 0; b < B; ++b) {
    const RasterBuffers rb = Rasterize(mesh, cameras[b], R, R, ro);
    for (int i = 0; i < R * R; ++i) {
      const int f = rb.face[i];
      if (f < 0) continue;
      ++coverage[b];
      v.pixel.push_back(int64_t(b) * R * R + i);
      const Vec3 n = rb.normal[i];
      v.light.push_back(ShLight(n));
      if (!texel) {
        v.points.insert(v.points.end(), {rb.point[i].x, rb.point[i].y, rb.point[i].z});
        continue;
      }
      const float* bc = &rb.bary[size_t(i) * 3];
      Vec2 uv{0, 0};
      for (int k = 0; k < 3; ++k) uv = uv + mesh.uvs[mesh.face_uvs[f][k]] * bc[k];
      RETURN_IF_ERROR(AddTexelCorners(uv, v));
    }
  }
  return v;
}

absl::Status EditModel::Impl::AddTexelCorners(Vec2 uv, VisiblePixels& v) const {
  const int RT = texel_map->resolution;
  const float x = uv.x * RT - 0.5f, y = (1.f - uv.y) * RT - 0.5f;
  const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
  const float fx = x - x0, fy = y - y0;
  const int xs[4] = {x0, x0 + 1, x0, x0 + 1}, ys[4] = {y0, y0, y0 + 1, y0 + 1};
  float w[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  int64_t idx[4];
  float total = 0;
  for (int k = 0; k < 4; ++k) {
    const int cx = std::clamp(xs[k], 0, RT - 1), cy = std::clamp(ys[k], 0, RT - 1);
    idx[k] = texel_map->lookup[size_t(cy) * RT + cx];
    if (idx[k] < 0) w[k] = 0;
    total += w[k];
  }
  // The texel map's gutter makes every neighbour mapped; guard anyway.
  int64_t fallback = -1;
  for (int k = 0; k < 4; ++k)
    if (idx[k] >= 0) fallback = idx[k];
  if (fallback < 0) return absl::InternalError("texel map: pixel samples an unmapped texel block");
  for (int k = 0; k < 4; ++k) {
    v.corner.push_back(idx[k] >= 0 ? idx[k] : fallback);
    v.weight.push_back(total > 0 ? w[k] / total : 0.25f);
  }
  return absl::OkStatus();
}

std::array<torch::Tensor, kNumBranches> EditModel::Impl::PixelColours(VisiblePixels& v) {
  const int64_t N = int64_t(v.pixel.size());
  const torch::Tensor lit = FromVector(v.light, {N, 1}, torch::kFloat32);
  std::array<torch::Tensor, kNumBranches> colours;
  if (config.sampling != SamplingMode::kTexel) {
    colours = EvaluateColours(FromVector(v.points, {N, 3}, torch::kFloat32));
  } else {
    // Evaluate only the texels this step's pixels read: the same maps, a fraction of the work.
    const torch::Tensor corners = FromVector(v.corner, {N * 4}, torch::kInt64);
    auto [unique, inverse] = torch::_unique(corners, /*sorted=*/true, /*return_inverse=*/true);
    const auto texel_colours = EvaluateColours(texel_points.index_select(0, unique));
    const torch::Tensor w = FromVector(v.weight, {N, 4, 1}, torch::kFloat32);
    for (int br = 0; br < kNumBranches; ++br) {
      if (!texel_colours[br].defined()) continue;
      colours[br] = (texel_colours[br].index_select(0, inverse).view({N, 4, 3}) * w).sum(1);
    }
  }
  if (config.shade_localization)
    colours[kLocalizationBranch] = (colours[kLocalizationBranch].clamp(0, 1) * lit).clamp(0, 1);
  return colours;
}

BranchImages EditModel::Impl::CompositeImages(const std::array<torch::Tensor, kNumBranches>& colours,
                                              const torch::Tensor& pix, int B, int R) {
  const int top = config.stage_resolutions.back();
  BranchImages out;
  for (auto& p : pending) p.clear();
  has_pending = false;
  const int stages = int(config.stage_resolutions.size());
  for (int br = 0; br < kNumBranches; ++br) {
    if (!colours[br].defined()) continue;
    // White background, object pixels scattered in; index_copy keeps the graph to `colours`.
    torch::Tensor img = torch::ones({int64_t(B) * R * R, 3}).index_copy(0, pix, colours[br]);
    img = img.view({B, R, R, 3}).permute({0, 3, 1, 2});
    if (config.supersample > 1) img = torch::avg_pool2d(img, config.supersample);
    img = img.contiguous();
    pending[br].resize(stages);
    out.images[br].resize(stages);
    for (int s = stages - 1; s >= 0; --s) {
      const int factor = top / config.stage_resolutions[s];
      pending[br][s] = factor == 1 ? img : torch::avg_pool2d(img, factor);
      out.images[br][s] = ToImageBatch(pending[br][s]);
    }
  }
  has_pending = true;
  return out;
}

// Runs backward for `gradients` against the pending render; parameter .grad() holds the result.
absl::Status EditModel::Impl::Backprop(const BranchImages& gradients) {
  if (!has_pending) return absl::FailedPreconditionError("no Render to backpropagate through");
  std::vector<torch::Tensor> outputs, grads;
  for (int br = 0; br < kNumBranches; ++br) {
    const auto& g = gradients.images[br];
    if (g.empty()) continue;
    if (g.size() != pending[br].size())
      return absl::InvalidArgumentError(absl::StrCat("gradient ", BranchName(br), " has ", g.size(),
                                                     " stages, the render has ", pending[br].size()));
    for (size_t s = 0; s < g.size(); ++s) {
      if (g[s].data.empty()) continue;
      const torch::Tensor& out = pending[br][s];
      if (g[s].batch != out.size(0) || g[s].channels != 3 || g[s].height != out.size(2) || g[s].width != out.size(3))
        return absl::InvalidArgumentError(absl::StrCat(
            "gradient ", BranchName(br), "[stage ", s + 1, "]: expected [", out.size(0), ",3,", out.size(2), ",",
            out.size(3), "], got [", g[s].batch, ",", g[s].channels, ",", g[s].height, ",", g[s].width, "]"));
      if (g[s].data.size() != size_t(out.numel()))
        return absl::InvalidArgumentError(
            absl::StrCat("gradient ", BranchName(br), "[stage ", s + 1, "]: data size does not match its shape"));
      torch::Tensor gt = torch::from_blob(const_cast<float*>(g[s].data.data()), out.sizes(), torch::kFloat32);
      outputs.push_back(out);
      grads.push_back(torch::nan_to_num(gt, 0.0, 0.0, 0.0).clone());
    }
  }
  const auto t0 = std::chrono::steady_clock::now();
  for (torch::optim::Adam* o : {opt_loc.get(), opt_tex.get(), opt_bg.get()}) o->zero_grad();
  if (!outputs.empty()) {
    // Images -> per-point colours, then the colours through the fields one chunk at a time.
    std::vector<torch::Tensor> leaves;
    std::vector<int> branch_of;
    for (int br = 0; br < kNumBranches; ++br)
      if (colour_leaves[br].defined()) leaves.push_back(colour_leaves[br]), branch_of.push_back(br);
    const auto leaf_grads = torch::autograd::grad(outputs, leaves, grads, /*retain_graph=*/false,
                                                  /*create_graph=*/false, /*allow_unused=*/true);
    std::array<torch::Tensor, kNumBranches> colour_grads;
    for (size_t i = 0; i < leaves.size(); ++i) colour_grads[branch_of[i]] = leaf_grads[i];
    BackpropFields(colour_grads);
  }
  timings.backward += SecondsSince(t0);
  ClearPending();
  return absl::OkStatus();
}

absl::StatusOr<ApplyStats> EditModel::Apply(const BranchImages& gradients, const ApplyOptions& options) {
  // torch throws (bad sizes, out of memory): the edit gets a Status, the process lives on.
  return GuardExceptions("Apply", [&]() -> absl::StatusOr<ApplyStats> {
    Impl& m = *impl_;
    UseIntraOpThreads(m.config);
    RETURN_IF_ERROR(m.Backprop(gradients));
    ApplyStats stats;
    double sq = 0;
    for (const auto& p : m.Parameters())
      if (p.grad().defined()) sq += p.grad().pow(2).sum().item<double>();
    stats.grad_norm = std::sqrt(sq);
    const auto t0 = std::chrono::steady_clock::now();
    if (options.update_localization) m.opt_loc->step();
    if (options.update_texture) m.opt_tex->step();
    if (options.update_background && m.config.background_branch && !m.config.background_from_texture)
      m.opt_bg->step();
    m.timings.adam += SecondsSince(t0);
    stats.step = ++m.step;
    return stats;
  });
}

absl::StatusOr<std::vector<float>> EditModel::Backward(const BranchImages& gradients) {
  // torch throws (bad sizes, out of memory): the edit gets a Status, the process lives on.
  return GuardExceptions("Backward", [&]() -> absl::StatusOr<std::vector<float>> {
    UseIntraOpThreads(impl_->config);
    Impl& m = *impl_;
    RETURN_IF_ERROR(m.Backprop(gradients));
    std::vector<float> flat;
    for (const auto& p : m.Parameters()) {
      const torch::Tensor g = p.grad().defined() ? p.grad().contiguous() : torch::zeros_like(p);
      flat.insert(flat.end(), g.data_ptr<float>(), g.data_ptr<float>() + g.numel());
    }
    for (torch::optim::Adam* o : {m.opt_loc.get(), m.opt_tex.get(), m.opt_bg.get()}) o->zero_grad();
    return flat;
  });
}

std::vector<float> EditModel::FlatParameters() const {
  std::vector<float> flat;
  for (const auto& p : impl_->Parameters()) {
    const torch::Tensor c = p.detach().contiguous();
    flat.insert(flat.end(), c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
  }
  return flat;
}

absl::Status EditModel::SetFlatParameters(const std::vector<float>& values) {
  const auto params = impl_->Parameters();
  size_t n = 0;
  for (const auto& p : params) n += p.numel();
  if (values.size() != n)
    return absl::InvalidArgumentError(absl::StrCat("SetFlatParameters: ", values.size(), " values for ", n, " parameters"));
  torch::NoGradGuard no_grad;
  size_t offset = 0;
  for (const auto& p : params) {
    p.copy_(torch::from_blob(const_cast<float*>(values.data() + offset), p.sizes(), torch::kFloat32));
    offset += p.numel();
  }
  impl_->ClearPending();
  return absl::OkStatus();
}

absl::StatusOr<std::string> EditModel::SaveCheckpoint() const {
  const Impl& m = *impl_;
  try {
    torch::serialize::OutputArchive archive;
    const std::pair<const char*, const NeuralField*> fields[] = {{"localization", &m.loc}, {"texture", &m.tex},
                                                                 {"background", &m.bg}};
    for (const auto& [name, field] : fields) {
      torch::serialize::OutputArchive a;
      (*field)->save(a);
      archive.write(name, a);
    }
    const std::pair<const char*, torch::optim::Adam*> opts[] = {
        {"adam_localization", m.opt_loc.get()}, {"adam_texture", m.opt_tex.get()}, {"adam_background", m.opt_bg.get()}};
    for (const auto& [name, opt] : opts) {
      torch::serialize::OutputArchive a;
      opt->save(a);
      archive.write(name, a);
    }
    archive.write("step", torch::tensor(int64_t(m.step)));
    archive.write("signature", c10::IValue(m.Signature()));
    std::ostringstream os;
    archive.save_to(os);
    return os.str();
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("saving checkpoint: ", e.what_without_backtrace()));
  }
}

absl::Status EditModel::LoadCheckpoint(const std::string& bytes) {
  Impl& m = *impl_;
  try {
    torch::serialize::InputArchive archive;
    std::istringstream is(bytes);
    archive.load_from(is);
    c10::IValue signature;
    if (!archive.try_read("signature", signature) || !signature.isString())
      return absl::InvalidArgumentError("checkpoint has no model signature: not a paintbrush checkpoint");
    if (signature.toStringRef() != m.Signature())
      return absl::InvalidArgumentError(
          "checkpoint was saved from a model with other fields (encoding, width, depth, Fourier features or hash-grid sizes differ)");
    const std::pair<const char*, NeuralField*> fields[] = {{"localization", &m.loc}, {"texture", &m.tex},
                                                           {"background", &m.bg}};
    for (const auto& [name, field] : fields) {
      torch::serialize::InputArchive a;
      archive.read(name, a);
      (*field)->load(a);
    }
    const std::pair<const char*, torch::optim::Adam*> opts[] = {
        {"adam_localization", m.opt_loc.get()}, {"adam_texture", m.opt_tex.get()}, {"adam_background", m.opt_bg.get()}};
    for (const auto& [name, opt] : opts) {
      torch::serialize::InputArchive a;
      archive.read(name, a);
      opt->load(a);
    }
    torch::Tensor step;
    archive.read("step", step);
    m.step = int(step.item<int64_t>());
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("checkpoint does not match this model (architecture or file): ", e.what_without_backtrace()));
  }
  m.ClearPending();
  return absl::OkStatus();
}

EditModel::FieldSamples EditModel::EvaluateFields(const std::vector<Vec3>& points) {
  UseIntraOpThreads(impl_->config);
  torch::NoGradGuard no_grad;
  FieldSamples out;
  out.p.resize(points.size());
  out.texture.resize(points.size());
  out.background.resize(points.size());
  for (size_t begin = 0; begin < points.size(); begin += size_t(kBakeChunk)) {
    const int64_t n = std::min<int64_t>(kBakeChunk, int64_t(points.size() - begin));
    const torch::Tensor pts = torch::from_blob(const_cast<Vec3*>(points.data() + begin), {n, 3}, torch::kFloat32);
    const Impl::FieldValues v = impl_->Evaluate(pts);
    const torch::Tensor p = v.p.contiguous(), t = v.tex.contiguous();
    const torch::Tensor b = v.bg.defined() ? v.bg.contiguous() : t;
    std::copy_n(p.data_ptr<float>(), n, out.p.data() + begin);
    std::copy_n(t.data_ptr<float>(), 3 * n, &out.texture[begin].x);
    std::copy_n(b.data_ptr<float>(), 3 * n, &out.background[begin].x);
  }
  return out;
}

absl::StatusOr<TextureMaps> EditModel::BakeMaps(int resolution) {
  // torch throws (bad sizes, out of memory): the edit gets a Status, the process lives on.
  return GuardExceptions("BakeMaps", [&]() -> absl::StatusOr<TextureMaps> {
    UseIntraOpThreads(impl_->config);
    Impl& m = *impl_;
    if (resolution < 8 || resolution > 8192) return absl::InvalidArgumentError("BakeMaps: resolution must be in [8, 8192]");
    const TexelMap tm = BuildTexelMap(m.mesh, resolution);
    TextureMaps maps;
    maps.resolution = resolution;
    const Vec3 g = m.config.gray;
    maps.localization = Image(resolution, resolution, 1, 0.f);
    maps.texture = Image(resolution, resolution, 3);
    maps.background = Image(resolution, resolution, 3);
    maps.base = Image(resolution, resolution, 3);
    maps.coverage = Image(resolution, resolution, 1, 0.f);
    for (Image* img : {&maps.texture, &maps.background, &maps.base})
      for (size_t i = 0; i < img->data.size(); i += 3) img->data[i] = g.x, img->data[i + 1] = g.y, img->data[i + 2] = g.z;

    torch::NoGradGuard no_grad;
    for (int64_t begin = 0; begin < tm.size(); begin += kBakeChunk) {
      const int64_t n = std::min<int64_t>(kBakeChunk, tm.size() - begin);
      torch::Tensor pts = torch::from_blob(const_cast<Vec3*>(tm.point.data() + begin), {n, 3}, torch::kFloat32);
      const Impl::FieldValues v = m.Evaluate(pts);
      const torch::Tensor p = v.p.contiguous(), t = v.tex.contiguous();
      const torch::Tensor b = v.bg.defined() ? v.bg.contiguous() : t;
      const float *pp = p.data_ptr<float>(), *tp = t.data_ptr<float>(), *bp = b.data_ptr<float>();
      for (int64_t i = 0; i < n; ++i) {
        const int texel = tm.texel[begin + i];
        maps.localization.data[texel] = pp[i];
        maps.coverage.data[texel] = tm.inside[begin + i] ? 1.f : 0.5f;
        for (int c = 0; c < 3; ++c) {
          maps.texture.data[texel * 3 + c] = tp[i * 3 + c];
          maps.background.data[texel * 3 + c] = bp[i * 3 + c];
        }
      }
    }
    // The mesh's own texture, carried into the (possibly new) atlas through (face, barycentrics).
    const Mesh& src = m.source;
    const bool has_texture = src.base_color.has_value() && src.has_uvs();
    for (int i = 0; i < tm.size(); ++i) {
      Vec3 c = g;
      if (has_texture) {
        Vec2 uv{0, 0};
        for (int k = 0; k < 3; ++k) uv = uv + src.uvs[src.face_uvs[tm.face[i]][k]] * tm.bary[i * 3 + k];
        c = SampleWrapped(*src.base_color, uv);
      }
      const Vec3 f = src.base_color_factor;
      const int texel = tm.texel[i];
      maps.base.data[texel * 3 + 0] = c.x * f.x;
      maps.base.data[texel * 3 + 1] = c.y * f.y;
      maps.base.data[texel * 3 + 2] = c.z * f.z;
    }
    return maps;
  });
}

const std::vector<int>& EditModel::last_coverage() const { return impl_->coverage; }
const Mesh& EditModel::mesh() const { return impl_->mesh; }
const Mesh& EditModel::source_mesh() const { return impl_->source; }
const Similarity& EditModel::normalization() const { return impl_->normalization; }
const AtlasStats& EditModel::atlas_stats() const { return impl_->atlas_stats; }
const ModelConfig& EditModel::config() const { return impl_->config; }
const ModelTimings& EditModel::timings() const { return impl_->timings; }
int EditModel::step() const { return impl_->step; }
int64_t EditModel::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : impl_->Parameters()) n += p.numel();
  return n;
}

}  // namespace pb
