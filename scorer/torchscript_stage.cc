#include "scorer/torchscript_stage.h"

#include <ATen/Parallel.h>
#include <torch/script.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/rng.h"
#include "common/structured_text.h"
#include "nlohmann/json.hpp"
#include "scorer/internal/text_encoder.h"
#include "scorer/torch_placement.h"

namespace pb {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

constexpr char kManifestFile[] = "manifest.json";
constexpr char kUNetFile[] = "unet.pt";
constexpr char kTextEncoderFile[] = "text_encoder.pt";
constexpr char kTokenizerFile[] = "tokenizer.model";

constexpr int kDefaultMaxBatch = 64;
constexpr int kMaxMaxBatch = 4096;
constexpr int kDefaultTextCacheSize = 64;
constexpr int kMaxResolution = 4096;

std::string ShapeString(const torch::Tensor& tensor) {
  return absl::StrCat("[", absl::StrJoin(tensor.sizes(), ","), "]");
}

// Typed access to the manifest's keys; messages name the file and the key.
class ManifestReader {
 public:
  ManifestReader(const Json& json, std::string path) : json_(json), path_(std::move(path)) {}

  absl::StatusOr<int> Int(const char* key, int lo, int hi) const {
    ASSIGN_OR_RETURN(const Json* value, Find(key));
    if (!value->is_number_integer() || value->get<int64_t>() < lo || value->get<int64_t>() > hi) {
      return Invalid(key, absl::StrCat("an integer in [", lo, ", ", hi, "]"), *value);
    }
    return value->get<int>();
  }

  absl::StatusOr<double> Number(const char* key, double lo, double hi) const {
    ASSIGN_OR_RETURN(const Json* value, Find(key));
    if (!value->is_number() || !(value->get<double>() >= lo && value->get<double>() <= hi)) {
      return Invalid(key, absl::StrCat("a number in [", lo, ", ", hi, "]"), *value);
    }
    return value->get<double>();
  }

  // A non-empty string, one of `allowed` unless it is empty.
  absl::StatusOr<std::string> String(const char* key,
                                     const std::vector<std::string>& allowed = {}) const {
    ASSIGN_OR_RETURN(const Json* value, Find(key));
    const bool ok = value->is_string() && !value->get<std::string>().empty() &&
                    (allowed.empty() || std::find(allowed.begin(), allowed.end(),
                                                  value->get<std::string>()) != allowed.end());
    if (!ok) {
      const std::string expected =
          allowed.empty() ? std::string("a non-empty string")
                          : absl::StrCat("one of \"", absl::StrJoin(allowed, "\", \""), "\"");
      return Invalid(key, expected, *value);
    }
    return value->get<std::string>();
  }

  bool Has(const char* key) const { return json_.find(key) != json_.end(); }

  absl::Status Error(const std::string& message) const {
    return absl::InvalidArgumentError(absl::StrCat(path_, ": ", message));
  }

 private:
  absl::StatusOr<const Json*> Find(const char* key) const {
    const auto it = json_.find(key);
    if (it == json_.end()) return Error(absl::StrCat("missing key '", key, "'"));
    return &*it;
  }

  absl::Status Invalid(const char* key, const std::string& expected, const Json& value) const {
    return Error(absl::StrCat("'", key, "' must be ", expected, ", got ", value.dump()));
  }

  const Json& json_;
  std::string path_;
};

// StageConfig::params of this backend; unknown keys are an error.
class ParamReader {
 public:
  static absl::StatusOr<ParamReader> Make(const std::map<std::string, std::string>& params) {
    static const std::vector<std::string> kKeys = {"device",      "dtype",      "guidance_scale",
                                                   "max_batch",   "model",      "num_threads",
                                                   "text_cache_size"};
    for (const auto& [key, value] : params) {
      if (std::find(kKeys.begin(), kKeys.end(), key) == kKeys.end()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "params: unknown key '", key,
            "' for stage type 'torchscript' (valid: ", absl::StrJoin(kKeys, ", "), ")"));
      }
    }
    return ParamReader(params);
  }

  const std::string* Find(const std::string& key) const {
    const auto it = params_.find(key);
    return it == params_.end() ? nullptr : &it->second;
  }

  absl::StatusOr<int> Int(const std::string& key, int fallback, int lo, int hi) const {
    const std::string* text = Find(key);
    if (text == nullptr) return fallback;
    int value;
    if (!absl::SimpleAtoi(*text, &value) || value < lo || value > hi) {
      return absl::InvalidArgumentError(absl::StrCat("params.", key, ": expected an integer in [",
                                                     lo, ", ", hi, "], got '", *text, "'"));
    }
    return value;
  }

  absl::StatusOr<double> GuidanceScale(double fallback) const {
    const std::string* text = Find("guidance_scale");
    if (text == nullptr) return fallback;
    double value;
    if (!absl::SimpleAtod(*text, &value) || !std::isfinite(value) || value < 0.0) {
      return absl::InvalidArgumentError(
          absl::StrCat("params.guidance_scale: expected a finite number >= 0, got '", *text, "'"));
    }
    return value;
  }

 private:
  explicit ParamReader(const std::map<std::string, std::string>& params) : params_(params) {}
  const std::map<std::string, std::string>& params_;
};

