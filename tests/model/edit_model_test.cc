// The renderer/optimizer core: branch renders, gradients (finite differences), Apply, checkpoints, bake.
#include "renderer/edit_model.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <numeric>

#include "common/rng.h"
#include "renderer/rasterizer.h"
#include "renderer/texel_map.h"

namespace pb {
namespace {

ModelConfig TinyConfig(SamplingMode sampling = SamplingMode::kSurface,
                       FieldEncoding encoding = FieldEncoding::kFourier) {
  ModelConfig c;
  for (FieldConfig* f : {&c.localization, &c.texture, &c.background}) {
    f->fourier_features = 8;
    f->width = 16;
    f->depth = 1;
    f->encoding = encoding;
    f->hashgrid.levels = 4;
    f->hashgrid.log2_table_size = 10;
    f->hashgrid.base_resolution = 4;
    f->hashgrid.finest_resolution = 64;
    f->hashgrid.width = 16;
  }
  c.localization.sigma = 2;
  c.texture.sigma = c.background.sigma = 3;
  c.stage_resolutions = {8, 16};
  c.texture_resolution = 64;
  c.sampling = sampling;
  c.threads = 1;
  return c;
}

std::unique_ptr<EditModel> MakeModel(const ModelConfig& config, const std::string& mesh = "builtin:sphere") {
  auto m = LoadMesh(mesh);
  EXPECT_TRUE(m.ok()) << m.status();
  auto model = EditModel::Create(*std::move(m), config);
  EXPECT_TRUE(model.ok()) << model.status();
  return std::move(model).value();
}

std::vector<Camera> Views() { return {OrbitCamera(1.2f, 20, 30), OrbitCamera(1.4f, 60, 200)}; }

// Fixed random weights g for a linear functional L = sum_b,s g . image over every branch and stage.
BranchImages RandomWeights(const BranchImages& like, uint64_t seed) {
  BranchImages g;
  for (int br = 0; br < kNumBranches; ++br)
    for (size_t s = 0; s < like.images[br].size(); ++s) {
      const ImageBatch& img = like.images[br][s];
      ImageBatch w(img.batch, img.channels, img.height, img.width);
      FillNormal(seed, br * 16 + s, w.data.data(), w.data.size());
      g.images[br].push_back(std::move(w));
    }
  return g;
}

double Functional(const BranchImages& img, const BranchImages& w) {
  double sum = 0;
  for (int br = 0; br < kNumBranches; ++br)
    for (size_t s = 0; s < img.images[br].size(); ++s)
      for (size_t i = 0; i < img.images[br][s].data.size(); ++i)
        sum += double(img.images[br][s].data[i]) * w.images[br][s].data[i];
  return sum;
}

void CheckGradientByFiniteDifferences(const ModelConfig& config) {
  auto model = MakeModel(config);
  auto render = model->Render(Views());
  ASSERT_TRUE(render.ok()) << render.status();
  const BranchImages w = RandomWeights(*render, 42);
  auto grad = model->Backward(w);
  ASSERT_TRUE(grad.ok()) << grad.status();
  const std::vector<float> theta = model->FlatParameters();
  ASSERT_EQ(grad->size(), theta.size());

  // Probe the parameters with the largest gradients in each third of the vector (each field).
  std::vector<size_t> probes;
  const size_t third = theta.size() / 3;
  for (int part = 0; part < 3; ++part) {
    std::vector<size_t> idx(third);
    std::iota(idx.begin(), idx.end(), part * third);
    std::partial_sort(idx.begin(), idx.begin() + 3, idx.end(),
                      [&](size_t a, size_t b) { return std::abs((*grad)[a]) > std::abs((*grad)[b]); });
    probes.insert(probes.end(), idx.begin(), idx.begin() + 3);
  }
  double worst = 0;
  for (size_t i : probes) {
    // ReLU and clamp kinks make large steps inexact; 1e-4 is well inside float precision here.
    const float h = 1e-4f * std::max(1.f, std::abs(theta[i]));
    std::vector<float> plus = theta, minus = theta;
    plus[i] += h;
    minus[i] -= h;
    ASSERT_TRUE(model->SetFlatParameters(plus).ok());
    const double lp = Functional(*model->Render(Views()), w);
    ASSERT_TRUE(model->SetFlatParameters(minus).ok());
    const double lm = Functional(*model->Render(Views()), w);
    const double fd = (lp - lm) / (double(plus[i]) - double(minus[i]));
    EXPECT_NEAR(fd, (*grad)[i], 0.01 * std::abs((*grad)[i]) + 2e-2) << "parameter " << i;
    worst = std::max(worst, std::abs(fd - (*grad)[i]) / std::max(1.0, std::abs(double((*grad)[i]))));
  }
  std::printf("model vs finite differences (%s, %s, chunks of %d): max relative error %.3g over %zu parameters\n",
              config.texture.encoding == FieldEncoding::kHashGrid ? "hashgrid" : "fourier",
              config.sampling == SamplingMode::kTexel ? "texel" : "surface", config.chunk_points, worst, probes.size());
}

TEST(EditModelGradient, SurfaceModeMatchesFiniteDifferences) {
  CheckGradientByFiniteDifferences(TinyConfig(SamplingMode::kSurface));
}
TEST(EditModelGradient, TexelModeMatchesFiniteDifferences) {
  CheckGradientByFiniteDifferences(TinyConfig(SamplingMode::kTexel));
}
// In chunks of 256 points: each chunk's activations are recomputed in Backward.
TEST(EditModelGradient, HashGridAndChunksMatchFiniteDifferences) {
  for (SamplingMode sampling : {SamplingMode::kSurface, SamplingMode::kTexel}) {
    ModelConfig c = TinyConfig(sampling, FieldEncoding::kHashGrid);
    CheckGradientByFiniteDifferences(c);
    c.chunk_points = 256;
    CheckGradientByFiniteDifferences(c);
    c = TinyConfig(sampling);
    c.chunk_points = 256;
    CheckGradientByFiniteDifferences(c);
  }
}

// Chunked evaluation changes only the order of float sums: images and gradients stay close.
TEST(EditModelGradient, ChunkedEqualsWholeWithinRounding) {
  for (FieldEncoding encoding : {FieldEncoding::kFourier, FieldEncoding::kHashGrid}) {
    ModelConfig c = TinyConfig(SamplingMode::kSurface, encoding);
    auto whole = MakeModel(c);
    c.chunk_points = 256;
    auto chunked = MakeModel(c);
    auto rw = whole->Render(Views());
    auto rc = chunked->Render(Views());
    ASSERT_TRUE(rw.ok() && rc.ok());
    ASSERT_GT(whole->last_coverage()[0] + whole->last_coverage()[1], 256);  // more than one chunk
    const BranchImages w = RandomWeights(*rw, 11);
    EXPECT_NEAR(Functional(*rw, w), Functional(*rc, w), 1e-4 * std::abs(Functional(*rw, w)) + 1e-5);
    auto gw = whole->Backward(w);
    auto gc = chunked->Backward(w);
    ASSERT_TRUE(gw.ok() && gc.ok());
    double scale = 0, diff = 0;
    for (size_t i = 0; i < gw->size(); ++i) {
      scale = std::max(scale, double(std::abs((*gw)[i])));
      diff = std::max(diff, double(std::abs((*gw)[i] - (*gc)[i])));
    }
    EXPECT_LT(diff, 1e-4 * scale) << (encoding == FieldEncoding::kHashGrid ? "hashgrid" : "fourier");
  }
}

// The hash grid's sums run in a fixed order: one and two threads give the same bytes.
TEST(EditModelDeterminism, HashGridOneAndTwoThreadsGiveTheSameBytes) {
  std::vector<float> params[2];
  for (int threads : {1, 2}) {
    ModelConfig c = TinyConfig(SamplingMode::kSurface, FieldEncoding::kHashGrid);
    c.threads = threads;
    c.chunk_points = 512;
    auto model = MakeModel(c);
    for (int i = 0; i < 3; ++i) {
      auto r = model->Render(Views());
      ASSERT_TRUE(r.ok());
      ASSERT_TRUE(model->Apply(RandomWeights(*r, 7 + i)).ok());
    }
    params[threads - 1] = model->FlatParameters();
  }
  EXPECT_TRUE(params[0] == params[1]);
}

TEST(EditModelRender, BackgroundIsWhiteAndLowerStagesAreAreaDownsampled) {
  auto model = MakeModel(TinyConfig());
  const std::vector<Camera> cams = Views();
  auto r = model->Render(cams);
  ASSERT_TRUE(r.ok());
  const RasterBuffers rb = Rasterize(model->mesh(), cams[0], 16, 16);
  for (int br = 0; br < kNumBranches; ++br) {
    ASSERT_EQ(r->images[br].size(), 2u);
    const ImageBatch& hi = r->images[br][1];
    const ImageBatch& lo = r->images[br][0];
    ASSERT_EQ(hi.height, 16);
    ASSERT_EQ(lo.height, 8);
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 16; ++x)
        if (!rb.mask(x, y)) {
          for (int c = 0; c < 3; ++c) EXPECT_EQ(hi.image(0)[(c * 16 + y) * 16 + x], 1.f);
        }
    for (int c = 0; c < 3; ++c)
      for (int y = 0; y < 8; ++y)
        for (int x = 0; x < 8; ++x) {
          double mean = 0;
          for (int dy = 0; dy < 2; ++dy)
            for (int dx = 0; dx < 2; ++dx) mean += hi.image(0)[(c * 16 + 2 * y + dy) * 16 + 2 * x + dx] / 4.0;
          EXPECT_NEAR(lo.image(0)[(c * 8 + y) * 8 + x], mean, 1e-6);
        }
  }
  EXPECT_EQ(model->last_coverage()[0], rb.covered);
}

TEST(EditModelRender, BranchCompositesFollowTheLocalization) {
  ModelConfig config = TinyConfig();
  config.shade_localization = false;
  auto model = MakeModel(config);
  auto r = model->Render(Views());
  ASSERT_TRUE(r.ok());
  const ImageBatch& loc = r->images[kLocalizationBranch][1];
  const ImageBatch& tex = r->images[kTextureBranch][1];
  const Vec3 y = config.highlight, g = config.gray;
  // Unlit localization pixels lie on the segment gray -> yellow: p is recoverable from the blue
  // channel (yellow has none) and must then explain red and green too.
  const size_t plane = 16 * 16;
  for (size_t i = 0; i < plane; ++i) {
    const float b = loc.image(0)[2 * plane + i];
    if (b == 1.f) continue;  // background
    const float p = 1.f - b / g.z;
    EXPECT_GE(p, -1e-5f);
    EXPECT_LE(p, 1 + 1e-5f);
    EXPECT_NEAR(loc.image(0)[i], p * y.x + (1 - p) * g.x, 1e-5);
    EXPECT_NEAR(loc.image(0)[plane + i], p * y.y + (1 - p) * g.y, 1e-5);
    // Texture branch: p * tex + (1 - p) * gray stays within [ (1-p) gray, p + (1-p) gray ].
    for (int c = 0; c < 3; ++c) {
      const float v = tex.image(0)[c * plane + i];
      EXPECT_GE(v, (1 - p) * g.x - 1e-5f);
      EXPECT_LE(v, p + (1 - p) * g.x + 1e-5f);
    }
  }
}

TEST(EditModelRender, ShadingDarkensTheLocalizationBranchOnly) {
  ModelConfig lit = TinyConfig(), unlit = TinyConfig();
  unlit.shade_localization = false;
  auto a = MakeModel(lit), b = MakeModel(unlit);
  auto ra = a->Render(Views()), rb = b->Render(Views());
  ASSERT_TRUE(ra.ok() && rb.ok());
  EXPECT_NE(ra->images[kLocalizationBranch][1].data, rb->images[kLocalizationBranch][1].data);
  EXPECT_EQ(ra->images[kTextureBranch][1].data, rb->images[kTextureBranch][1].data);
}

TEST(EditModelRender, SupersamplingKeepsStageShapes) {
  ModelConfig config = TinyConfig();
  config.supersample = 2;
  auto model = MakeModel(config);
  auto r = model->Render(Views());
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->images[kTextureBranch][1].height, 16);
  EXPECT_EQ(model->last_coverage().size(), 2u);
}

