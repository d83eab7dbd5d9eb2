#include "scorer/internal/mock_stages.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/rng.h"
#include "scorer/colour_words.h"

namespace pb {
namespace {

constexpr int kDefaultMaxBatch = 64;
constexpr int kMaxMaxBatch = 4096;
constexpr double kDefaultSigma = 0.1;
constexpr double kDefaultFraction = 0.35;
constexpr Vec3 kDefaultFallbackColour{0.5f, 0.5f, 0.5f};
constexpr Vec3 kDefaultBaseColour{0.3f, 0.5f, 0.9f};
// A pixel belongs to the object when any channel is below this (the background is white).
constexpr float kWhiteThreshold = 0.98f;

std::string FormatColour(Vec3 c) { return absl::StrFormat("%g,%g,%g", c.x, c.y, c.z); }

// The settings of one mock; construction rejects keys the mock does not know.
class ParamReader {
 public:
  static absl::StatusOr<ParamReader> Make(absl::string_view type, const StageParams& params,
                                          std::vector<std::string> keys) {
    keys.push_back("max_batch");
    std::sort(keys.begin(), keys.end());
    for (const auto& [key, value] : params) {
      if (!std::binary_search(keys.begin(), keys.end(), key)) {
        return absl::InvalidArgumentError(
            absl::StrCat("params: unknown key '", key, "' for stage type '", type,
                         "' (valid: ", absl::StrJoin(keys, ", "), ")"));
      }
    }
    return ParamReader(params);
  }

  bool Has(const std::string& key) const { return params_.count(key) > 0; }

  absl::StatusOr<double> Number(const std::string& key, double fallback, double lo,
                                double hi) const {
    auto it = params_.find(key);
    if (it == params_.end()) return fallback;
    double value;
    if (!absl::SimpleAtod(it->second, &value) || !(value >= lo && value <= hi)) {
      return absl::InvalidArgumentError(absl::StrCat("params.", key, ": expected a number in [", lo,
                                                     ", ", hi, "], got '", it->second, "'"));
    }
    return value;
  }

  absl::StatusOr<int> MaxBatch() const {
    auto it = params_.find("max_batch");
    if (it == params_.end()) return kDefaultMaxBatch;
    int value;
    if (!absl::SimpleAtoi(it->second, &value) || value < 1 || value > kMaxMaxBatch) {
      return absl::InvalidArgumentError(
          absl::StrCat("params.max_batch: expected an integer in [1, ", kMaxMaxBatch, "], got '",
                       it->second, "'"));
    }
    return value;
  }

  absl::StatusOr<Vec3> Colour(const std::string& key, Vec3 fallback) const {
    auto it = params_.find(key);
    if (it == params_.end()) return fallback;
    absl::StatusOr<Vec3> colour = ParseColour(it->second);
    if (!colour.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("params.", key, ": ", colour.status().message()));
    }
    return colour;
  }