// The folder must hold all four files; one message lists every missing one.
absl::Status CheckModelFolder(const std::string& folder) {
  std::error_code error;
  if (!fs::is_directory(folder, error)) {
    return absl::NotFoundError(absl::StrCat("params.model: '", folder, "' is not a directory"));
  }
  std::vector<std::string> missing;
  for (const char* file : {kManifestFile, kUNetFile, kTextEncoderFile, kTokenizerFile}) {
    if (!fs::is_regular_file(fs::path(folder) / file, error)) missing.push_back(file);
  }
  if (missing.empty()) return absl::OkStatus();
  return absl::NotFoundError(absl::StrCat(folder, ": missing ", absl::StrJoin(missing, ", "),
                                          " (a model folder holds ", kManifestFile, ", ", kUNetFile,
                                          ", ", kTextEncoderFile, " and ", kTokenizerFile,
                                          "; see docs/torchscript-backend.md)"));
}

// Checks that the UNet's forward takes the stage's inputs, before any request needs it.
absl::StatusOr<torch::jit::Module> LoadUNet(const std::string& path, int stage,
                                            const TorchPlacement& placement) {
  torch::jit::Module module;
  try {
    // Straight onto the device, so float16 weights never pass through host memory as float32.
    module = torch::jit::load(path, placement.device);
    module.eval();
    // CPU LibTorch 1.13 has no float16 convolution, GroupNorm or matmul kernels: fp32 there.
    module.to(placement.dtype);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot load the TorchScript UNet: ", e.what()));
  }
  const auto forward = module.find_method("forward");
  if (!forward) return absl::InvalidArgumentError(absl::StrCat(path, ": has no forward method"));
  const std::vector<c10::Argument>& arguments = forward->function().getSchema().arguments();
  const size_t expected = stage == 1 ? 3 : 4;
  if (arguments.size() != expected + 1) {  // + self
    std::vector<std::string> names;
    for (size_t i = 1; i < arguments.size(); ++i) names.push_back(arguments[i].name());
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": forward(", absl::StrJoin(names, ", "), ") takes ",
                     arguments.size() - 1, " inputs; stage ", stage, " needs ", expected,
                     stage == 1 ? " (sample, timestep, encoder_hidden_states)"
                                : " (sample, timestep, encoder_hidden_states, class_labels)"));
  }
  return module;
}

// z = sqrt(abar) x + sqrt(1 - abar) eps with x = 2 image - 1 and eps redrawn from (seed,
// stream), exactly as the mock stages do; `x` is scratch of n floats.
class TorchScriptStage : public CascadeStage {
 public:
  TorchScriptStage(StageInfo info, double guidance_scale, ZsOrder zs_order,
                   TorchPlacement placement, std::string unet_path, torch::jit::Module unet,
                   std::unique_ptr<TextEncoder> text, torch::Tensor uncond)
      : info_(std::move(info)),
        guidance_scale_(guidance_scale),
        zs_order_(zs_order),
        placement_(placement),
        unet_path_(std::move(unet_path)),
        unet_(std::move(unet)),
        text_(std::move(text)),
        uncond_(std::move(uncond)) {}

  const StageInfo& info() const override { return info_; }

  absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) override {
    return std::move(ScoreMany({&request}).front());
  }

  // Valid requests share forwards of at most max_batch views (2 max_batch with the
  // unconditional half); an invalid one fails alone.
  std::vector<absl::StatusOr<ImageBatch>> ScoreMany(
      const std::vector<const ScoreRequest*>& requests) override {
    return ScoreInGroups(info_, requests, [this](const std::vector<const ScoreRequest*>& batch) { return Forward(batch); });
  }

 private:
  // One UNet call with the batch [text; uncond] over every view of `requests`.
  absl::StatusOr<std::vector<ImageBatch>> Forward(
      const std::vector<const ScoreRequest*>& requests) {
    c10::InferenceMode inference;
    const int64_t res = info_.resolution;
    const size_t plane = size_t(3 * res * res);
    int64_t n = 0;
    for (const ScoreRequest* request : requests) n += request->images.batch;

    torch::Tensor z_t = torch::empty({n, 3, res, res}, torch::kFloat);
    torch::Tensor eps_t = torch::empty({n, 3, res, res}, torch::kFloat);
    std::vector<int64_t> t(2 * n), s(2 * n);
    std::vector<torch::Tensor> texts;
    std::vector<float> x(plane);
    int64_t v = 0;
    for (const ScoreRequest* request : requests) {
      ASSIGN_OR_RETURN(const torch::Tensor text, text_->Embed(request->prompt));
      for (int b = 0; b < request->images.batch; ++b, ++v) {
        const uint64_t seed = request->noise_seeds[b];
        NoiseView(info_.schedule, request->images.image(b), request->t[b], seed, kNoiseT, plane,
                  x.data(), eps_t.data_ptr<float>() + v * plane, z_t.data_ptr<float>() + v * plane);
        t[v] = t[n + v] = request->t[b];
        if (info_.stage > 1) s[v] = s[n + v] = request->s[b];
        texts.push_back(text);
      }
    }

    // IF-II's second input: z_s at this stage's resolution, in the manifest's z_s_order (IF's:
    // the clean low image upsampled, then noised at R x R).
    const torch::Tensor sample =
        info_.stage > 1 ? torch::cat({z_t, MakeZs(info_, zs_order_, requests)}, 1) : z_t;
    const torch::Tensor hidden =
        torch::cat({torch::stack(texts), uncond_.expand({n, uncond_.size(0), uncond_.size(1)})});
    // On the CPU in fp32 these are no-ops; on a GPU one host-to-device copy per forward.
    const c10::Device device = placement_.device;
    const c10::ScalarType dtype = placement_.dtype;
    std::vector<torch::jit::IValue> inputs = {
        torch::cat({sample, sample}).to(device, dtype),
        torch::tensor(t, torch::kInt64).to(device), hidden.to(device, dtype)};
    if (info_.stage > 1) inputs.emplace_back(torch::tensor(s, torch::kInt64).to(device));

    torch::Tensor out;
    try {
      std::lock_guard<std::mutex> lock(unet_mutex_);
      torch::jit::IValue result = unet_.forward(std::move(inputs));
      if (result.isTuple()) result = result.toTupleRef().elements().at(0);
      if (!result.isTensor()) {
        return absl::InternalError(
            absl::StrCat(unet_path_, ": forward returned ", result.tagKind(), ", not a tensor"));
      }
      out = result.toTensor().to(torch::kCPU, torch::kFloat);
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat(unet_path_, ": forward failed: ", e.what()));
    }
    if (out.dim() != 4 || out.size(0) != 2 * n || out.size(1) < 3 || out.size(2) != res ||
        out.size(3) != res) {
      return absl::InternalError(absl::StrCat(unet_path_, ": returned ", ShapeString(out),
                                              ", expected [", 2 * n, ",6,", res, ",", res, "]"));
    }

    // The first 3 channels are the noise (the rest is IF's learned variance).
    const torch::Tensor eps = out.to(torch::kFloat).slice(1, 0, 3);
    const torch::Tensor eps_text = eps.slice(0, 0, n), eps_uncond = eps.slice(0, n, 2 * n);
    const torch::Tensor eps_hat = eps_text + guidance_scale_ * (eps_text - eps_uncond);
    const torch::Tensor residual = (eps_hat - eps_t).contiguous();

    std::vector<ImageBatch> residuals;
    const float* data = residual.data_ptr<float>();
    for (const ScoreRequest* request : requests) {
      ImageBatch& r = residuals.emplace_back(request->images.batch, 3, res, res);
      std::copy_n(data, r.data.size(), r.data.data());
      data += r.data.size();
    }
    return residuals;
  }

  const StageInfo info_;
  const double guidance_scale_;
  const ZsOrder zs_order_;
  const TorchPlacement placement_;
  const std::string unet_path_;  // for error messages
  std::mutex unet_mutex_;
  torch::jit::Module unet_;
  std::unique_ptr<TextEncoder> text_;
  const torch::Tensor uncond_;  // embedding of the empty prompt, [max_length, D]
};

}  // namespace

