/** @file edit_model.h
 *  @brief The renderer/optimizer of one edit: the mesh, its atlas and texel map, the three
 *  neural fields (localization, texture, background), branch renders at every stage
 *  resolution, and Apply (backprop of image gradients + Adam). Torch stays behind this header. */
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "renderer/camera.h"
#include "renderer/mesh.h"
#include "renderer/texture_export.h"
#include "renderer/uv_atlas.h"

namespace pb {

enum class OutputActivation { kSigmoid, kClamp, kTanh };
enum class SamplingMode {
  kSurface,  // evaluate the fields at the visible pixels' surface points (default, fast)
  kTexel,    // evaluate at texel points, bake maps, sample them bilinearly (the paper's way)
};
/// How the texture branch uses the localization (the paper's simultaneous-vs-independent ablation).
enum class TextureMasking {
  kMasked,          // p * tex + (1 - p) * gray, gradients reach both fields (simultaneous)
  kMaskedDetached,  // same image, but no gradient from the texture branch into the localization
  kUnmasked,        // tex over the whole object (independent: composed with p only at export)
};
enum class AtlasMode { kAuto, kAlways, kNever };  // kAuto: re-atlas when UVs are missing or overlap

/// How a field encodes its input point before the MLP.
enum class FieldEncoding {
  kFourier,   // Gaussian Fourier features (the authors'): fourier_features, sigma, width, depth
  kHashGrid,  // multiresolution hash grid (Instant-NGP): the `hashgrid` settings
};

/// The hash-grid encoding and the small MLP behind it. Resolutions count grid cells across the
/// cube around the normalized mesh.
struct HashGridConfig {
  int levels = 16;
  int log2_table_size = 16;  // T = 2^log2 entries per level (coarse levels that fit are dense)
  int features_per_level = 2;
  int base_resolution = 16;
  int finest_resolution = 2048;
  int width = 64;  // MLP: Linear(L*F, width), ReLU, depth x (Linear(width, width), ReLU), Linear(out)
  int depth = 1;
};

struct FieldConfig {
  int fourier_features = 256;
  float sigma = 12.f;
  int width = 256;
  int depth = 4;  // hidden 256x256 blocks after the first; 6 linear layers in all at depth 4
  OutputActivation activation = OutputActivation::kSigmoid;
  FieldEncoding encoding = FieldEncoding::kFourier;
  HashGridConfig hashgrid = {};
};

struct ModelConfig {
  FieldConfig localization{256, 12.f};
  FieldConfig texture{256, 24.f};
  FieldConfig background{256, 24.f};
  /// Fields are evaluated and back-propagated this many points at a time (recomputing each
  /// chunk's activations in Apply when there is more than one), so memory grows with the chunk,
  /// not with views x pixels. 0 = as many as keep a chunk's activations near 256 MiB
  /// (ChunkPoints).
  int chunk_points = 0;
  SamplingMode sampling = SamplingMode::kSurface;
  /// Ascending stage resolutions; the highest is rendered, the others are area-downsampled
  /// from it, so each must divide the highest.
  std::vector<int> stage_resolutions{64, 256};
  int supersample = 1;            // render at highest * supersample, then area-downsample
  int texture_resolution = 1024;  // texel-mode map size
  double learning_rate = 1e-4;
  Vec3 highlight{0.8f, 1.0f, 0.0f};
  Vec3 gray{0.71f, 0.71f, 0.71f};
  bool shade_localization = true;  // the authors light only the localization branch
  bool background_branch = true;
  bool background_from_texture = false;  // background branch uses the texture field
  TextureMasking texture_masking = TextureMasking::kMasked;
  AtlasMode atlas_mode = AtlasMode::kAuto;
  AtlasOptions atlas;
  NormalizeOptions normalize;
  uint64_t seed = 0;
  int threads = 0;  // torch and rasterizer threads; 0 = all cores
};

/// Peak memory one edit needs beyond the mesh, estimated before it exists: the fields with
/// gradients and Adam moments, the activations autograd keeps for one chunk of points, the
/// per-pixel colours and images of every rendered view, and the texel map. The renderer service's budget and local edits refuse a config over it up front.
int64_t EstimateEditBytes(const ModelConfig& model, int views);

enum Branch : int { kLocalizationBranch = 0, kTextureBranch = 1, kBackgroundBranch = 2 };
constexpr int kNumBranches = 3;
const char* BranchName(int branch);

/// images[branch][stage]: [B,3,R_stage,R_stage] in [0,1]. A branch that is switched off has
/// no stage entries.
struct BranchImages {
  std::array<std::vector<ImageBatch>, kNumBranches> images;
};

struct ApplyOptions {
  bool update_localization = true;
  bool update_texture = true;
  bool update_background = true;
};

/// Parameters of one field with `outputs` channels (its encoding's table and its MLP).
int64_t FieldParameterCount(const FieldConfig& field, int outputs);
/// The points a chunk holds: `chunk_points`, or for 0 the count whose activations (all fields)
/// fill 64M floats, a multiple of 1024 (about 10k points for the authors' fields, 100k for the
/// hash grid's).
int64_t ChunkPoints(const ModelConfig& model);

struct ApplyStats {
  double grad_norm = 0;  // L2 norm of all parameter gradients before the Adam step
  int step = 0;          // optimizer steps taken so far (after this one)
};

/// Seconds spent inside the model since creation (not saved in checkpoints).
struct ModelTimings {
  double rasterize = 0;  // G-buffers of every view
  double forward = 0;    // field evaluation and compositing
  double backward = 0;   // autograd through the renders
  double adam = 0;       // optimizer steps
};

class EditModel {
 public:
  /// Normalizes the mesh, builds the atlas (if needed) and the fields from `config.seed`.
  static absl::StatusOr<std::unique_ptr<EditModel>> Create(Mesh mesh, const ModelConfig& config);
  ~EditModel();