TEST(EditModelRender, AblationSwitchesChangeTheBranches) {
  ModelConfig none = TinyConfig();
  none.background_branch = false;
  auto r = MakeModel(none)->Render(Views());
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->images[kBackgroundBranch].empty());

  ModelConfig unmasked = TinyConfig();
  unmasked.texture_masking = TextureMasking::kUnmasked;
  ModelConfig masked = TinyConfig();
  auto ru = MakeModel(unmasked)->Render(Views());
  auto rm = MakeModel(masked)->Render(Views());
  EXPECT_NE(ru->images[kTextureBranch][1].data, rm->images[kTextureBranch][1].data);
}

TEST(EditModelApply, DescendsALinearLoss) {
  ModelConfig config = TinyConfig();
  config.learning_rate = 1e-2;
  auto model = MakeModel(config);
  auto r = model->Render(Views());
  const BranchImages w = RandomWeights(*r, 7);
  const double before = Functional(*r, w);
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(model->Apply(w).ok());
    r = model->Render(Views());
  }
  EXPECT_LT(Functional(*r, w), before);
  EXPECT_EQ(model->step(), 10);
}

TEST(EditModelApply, FrozenFieldsDoNotMove) {
  auto model = MakeModel(TinyConfig());
  const std::vector<float> before = model->FlatParameters();
  auto r = model->Render(Views());
  ApplyOptions only_texture;
  only_texture.update_localization = only_texture.update_background = false;
  ASSERT_TRUE(model->Apply(RandomWeights(*r, 3), only_texture).ok());
  const std::vector<float> after = model->FlatParameters();
  const size_t third = before.size() / 3;  // the three tiny fields have equal sizes but for the head
  size_t loc_changed = 0, tex_changed = 0;
  for (size_t i = 0; i < third - 64; ++i) loc_changed += before[i] != after[i];
  for (size_t i = third + 64; i < 2 * third - 64; ++i) tex_changed += before[i] != after[i];
  EXPECT_EQ(loc_changed, 0u);
  EXPECT_GT(tex_changed, 0u);
}