absl::StatusOr<TorchScriptManifest> ReadTorchScriptManifest(const std::string& folder) {
  const std::string path = (fs::path(folder) / kManifestFile).string();
  std::ifstream file(path);
  if (!file) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::stringstream text;
  text << file.rdbuf();
  ASSIGN_OR_RETURN(const Json json, ParseJsonTextSorted(text.str(), path));
  ManifestReader reader(json, path);
  if (!json.is_object()) return reader.Error("expected a JSON object");
  static const std::vector<std::string> kKeys = {
      "dtype",         "guidance_scale", "lower_resolution", "max_length", "model_id",
      "num_timesteps", "resolution",     "schedule",         "stage",      "text_dim",
      "z_s_order",     "compute_dtype"};
  for (const auto& item : json.items()) {
    if (std::find(kKeys.begin(), kKeys.end(), item.key()) == kKeys.end()) {
      return reader.Error(
          absl::StrCat("unknown key '", item.key(), "' (valid: ", absl::StrJoin(kKeys, ", "), ")"));
    }
  }
  TorchScriptManifest m;
  ASSIGN_OR_RETURN(m.stage, reader.Int("stage", 1, 2));
  ASSIGN_OR_RETURN(m.resolution, reader.Int("resolution", 1, kMaxResolution));
  ASSIGN_OR_RETURN(m.lower_resolution, reader.Int("lower_resolution", 0, kMaxResolution));
  ASSIGN_OR_RETURN(m.schedule, reader.String("schedule"));
  ASSIGN_OR_RETURN(m.num_timesteps, reader.Int("num_timesteps", 1, 100000));
  ASSIGN_OR_RETURN(m.dtype, reader.String("dtype", {"float32", "float16"}));
  ASSIGN_OR_RETURN(m.guidance_scale, reader.Number("guidance_scale", 0.0, 1e6));
  ASSIGN_OR_RETURN(m.text_dim, reader.Int("text_dim", 1, 1 << 16));
  ASSIGN_OR_RETURN(m.max_length, reader.Int("max_length", 2, 4096));
  ASSIGN_OR_RETURN(m.model_id, reader.String("model_id"));
  // Optional: float32 (what a graph traced in float32 runs in) unless the folder says otherwise.
  if (reader.Has("compute_dtype")) {
    ASSIGN_OR_RETURN(m.compute_dtype, reader.String("compute_dtype", {"float32", "float16"}));
  }
  // Optional: IF's order unless the folder says otherwise.
  if (reader.Has("z_s_order")) {
    ASSIGN_OR_RETURN(m.z_s_order,
                     reader.String("z_s_order", {"upsample_then_noise", "noise_then_upsample"}));
  }
  if (m.stage == 1 && m.lower_resolution != 0) {
    return reader.Error(
        absl::StrCat("'lower_resolution' must be 0 for stage 1, got ", m.lower_resolution));
  }
  if (m.stage == 2 && (m.lower_resolution < 1 || m.lower_resolution > m.resolution)) {
    return reader.Error(absl::StrCat("'lower_resolution' must be in [1, ", m.resolution,
                                     "] for stage 2, got ", m.lower_resolution));
  }
  if (const absl::StatusOr<NoiseSchedule> schedule = MakeSchedule(m.schedule, m.num_timesteps);
      !schedule.ok()) {
    return reader.Error(std::string(schedule.status().message()));
  }
  return m;
}

