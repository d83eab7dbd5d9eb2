/** @file mock_stages.h
 *  @brief Analytic cascade stages with known optima, for tests and offline runs (internal to
 *  pb_scorer; select them with CreateStage). */
#pragma once

#include <map>
#include <memory>
#include <string>

#include "scorer/cascade_stage.h"

namespace pb {

/// StageConfig::params of a mock: every mock accepts `max_batch` (default 64) and rejects
/// keys it does not know.
using StageParams = std::map<std::string, std::string>;

// Notation: x = 2 * image - 1, z_t = a x + b eps with a = sqrt(abar_t), b = sqrt(1 - abar_t).

/// `zero`: eps_pred = eps, so the residual is 0 for every input.
/// Optimum: every image (there is no gradient).
absl::StatusOr<std::unique_ptr<CascadeStage>> CreateZeroStage(StageInfo info,
                                                            const StageParams& params);

/// `gaussian`: the exact MMSE noise prediction for data drawn per pixel i.i.d.
/// x0 ~ N(mu, sigma^2), mu = 2 c - 1 for a target colour c:
///   eps_hat(z_t) = b (z_t - a mu) / D,  D = abar sigma^2 + 1 - abar,
///   residual = eps_hat - eps = (a b (x - mu) - abar sigma^2 eps) / D,
///   E_eps[residual] = a b (x - mu) / D.
/// Optimum: the expected residual vanishes exactly at x = mu, so SDS drives the render to the
/// colour c everywhere (background included).
/// c is the last colour word of the prompt ("... with gold chain necklace" -> gold); params:
/// `colour` (a word or "r,g,b") replaces the prompt's colour, `fallback_colour` (default
/// 0.5,0.5,0.5) is used when the prompt names none, `sigma` (default 0.1).
/// Stage > 1: the denoiser ignores z_s. Modelling assumption: x0 at this stage is independent
/// of the lower-resolution image, so p(x0 | z_s) is the same Gaussian and the conditional MMSE
/// prediction equals the unconditional one (true for i.i.d. data whose lower stage carries no
/// information about it; not for a real downsampled pair).
absl::StatusOr<std::unique_ptr<CascadeStage>> CreateGaussianStage(StageInfo info,
                                                                const StageParams& params);

/// `region` (also `mock`): `gaussian` with a per-pixel mean 2 T - 1, where the target image T
/// is built per view from the render itself at this stage's resolution:
///  - silhouette: pixels with any channel < 0.98 (renders have a white background);
///  - white outside the silhouette;
///  - silhouette pixels whose row lies in the top `fraction` (default 0.35) of the
///    silhouette's row extent [ymin, ymax], i.e. y - ymin < fraction (ymax - ymin + 1), take the
///    region colour: the last colour word after " with " in the prompt, else `region_colour`
///    (default the highlight yellow 0.8,1,0);
///  - the rest of the silhouette takes the outside colour: gray (0.71) when the word "gray"
///    (or "grey") comes before " with ", else `base_colour` (default 0.3,0.5,0.9).
/// Optimum: the render equal to T. With the paper's prompts (y_l = "... gray {object} with
/// yellow {edit}", y_t = "... gray {object} with {style} {edit}", y_b = "... {object} with
/// yellow {edit}") a localization field should learn p = 1 on the top `fraction` of the object
/// as seen in most views and 0 elsewhere, the texture field the style colour there, and the
/// background texture `base_colour` outside. The optimum is a fixed point only when the region
/// and outside colours are not white (a white region would leave the silhouette). z_s is
/// ignored, under the same assumption as `gaussian`.
absl::StatusOr<std::unique_ptr<CascadeStage>> CreateRegionStage(StageInfo info,
                                                              const StageParams& params);

}  // namespace pb
