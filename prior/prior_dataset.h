/** @file prior_dataset.h
 *  @brief Captioned renders of builtin:creature that the `tiny` cascaded prior learns from, and
 *  the ground truth (parts, painted patterns) the edit benchmark scores against. The three looks
 *  are the edit's three branches, so the prior's captions are exactly the edit's prompts. */
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "common/vec.h"
#include "renderer/camera.h"
#include "renderer/mesh.h"

namespace pb {

/// How a training render looks, after the edit branch it imitates.
enum class Look {
  kTexture,       // gray creature, one part painted in a style, unlit ("... gray creature with blue striped tail")
  kLocalization,  // gray creature, one part highlight yellow, lit ("... gray creature with yellow tail")
  kBackground,    // the creature in its own base colours, one part yellow, unlit ("... creature with yellow tail")
};

enum class Pattern { kSolid, kStriped, kDotted, kCheckered };

/// The closed vocabulary of the prior: style colours (yellow is the highlight, so never a
/// style), patterns ("" for solid) and semantic parts ("legs" is all four legs).
const std::vector<std::string>& StyleColourNames();
const std::vector<std::string>& PatternWords();  // index = Pattern
const std::vector<std::string>& SemanticPartNames();
/// RGB of a style colour (the values of scorer/colour_words.cc); gray for a name not in
/// StyleColourNames().
Vec3 StyleColourRgb(const std::string& name);
/// The second colour of every pattern ("blue striped" = blue and white stripes).
inline constexpr Vec3 kPatternSecondColour{1.f, 1.f, 1.f};

/// Pattern geometry in the normalized mesh frame (NormalizeMesh defaults). Stripes have period
/// 0.12 across the part's principal axis; "dotted" is white dots of radius 0.05 on a 0.12
/// lattice over the colour (as a red polka-dot dress is red: the named colour is 70% of the
/// part, so an edit that misses the dots still paints the colour asked for); checker cells are
/// 0.07. That is 4 to 6 pixels a period in a 64-pixel render, about one in a 16-pixel one, so
/// only the super-resolution stage can see them.
inline constexpr float kStripePeriod = 0.12f;
inline constexpr float kDotSpacing = 0.12f, kDotRadius = 0.05f;
inline constexpr float kCheckerCell = 0.07f;

struct PaintSpec {
  Look look = Look::kTexture;
  std::string part = "tail";     // a SemanticPartNames() entry
  std::string colour = "blue";   // a StyleColourNames() entry (texture look only)
  Pattern pattern = Pattern::kSolid;
  Vec3 phase{0, 0, 0};           // PatternValue's: the training renders' is 0
};

/// The caption of `spec` in the edit's templates (coordinator/prompts.cc with object
/// "creature", edit = part, style = colour [+ pattern word]).
std::string Caption(const PaintSpec& spec);
/// The texture prompt's style words: "blue", "blue striped".
std::string StyleWords(const std::string& colour, Pattern pattern);
/// Parses "blue striped" back; errors name the unknown word.
absl::Status ParseStyle(const std::string& style, std::string* colour, Pattern* pattern);

/// A part of a labelled creature mesh: its label set, area-weighted centre and principal axis.
struct PartFrame {
  std::vector<int> labels;
  Vec3 centre{0, 0, 0};
  Vec3 axis{0, 0, 1};
};
absl::StatusOr<PartFrame> FindPart(const Mesh& mesh, const std::string& part);
bool InPart(const PartFrame& part, int label);

/// 1 where the pattern shows its colour at surface point p, 0 where it shows white. `phase`
/// shifts the pattern (in units of its period, per axis; stripes use x only); the training
/// renders use phase 0, the benchmark searches over phases.
float PatternValue(Pattern pattern, const PartFrame& part, Vec3 p, Vec3 phase = {0, 0, 0});

/// The creature's own colour in the background look: one hue per mesh seed, never yellow.
Vec3 CreatureBaseColour(uint64_t mesh_seed, int label);

/// The normalized builtin:creature mesh of `mesh_seed`, as an edit sees it.
absl::StatusOr<Mesh> NormalizedCreature(uint64_t mesh_seed);

/// Renders `spec` on `mesh` (normalized, labelled) from `camera`: RGB, white background, the
/// edit model's rasterizer and light, no supersampling (as the edit renders its top stage).
absl::StatusOr<Image> RenderPainted(const Mesh& mesh, uint64_t mesh_seed, const Camera& camera,
                                    const PaintSpec& spec, int resolution);

/// `copies` copies of an HWC render, box-downsampled by `factor` (the base stage's view of a
/// training image, and the low-resolution image stage 2 is given), as an NCHW batch.
ImageBatch BoxDownsampled(const Image& hwc, int factor, int copies);

struct PriorDatasetOptions {
  int examples = 24000;
  int resolution = 64;
  uint64_t seed = 0;
  int mesh_seeds = 400;  // creatures drawn from seeds [0, mesh_seeds)
  /// Texture captions that never appear in training (the benchmark's held-out prompts).
  std::vector<std::string> held_out_captions;
  /// Fractions of the looks (the texture look has the most captions).
  double texture_fraction = 0.5, localization_fraction = 0.25;
  int threads = 0;  // 0 = all cores
};

/// Every training image, 8-bit RGB HWC, with its caption.
struct PriorDataset {
  int resolution = 0;
  std::vector<uint8_t> pixels;  // examples * resolution^2 * 3
  std::vector<std::string> captions;
  int size() const { return int(captions.size()); }
};
absl::StatusOr<PriorDataset> MakePriorDataset(const PriorDatasetOptions& options);

/// The benchmark's held-out creature seeds start here; training uses seeds below mesh_seeds.
inline constexpr uint64_t kHeldOutMeshSeedBase = 1'000'000;

}  // namespace pb