TEST(EditModelApply, RejectsMismatchedGradients) {
  auto model = MakeModel(TinyConfig());
  BranchImages bad;
  EXPECT_EQ(model->Apply(bad).status().code(), absl::StatusCode::kFailedPrecondition);  // no render yet
  ASSERT_TRUE(model->Render(Views()).ok());
  bad.images[kTextureBranch].resize(2);
  bad.images[kTextureBranch][1] = ImageBatch(2, 3, 8, 8);
  auto st = model->Apply(bad);
  EXPECT_EQ(st.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.status().message().find("expected [2,3,16,16]"), std::string::npos) << st.status();
}

class EditModelCheckpoint : public ::testing::TestWithParam<FieldEncoding> {};
INSTANTIATE_TEST_SUITE_P(Encodings, EditModelCheckpoint,
                         ::testing::Values(FieldEncoding::kFourier, FieldEncoding::kHashGrid),
                         [](const auto& info) { return info.param == FieldEncoding::kFourier ? "Fourier" : "HashGrid"; });

TEST_P(EditModelCheckpoint, RestoresFieldsOptimizerAndStep) {
  auto model = MakeModel(TinyConfig(SamplingMode::kSurface, GetParam()));
  auto r = model->Render(Views());
  const BranchImages w = RandomWeights(*r, 5);
  ASSERT_TRUE(model->Apply(w).ok());
  auto saved = model->SaveCheckpoint();
  ASSERT_TRUE(saved.ok());
  // Two more steps from the checkpoint, twice: identical, because Adam's moments came back too.
  std::vector<std::vector<float>> results;
  for (int run = 0; run < 2; ++run) {
    ASSERT_TRUE(model->LoadCheckpoint(*saved).ok());
    EXPECT_EQ(model->step(), 1);
    for (int i = 0; i < 2; ++i) {
      ASSERT_TRUE(model->Render(Views()).ok());
      ASSERT_TRUE(model->Apply(w).ok());
    }
    results.push_back(model->FlatParameters());
  }
  EXPECT_EQ(results[0], results[1]);

  ModelConfig wider = TinyConfig(SamplingMode::kSurface, GetParam());
  wider.texture.width = 32;
  wider.texture.hashgrid.log2_table_size = 11;
  auto other = MakeModel(wider);
  absl::Status st = other->LoadCheckpoint(*saved);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << st;
  ModelConfig other_encoding = TinyConfig(
      SamplingMode::kSurface, GetParam() == FieldEncoding::kFourier ? FieldEncoding::kHashGrid : FieldEncoding::kFourier);
  st = MakeModel(other_encoding)->LoadCheckpoint(*saved);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << st;
  EXPECT_EQ(other->LoadCheckpoint("not a checkpoint").code(), absl::StatusCode::kInvalidArgument);
}