  /// Renders the three branches for `cameras` at every stage resolution and keeps the graph
  /// for the next Apply().
  absl::StatusOr<BranchImages> Render(const std::vector<Camera>& cameras);

  /// Backpropagates d loss / d image (same layout as the last Render; an empty stage or branch
  /// contributes nothing) and takes one Adam step on the fields selected by `options`.
  absl::StatusOr<ApplyStats> Apply(const BranchImages& gradients, const ApplyOptions& options = {});

  /// Like Apply, but only fills and returns d loss / d parameters (flattened in the order of
  /// FlatParameters); no optimizer step. For gradient checks and diagnostics.
  absl::StatusOr<std::vector<float>> Backward(const BranchImages& gradients);
  /// All field parameters, localization then texture then background.
  std::vector<float> FlatParameters() const;
  absl::Status SetFlatParameters(const std::vector<float>& values);

  /// Fields, optimizer state and step counter.
  absl::StatusOr<std::string> SaveCheckpoint() const;
  absl::Status LoadCheckpoint(const std::string& bytes);

  /// Queries the fields at every texel of a `resolution` atlas (super-resolution export).
  absl::StatusOr<TextureMaps> BakeMaps(int resolution);

  /// The fields at surface points of the normalized mesh (mesh()): localization probability,
  /// texture and background colour per point (background = texture without a background field).
  struct FieldSamples {
    std::vector<float> p;
    std::vector<Vec3> texture, background;
  };
  FieldSamples EvaluateFields(const std::vector<Vec3>& points);

  /// The per-view surface-point count of the last Render (coverage of the object).
  const std::vector<int>& last_coverage() const;
  /// The normalized, atlased mesh the fields live on; `source_mesh` keeps the original UVs.
  const Mesh& mesh() const;
  const Mesh& source_mesh() const;
  const Similarity& normalization() const;
  const AtlasStats& atlas_stats() const;
  const ModelConfig& config() const;
  const ModelTimings& timings() const;
  int step() const;
  int64_t num_parameters() const;

 private:
  struct Impl;
  explicit EditModel(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
