// The `tiny` cascade stage: one stage of the project's own prior (scorer/models/tiny) scoring
// renders with classifier-free guidance in the authors' form, eps_hat = eps_c + g (eps_c - eps_u),
// as every learned backend (docs/tiny-prior.md).
#include <ATen/Parallel.h>

#include <algorithm>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/rng.h"
#include "scorer/cascade_stage.h"
#include "scorer/tiny_prior.h"
#include "scorer/tiny_stage.h"
#include "scorer/tiny_unet.h"
#include "scorer/torch_placement.h"

namespace pb {
namespace {

absl::StatusOr<double> NumberParam(const std::map<std::string, std::string>& params, const std::string& key,
                                   double fallback, double lo, double hi) {
  const auto it = params.find(key);
  if (it == params.end()) return fallback;
  double v;
  if (!absl::SimpleAtod(it->second, &v) || !(v >= lo && v <= hi))
    return absl::InvalidArgumentError(
        absl::StrCat("params.", key, ": expected a number in [", lo, ", ", hi, "], got '", it->second, "'"));
  return v;
}

class TinyStage : public CascadeStage {
 public:
  TinyStage(StageInfo info, TinyPriorConfig prior, TinyStageNet net, double guidance, int threads, ZsOrder zs_order,
            TorchPlacement placement)
      : info_(std::move(info)),
        prior_(std::move(prior)),
        net_(std::move(net)),
        guidance_(guidance),
        threads_(threads),
        zs_order_(zs_order),
        placement_(placement) {}

  const StageInfo& info() const override { return info_; }

  absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) override {
    return std::move(ScoreMany({&request}).front());
  }

  // Valid requests share forwards of at most max_batch views; an invalid one fails alone.
  std::vector<absl::StatusOr<ImageBatch>> ScoreMany(const std::vector<const ScoreRequest*>& requests) override {
    return ScoreInGroups(info_, requests, [this](const std::vector<const ScoreRequest*>& batch) {
      return absl::StatusOr<std::vector<ImageBatch>>(Forward(batch));
    });
  }

 private:
  // Noises every view as the request's seeds say, then one forward of [conditional; unconditional].
  std::vector<ImageBatch> Forward(const std::vector<const ScoreRequest*>& requests) {
    if (threads_ > 0 && at::get_num_threads() != threads_) at::set_num_threads(threads_);
    c10::InferenceMode inference;
    const int64_t res = info_.resolution, low = info_.lower_resolution;
    const size_t plane = size_t(3 * res * res), low_plane = size_t(3 * low * low);
    int64_t n = 0;
    for (const ScoreRequest* r : requests) n += r->images.batch;
    torch::Tensor z_t = torch::empty({n, 3, res, res}), eps_t = torch::empty({n, 3, res, res});
    torch::Tensor z_s = info_.stage > 1 ? torch::empty({n, 3, low, low}) : torch::Tensor();
    std::vector<int64_t> t(2 * n), s(2 * n), tokens;
    std::vector<float> x(std::max(plane, low_plane)), eps_s(low_plane);
    int64_t v = 0;
    for (const ScoreRequest* r : requests) {
      const std::vector<int64_t> ids = TokenizePrompt(prior_, r->prompt);
      for (int b = 0; b < r->images.batch; ++b, ++v) {
        const uint64_t seed = r->noise_seeds[b];
        NoiseView(info_.schedule, r->images.image(b), r->t[b], seed, kNoiseT, plane, x.data(), eps_t.data_ptr<float>() + v * plane,
              z_t.data_ptr<float>() + v * plane);
        t[v] = t[n + v] = r->t[b];
        if (info_.stage > 1) {
          // The trained order (prior.json's z_s_order): noise at the low resolution; the net upsamples.
          if (zs_order_ == ZsOrder::kNoiseThenUpsample)
            NoiseView(info_.schedule, r->lower_images.image(b), r->s[b], seed, kNoiseS, low_plane, x.data(),
                      eps_s.data(), z_s.data_ptr<float>() + v * low_plane);
          s[v] = s[n + v] = r->s[b];
        }
        tokens.insert(tokens.end(), ids.begin(), ids.end());
      }
    }
    // IF's order: z_s already at R x R, which the net's own upsampling leaves as it is.
    if (info_.stage > 1 && zs_order_ == ZsOrder::kUpsampleThenNoise) z_s = MakeZs(info_, zs_order_, requests);
    tokens.resize(size_t(2 * n) * prior_.max_tokens, 0);  // the unconditional half: empty prompts
    // On the CPU in fp32 these are no-ops.
    const c10::Device dev = placement_.device;
    const c10::ScalarType dt = placement_.dtype;
    const torch::Tensor tok = torch::tensor(tokens, torch::kInt64).view({2 * n, prior_.max_tokens}).to(dev);
    const torch::Tensor tt = torch::tensor(t, torch::kInt64).to(dev);
    const torch::Tensor zz = torch::cat({z_t, z_t}).to(dev, dt);
    const torch::Tensor eps2 =
        (info_.stage > 1 ? net_(zz, tt, tok, torch::cat({z_s, z_s}).to(dev, dt), torch::tensor(s, torch::kInt64).to(dev))
                         : net_(zz, tt, tok))
            .to(torch::kCPU, torch::kFloat);
    const torch::Tensor eps_c = eps2.slice(0, 0, n), eps_u = eps2.slice(0, n, 2 * n);
    // eps_c + g (eps_c - eps_u), written as eps_u + (g + 1) (eps_c - eps_u): the same value, and
    // bit for bit the form the committed preset was tuned with (its old g + 1 = 100).
    const torch::Tensor residual = (eps_u + (guidance_ + 1) * (eps_c - eps_u) - eps_t).contiguous();
    std::vector<ImageBatch> out;
    const float* data = residual.data_ptr<float>();
    for (const ScoreRequest* r : requests) {
      ImageBatch& b = out.emplace_back(r->images.batch, 3, int(res), int(res));
      std::copy_n(data, b.data.size(), b.data.data());
      data += b.data.size();
    }
    return out;
  }