TEST(EditModelCreate, SameSeedSameFieldsDifferentSeedDifferent) {
  ModelConfig a = TinyConfig(), b = TinyConfig();
  b.seed = 1;
  EXPECT_EQ(MakeModel(a)->FlatParameters(), MakeModel(a)->FlatParameters());
  EXPECT_NE(MakeModel(a)->FlatParameters(), MakeModel(b)->FlatParameters());
}

TEST(EditModelCreate, RejectsBadConfigsNamingTheField) {
  auto mesh = LoadMesh("builtin:sphere");
  ASSERT_TRUE(mesh.ok());
  ModelConfig c = TinyConfig();
  c.stage_resolutions = {12, 16};
  auto st = EditModel::Create(*mesh, c).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("stage_resolutions"), std::string::npos) << st;
  c = TinyConfig();
  c.texture.sigma = std::nanf("");
  EXPECT_NE(EditModel::Create(*mesh, c).status().message().find("texture.sigma"), std::string::npos);
  c = TinyConfig();
  c.atlas_mode = AtlasMode::kNever;
  EXPECT_FALSE(EditModel::Create(*mesh, c).ok());  // builtin:sphere has no UVs
}

TEST(EditModelBake, MapsMatchTheTexelMapAndStayInRange) {
  auto model = MakeModel(TinyConfig(), "builtin:creature?seed=3");
  for (int res : {32, 96}) {  // any export size: the fields are queried at that size's texels
    auto maps = model->BakeMaps(res);
    ASSERT_TRUE(maps.ok()) << maps.status();
    const TexelMap tm = BuildTexelMap(model->mesh(), res);
    int inside = 0;
    for (float c : maps->coverage.data) inside += c == 1.f;
    EXPECT_EQ(inside, tm.num_inside);
    for (int i = 0; i < tm.size(); ++i) {
      const float p = maps->localization.data[tm.texel[i]];
      EXPECT_GE(p, 0.f);
      EXPECT_LE(p, 1.f);
    }
    // No own texture: the base is gray.
    EXPECT_FLOAT_EQ(maps->base.data[tm.texel[0] * 3], TinyConfig().gray.x);
  }
  EXPECT_GT(model->atlas_stats().charts, 0);
}