 private:
  explicit ParamReader(const StageParams& params) : params_(params) {}
  const StageParams& params_;
};

// One view's inputs, CHW at the stage's layout.
struct ViewInputs {
  const float* image;  // render in [0,1], [3,R,R]
  const float* z_t;    // noised x = 2 image - 1, [3,R,R]
  int t;
  const float* z_s;  // noised lower render, [3,r,r]; null for the base stage
  int s;
};
using NoisePredictor = std::function<void(const ViewInputs& view, float* eps_pred)>;

// Validates, redraws each view's noises from its seed, forms z_t (and z_s above the base
// stage, at the lower resolution as in the paper) and returns eps_pred - eps_t.
absl::StatusOr<ImageBatch> ScoreViews(const StageInfo& info, const ScoreRequest& request,
                                      const NoisePredictor& predict) {
  RETURN_IF_ERROR(ValidateScoreRequest(info, request));
  const int batch = request.images.batch;
  const size_t n = request.images.image_size();
  const size_t n_lower = info.stage > 1 ? request.lower_images.image_size() : 0;
  ImageBatch residual(batch, 3, info.resolution, info.resolution);
  std::vector<float> x(std::max(n, n_lower)), eps(n), z(n), eps_s(n_lower), z_s(n_lower);
  for (int b = 0; b < batch; ++b) {
    const uint64_t seed = request.noise_seeds[b];
    const float* image = request.images.image(b);
    for (size_t i = 0; i < n; ++i) x[i] = 2.f * image[i] - 1.f;
    FillNormal(seed, kNoiseT, eps.data(), n);
    AddNoise(info.schedule, request.t[b], x.data(), eps.data(), z.data(), n);
    ViewInputs view{image, z.data(), request.t[b], nullptr, 0};
    if (info.stage > 1) {
      const float* lower = request.lower_images.image(b);
      for (size_t i = 0; i < n_lower; ++i) x[i] = 2.f * lower[i] - 1.f;
      FillNormal(seed, kNoiseS, eps_s.data(), n_lower);
      AddNoise(info.schedule, request.s[b], x.data(), eps_s.data(), z_s.data(), n_lower);
      view.z_s = z_s.data();
      view.s = request.s[b];
    }
    float* out = residual.image(b);
    predict(view, out);
    for (size_t i = 0; i < n; ++i) out[i] -= eps[i];
  }
  return residual;
}

// eps_hat = E[eps | z_t] for x0 ~ N(mean, sigma^2) per element: with a = sqrt(abar),
// b = sqrt(1 - abar), cov(eps, z) = b and var(z) = abar sigma^2 + 1 - abar.
void PredictGaussianNoise(const NoiseSchedule& schedule, int t, double sigma, const float* z,
                          const float* mean, float* eps_hat, size_t n) {
  const double abar = schedule.alphas_cumprod[t];
  const double a = std::sqrt(abar), b = std::sqrt(1.0 - abar);
  const double scale = b / (abar * sigma * sigma + 1.0 - abar);
  for (size_t i = 0; i < n; ++i) eps_hat[i] = float(scale * (z[i] - a * mean[i]));
}

class ZeroStage : public CascadeStage {
 public:
  explicit ZeroStage(StageInfo info) : info_(std::move(info)) {}
  const StageInfo& info() const override { return info_; }
  absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) override {
    RETURN_IF_ERROR(ValidateScoreRequest(info_, request));
    return ImageBatch(request.images.batch, 3, info_.resolution, info_.resolution);
  }

 private:
  StageInfo info_;
};

// The ideal denoiser of a per-pixel Gaussian around a target image chosen per view.
class GaussianPriorStage : public CascadeStage {
 public:
  GaussianPriorStage(StageInfo info, double sigma) : info_(std::move(info)), sigma_(sigma) {}
  const StageInfo& info() const override { return info_; }

  absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) override {
    std::vector<float> mean(size_t(3) * info_.resolution * info_.resolution);
    return ScoreViews(info_, request, [&](const ViewInputs& view, float* eps_pred) {
      FillTarget(request.prompt, view.image, mean.data());
      for (float& m : mean) m = 2.f * m - 1.f;
      PredictGaussianNoise(info_.schedule, view.t, sigma_, view.z_t, mean.data(), eps_pred,
                           mean.size());
    });
  }

 protected:
  /// The view's target image in [0,1], [3,R,R], from the prompt and the render itself.
  virtual void FillTarget(const std::string& prompt, const float* image, float* target) const = 0;

 private:
  StageInfo info_;
  double sigma_;
};

class GaussianStage : public GaussianPriorStage {
 public:
  GaussianStage(StageInfo info, double sigma, absl::optional<Vec3> colour, Vec3 fallback)
      : GaussianPriorStage(std::move(info), sigma), colour_(colour), fallback_(fallback) {}

 protected:
  void FillTarget(const std::string& prompt, const float* image, float* target) const override {
    const Vec3 c = colour_ ? *colour_ : LastColourWord(prompt).value_or(fallback_);
    const size_t plane = size_t(info().resolution) * info().resolution;
    for (int ch = 0; ch < 3; ++ch) std::fill_n(target + ch * plane, plane, c[ch]);
  }

 private:
  absl::optional<Vec3> colour_;  // replaces the prompt's colour when set
  Vec3 fallback_;
};

class RegionStage : public GaussianPriorStage {
 public:
  RegionStage(StageInfo info, double sigma, double fraction, Vec3 region, Vec3 base)
      : GaussianPriorStage(std::move(info), sigma),
        fraction_(fraction),
        region_colour_(region),
        base_colour_(base) {}