  const StageInfo info_;
  const TinyPriorConfig prior_;
  TinyStageNet net_;
  const double guidance_;
  const int threads_;
  const ZsOrder zs_order_;
  const TorchPlacement placement_;
};

absl::StatusOr<std::unique_ptr<CascadeStage>> CreateTinyStage(const StageConfig& config) {
  static const std::vector<std::string> kKeys = {"device", "dtype", "guidance_scale", "max_batch", "num_threads",
                                                 "weights"};
  for (const auto& [key, value] : config.params)
    if (std::find(kKeys.begin(), kKeys.end(), key) == kKeys.end())
      return absl::InvalidArgumentError(absl::StrCat("params: unknown key '", key,
                                                     "' for stage type 'tiny' (valid: ", absl::StrJoin(kKeys, ", "), ")"));
  const auto w = config.params.find("weights");
  const std::string folder = w == config.params.end() ? DefaultTinyPriorFolder() : w->second;
  ASSIGN_OR_RETURN(const TinyPriorConfig prior, ReadTinyPriorConfig(folder));
  if (config.stage < 1 || config.stage > int(prior.stages.size()))
    return absl::InvalidArgumentError(absl::StrCat(folder, ": the tiny prior has stages 1 and 2, not ", config.stage));
  const TinyStageConfig& sc = prior.stages[config.stage - 1];
  if (config.resolution != sc.resolution || config.lower_resolution != sc.lower_resolution)
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: stage %d of the tiny prior scores %dx%d renders (over %d), not %dx%d (over %d): use stage "
        "resolutions %d,%d",
        folder, config.stage, sc.resolution, sc.resolution, sc.lower_resolution, config.resolution,
        config.resolution, config.lower_resolution, prior.stages[0].resolution, prior.stages[1].resolution));
  if (config.schedule != prior.schedule)
    return absl::InvalidArgumentError(
        absl::StrCat(folder, ": the tiny prior was trained with the ", prior.schedule, " schedule, not ", config.schedule));
  ASSIGN_OR_RETURN(const double guidance, NumberParam(config.params, "guidance_scale", prior.guidance_scale, 0, 1e4));
  ASSIGN_OR_RETURN(const double max_batch, NumberParam(config.params, "max_batch", 64, 1, 4096));
  ASSIGN_OR_RETURN(const double threads, NumberParam(config.params, "num_threads", 0, 0, 256));
  ASSIGN_OR_RETURN(const ZsOrder zs_order, ParseZsOrder(prior.z_s_order));
  ASSIGN_OR_RETURN(const TorchPlacement placement, ReadTorchPlacement(config.params, "tiny", torch::kFloat));
  ASSIGN_OR_RETURN(TinyStageNet net, LoadTinyStage(folder, prior, config.stage));
  if (placement.device != c10::Device(c10::kCPU) || placement.dtype != torch::kFloat) {
    net->to(placement.device, placement.dtype);
    net->abar = net->abar.to(placement.device, placement.dtype);  // a plain member, not a buffer
  }
  ASSIGN_OR_RETURN(NoiseSchedule schedule, MakeSchedule(prior.schedule, prior.num_timesteps));
  StageInfo info;
  info.stage = config.stage;
  info.resolution = sc.resolution;
  info.lower_resolution = sc.lower_resolution;
  info.schedule = std::move(schedule);
  info.max_batch = int(max_batch);
  info.model_id = absl::StrFormat("tiny:%s stage=%d guidance_scale=%g %s", folder, config.stage, guidance,
                                  placement.Describe());
  if (config.stage > 1) absl::StrAppend(&info.model_id, " z_s_order=", ZsOrderName(zs_order));
  info.vocabulary.assign(prior.vocabulary.begin() + 2, prior.vocabulary.end());  // less <pad>, <unk>
  info.max_prompt_words = prior.max_tokens;
  return std::make_unique<TinyStage>(std::move(info), prior, std::move(net), guidance, int(threads), zs_order,
                                     placement);
}

}  // namespace

void RegisterTinyBackend() { RegisterStageBackend("tiny", CreateTinyStage); }

}  // namespace pb