TEST(EditModelBake, CarriesTheMeshsOwnTextureIntoTheAtlas) {
  auto mesh = LoadMesh(std::string(PB_SHARED_DIR) + "/meshes/fox/Fox.glb");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_TRUE(mesh->base_color.has_value());
  auto model = EditModel::Create(*mesh, TinyConfig());
  ASSERT_TRUE(model.ok()) << model.status();
  auto maps = (*model)->BakeMaps(64);
  ASSERT_TRUE(maps.ok());
  // The fox is orange and white, not the uniform gray an untextured mesh gets.
  double red = 0, blue = 0;
  int n = 0;
  for (int i = 0; i < 64 * 64; ++i)
    if (maps->coverage.data[i] == 1.f) {
      red += maps->base.data[i * 3];
      blue += maps->base.data[i * 3 + 2];
      ++n;
    }
  ASSERT_GT(n, 0);
  EXPECT_GT(red / n, blue / n + 0.1);
}

}  // namespace
}  // namespace pb

namespace pb {
torch::Tensor FourierFeatures(const torch::Tensor& points, const torch::Tensor& b);
namespace {

TEST(FourierFeatures, MatchDoublePrecisionTrig) {
  torch::manual_seed(3);
  const torch::Tensor pts = torch::rand({500, 3}) * 2 - 1;
  const torch::Tensor b = torch::randn({3, 64}) * 24;  // the authors' largest sigma
  const torch::Tensor f = FourierFeatures(pts, b);
  ASSERT_EQ(f.size(1), 3 + 2 * 64);
  const auto pa = pts.accessor<float, 2>();
  const auto ba = b.accessor<float, 2>();
  const auto fa = f.accessor<float, 2>();
  double worst = 0;
  for (int i = 0; i < 500; ++i) {
    for (int k = 0; k < 3; ++k) EXPECT_EQ(fa[i][k], pa[i][k]);
    for (int j = 0; j < 64; ++j) {
      double u = 0;
      for (int k = 0; k < 3; ++k) u += double(pa[i][k]) * ba[k][j];
      worst = std::max({worst, std::abs(fa[i][3 + j] - std::sin(2 * M_PI * u)),
                        std::abs(fa[i][3 + 64 + j] - std::cos(2 * M_PI * u))});
    }
  }
  // float rounding of u (|u| up to ~100 turns) dominates: 100 * 2^-24 turns ~ 4e-5 rad.
  EXPECT_LT(worst, 1e-4);
}

}  // namespace
}  // namespace pb