 protected:
  void FillTarget(const std::string& prompt, const float* image, float* target) const override {
    const std::string text = absl::AsciiStrToLower(prompt);
    const size_t with = text.find(" with ");
    const absl::string_view object = absl::string_view(text).substr(0, with);
    const absl::string_view edit =
        with == std::string::npos ? absl::string_view() : absl::string_view(text).substr(with);
    const Vec3 region = LastColourWord(edit).value_or(region_colour_);
    const std::vector<std::string> words = PromptWords(object);
    const bool gray = std::find(words.begin(), words.end(), "gray") != words.end() ||
                      std::find(words.begin(), words.end(), "grey") != words.end();
    const Vec3 outside = gray ? kGrayColour : base_colour_;

    const int res = info().resolution;
    const size_t plane = size_t(res) * res;
    auto on_object = [&](size_t p) {
      return image[p] < kWhiteThreshold || image[plane + p] < kWhiteThreshold ||
             image[2 * plane + p] < kWhiteThreshold;
    };
    int ymin = res, ymax = -1;
    for (size_t p = 0; p < plane; ++p) {
      if (!on_object(p)) continue;
      ymin = std::min(ymin, int(p / res));
      ymax = std::max(ymax, int(p / res));
    }
    const double region_rows = fraction_ * (ymax - ymin + 1);
    for (size_t p = 0; p < plane; ++p) {
      Vec3 c{1.f, 1.f, 1.f};
      if (on_object(p)) c = int(p / res) - ymin < region_rows ? region : outside;
      for (int ch = 0; ch < 3; ++ch) target[ch * plane + p] = c[ch];
    }
  }

 private:
  double fraction_;
  Vec3 region_colour_;  // when the prompt names no colour after " with "
  Vec3 base_colour_;    // outside the region when the prompt's object is not gray
};

}  // namespace

absl::StatusOr<std::unique_ptr<CascadeStage>> CreateZeroStage(StageInfo info,
                                                            const StageParams& params) {
  ASSIGN_OR_RETURN(const ParamReader reader, ParamReader::Make("zero", params, {}));
  ASSIGN_OR_RETURN(info.max_batch, reader.MaxBatch());
  info.model_id = "mock:zero";
  return std::make_unique<ZeroStage>(std::move(info));
}

absl::StatusOr<std::unique_ptr<CascadeStage>> CreateGaussianStage(StageInfo info,
                                                                const StageParams& params) {
  ASSIGN_OR_RETURN(const ParamReader reader,
                   ParamReader::Make("gaussian", params, {"colour", "fallback_colour", "sigma"}));
  ASSIGN_OR_RETURN(info.max_batch, reader.MaxBatch());
  ASSIGN_OR_RETURN(const double sigma, reader.Number("sigma", kDefaultSigma, 1e-3, 10.0));
  ASSIGN_OR_RETURN(const Vec3 fallback, reader.Colour("fallback_colour", kDefaultFallbackColour));
  absl::optional<Vec3> colour;
  if (reader.Has("colour")) {
    ASSIGN_OR_RETURN(colour, reader.Colour("colour", fallback));
  }
  info.model_id =
      absl::StrFormat("mock:gaussian sigma=%g colour=%s fallback_colour=%s", sigma,
                      colour ? FormatColour(*colour) : "prompt", FormatColour(fallback));
  return std::make_unique<GaussianStage>(std::move(info), sigma, colour, fallback);
}

absl::StatusOr<std::unique_ptr<CascadeStage>> CreateRegionStage(StageInfo info,
                                                              const StageParams& params) {
  ASSIGN_OR_RETURN(
      const ParamReader reader,
      ParamReader::Make("region", params, {"base_colour", "fraction", "region_colour", "sigma"}));
  ASSIGN_OR_RETURN(info.max_batch, reader.MaxBatch());
  ASSIGN_OR_RETURN(const double sigma, reader.Number("sigma", kDefaultSigma, 1e-3, 10.0));
  ASSIGN_OR_RETURN(const double fraction, reader.Number("fraction", kDefaultFraction, 0.0, 1.0));
  ASSIGN_OR_RETURN(const Vec3 region, reader.Colour("region_colour", kHighlightColour));
  ASSIGN_OR_RETURN(const Vec3 base, reader.Colour("base_colour", kDefaultBaseColour));
  info.model_id =
      absl::StrFormat("mock:region sigma=%g fraction=%g region_colour=%s base_colour=%s", sigma,
                      fraction, FormatColour(region), FormatColour(base));
  return std::make_unique<RegionStage>(std::move(info), sigma, fraction, region, base);
}

}  // namespace pb