absl::StatusOr<std::unique_ptr<CascadeStage>> CreateTorchScriptStage(const StageConfig& config) {
  ASSIGN_OR_RETURN(const ParamReader params, ParamReader::Make(config.params));
  const std::string* folder = params.Find("model");
  if (folder == nullptr) {
    return absl::InvalidArgumentError(
        "params.model: required for stage type 'torchscript' (the model folder)");
  }
  RETURN_IF_ERROR(CheckModelFolder(*folder));
  ASSIGN_OR_RETURN(const TorchScriptManifest manifest, ReadTorchScriptManifest(*folder));
  const std::string manifest_path = (fs::path(*folder) / kManifestFile).string();
  auto mismatch = [&](const char* field, const auto& wanted, const auto& held) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": the config asks for ", wanted, ", ", manifest_path, " has ", held));
  };
  if (config.stage != manifest.stage) return mismatch("stage", config.stage, manifest.stage);
  if (config.resolution != manifest.resolution) {
    return mismatch("resolution", config.resolution, manifest.resolution);
  }
  if (config.lower_resolution != manifest.lower_resolution) {
    return mismatch("lower_resolution", config.lower_resolution, manifest.lower_resolution);
  }
  StageInfo info;
  info.stage = manifest.stage;
  info.resolution = manifest.resolution;
  info.lower_resolution = manifest.lower_resolution;
  ASSIGN_OR_RETURN(info.schedule, MakeSchedule(manifest.schedule, manifest.num_timesteps));
  ASSIGN_OR_RETURN(const NoiseSchedule wanted, MakeSchedule(config.schedule));
  if (wanted.name != info.schedule.name) {
    return mismatch("schedule", wanted.name, info.schedule.name);
  }
  ASSIGN_OR_RETURN(info.max_batch, params.Int("max_batch", kDefaultMaxBatch, 1, kMaxMaxBatch));
  ASSIGN_OR_RETURN(const int cache_size,
                   params.Int("text_cache_size", kDefaultTextCacheSize, 0, 1 << 20));
  ASSIGN_OR_RETURN(const double guidance_scale, params.GuidanceScale(manifest.guidance_scale));
  if (params.Find("num_threads") != nullptr) {
    ASSIGN_OR_RETURN(const int threads, params.Int("num_threads", 0, 1, 1024));
    at::set_num_threads(threads);
  }
  ASSIGN_OR_RETURN(const ZsOrder zs_order, ParseZsOrder(manifest.z_s_order));
  const c10::ScalarType compute = manifest.compute_dtype == "float16" ? torch::kHalf : torch::kFloat;
  ASSIGN_OR_RETURN(const TorchPlacement placement,
                   ReadTorchPlacement(config.params, "torchscript", compute));
  // A traced graph keeps the casts it was traced with (diffusers casts the time embedding to the
  // sample's dtype), so it runs in the dtype it was traced in and no other.
  if (placement.dtype != compute) {
    return absl::FailedPreconditionError(absl::StrCat(
        manifest_path, ": the UNet was traced to compute in ", manifest.compute_dtype,
        " (manifest compute_dtype), not in ", placement.dtype == torch::kHalf ? "fp16" : "fp32",
        compute == torch::kHalf
            ? ": a float16 graph runs on a GPU only (dtype=fp16, device=cuda:N); for the CPU "
              "export with --compute-dtype float32"
            : ": for dtype=fp16 export with --compute-dtype float16 on a CUDA machine "
              "(docs/torchscript-backend.md)"));
  }
  info.model_id = absl::StrFormat("torchscript:%s guidance_scale=%g %s", manifest.model_id,
                                  guidance_scale, placement.Describe());
  if (info.stage > 1) absl::StrAppend(&info.model_id, " z_s_order=", ZsOrderName(zs_order));

  TextEncoder::Options options;
  options.max_length = manifest.max_length;
  options.text_dim = manifest.text_dim;
  options.cache_size = size_t(cache_size);
  ASSIGN_OR_RETURN(std::unique_ptr<TextEncoder> text,
                   TextEncoder::Load((fs::path(*folder) / kTokenizerFile).string(),
                                     (fs::path(*folder) / kTextEncoderFile).string(), options));
  ASSIGN_OR_RETURN(torch::Tensor uncond, text->Embed(""));
  const std::string unet_path = (fs::path(*folder) / kUNetFile).string();
  ASSIGN_OR_RETURN(torch::jit::Module unet, LoadUNet(unet_path, manifest.stage, placement));
  return std::make_unique<TorchScriptStage>(std::move(info), guidance_scale, zs_order, placement,
                                            unet_path, std::move(unet), std::move(text),
                                            std::move(uncond));
}

void RegisterTorchScriptBackend() { RegisterStageBackend("torchscript", CreateTorchScriptStage); }

}  // namespace pb
