// Trains the tiny prior's two stages side by side (one thread each): epsilon prediction with
// classifier-free-guidance dropout, AdamW with warmup and cosine decay, an EMA of the weights,
// and resumable checkpoints whose per-step random draws depend only on (seed, stage, step).
#include <ATen/Parallel.h>
#include <ATen/CPUGeneratorImpl.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <atomic>
#include <set>
#include <sstream>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/atomic_file.h"
#include "common/progress.h"
#include "common/rng.h"
#include "prior/prior_training.h"
#include "scorer/colour_words.h"
#include "scorer/tiny_prior.h"
#include "scorer/tiny_unet.h"

namespace pb {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> Vocabulary(const PriorTrainingData& data) {
  std::set<std::string> words;
  for (const std::string& c : *data.captions)
    for (std::string& w : PromptWords(c)) words.insert(std::move(w));
  for (const std::string& c : data.held_out_captions)
    for (std::string& w : PromptWords(c)) words.insert(std::move(w));
  return {words.begin(), words.end()};
}

// Everything one stage's thread needs, shared read-only.
struct Shared {
  const PriorTrainingOptions* options;
  const TinyPriorConfig* prior;
  torch::Tensor images[2];  // [N,3,R,R] in [-1,1] per stage
  torch::Tensor tokens;     // [N,L]
  torch::Tensor abar;       // [T] float
  std::mutex mu;            // progress, log, first error
  ProgressBar* progress = nullptr;
  int done[2] = {0, 0};
  double loss[2] = {0, 0};
  std::ofstream* log = nullptr;
  absl::Status error;
  const std::function<bool()>* should_stop;
  std::atomic<bool> stop{false};
};

std::string CheckpointPath(const PriorTrainingOptions& o, int stage) {
  return (fs::path(o.out) / "checkpoint" / absl::StrCat("stage", stage, "-train.pt")).string();
}

void CopyInto(TinyStageNet& to, TinyStageNet& from) {
  torch::NoGradGuard no_grad;
  auto dst = to->parameters(), src = from->parameters();
  for (size_t i = 0; i < dst.size(); ++i) dst[i].copy_(src[i]);
}

absl::Status SaveTrainState(const std::string& path, TinyStageNet& net, TinyStageNet& ema,
                            torch::optim::AdamW& opt, int step) {
  std::ostringstream bytes;
  try {
    torch::serialize::OutputArchive archive, a_net, a_ema, a_opt;
    net->save(a_net);
    ema->save(a_ema);
    opt.save(a_opt);
    archive.write("net", a_net);
    archive.write("ema", a_ema);
    archive.write("optimizer", a_opt);
    archive.write("step", torch::tensor(int64_t(step)));
    archive.save_to(bytes);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(path, ": ", e.what()));
  }
  return WriteFileAtomic(path, bytes.str());
}

absl::StatusOr<int> LoadTrainState(const std::string& path, TinyStageNet& net, TinyStageNet& ema,
                                   torch::optim::AdamW& opt) {
  try {
    torch::serialize::InputArchive archive, a_net, a_ema, a_opt;
    archive.load_from(path);
    archive.read("net", a_net);
    archive.read("ema", a_ema);
    archive.read("optimizer", a_opt);
    net->load(a_net);
    ema->load(a_ema);
    opt.load(a_opt);
    torch::Tensor step;
    archive.read("step", step);
    return int(step.item<int64_t>());
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": cannot resume from this checkpoint: ", e.what()));
  }
}

double LearningRate(const PriorTrainingOptions& o, int stage, int step) {
  const int total = o.steps[stage - 1];
  if (step < o.warmup) return o.learning_rate * (step + 1) / o.warmup;
  const double progress = double(step - o.warmup) / std::max(1, total - o.warmup);
  return o.learning_rate * (0.1 + 0.9 * 0.5 * (1 + std::cos(M_PI * std::min(1.0, progress))));
}

bool WarmStarts(const PriorTrainingOptions& o, int stage) {
  return !o.init_from.empty() && std::find(o.init_stages.begin(), o.init_stages.end(), stage) != o.init_stages.end();
}

// A stage of 0 steps is not trained, so it must come from init_from.
absl::Status UntrainedStagesWarmStart(const PriorTrainingOptions& o) {
  for (int stage = 1; stage <= 2; ++stage)
    if (o.steps.at(stage - 1) == 0 && !WarmStarts(o, stage))
      return absl::InvalidArgumentError(absl::StrCat("stage ", stage, " has 0 steps but is not among the warm-started stages: it would keep untrained weights"));
  return absl::OkStatus();
}

// Loads init_from's stage into `net`; the names of the tensors it did not have.
absl::StatusOr<std::vector<std::string>> WarmStart(TinyStageNet& net, const PriorTrainingOptions& o, int stage) {
  const std::string from = (fs::path(o.init_from) / absl::StrCat("stage", stage, ".pt")).string();
  ASSIGN_OR_RETURN(const TinyPriorConfig init, ReadTinyPriorConfig(o.init_from));
  if (int(init.stages.size()) < stage) return absl::InvalidArgumentError(absl::StrCat(o.init_from, ": has no stage ", stage));
  std::vector<std::string> fresh;
  if (init.stages[stage - 1].space_to_depth != net->unet->config.space_to_depth) {
    // E.g. v2's stage 2 (a 32x32 UNet over 2x2 pixel blocks) starting v5's (the same UNet at 64x64).
    ASSIGN_OR_RETURN(TinyStageNet folded, LoadTinyStage(o.init_from, init, stage));
    absl::StatusOr<std::vector<std::string>> unfolded = UnfoldSpaceToDepth(folded, net);
    if (!unfolded.ok()) return absl::InvalidArgumentError(absl::StrCat(from, ": ", unfolded.status().message()));
    fresh = *std::move(unfolded);
  } else {
    ASSIGN_OR_RETURN(fresh, LoadMatchingWeights(net, from));
  }
  if (o.steps.at(stage - 1) == 0 && !fresh.empty())
    return absl::InvalidArgumentError(absl::StrCat("stage ", stage, " has 0 steps, but ", from, " lacks ",
                                                   fresh.size(), " of its tensors (", fresh.front(), ", ...)"));
  return fresh;
}

absl::Status TrainStage(Shared& sh, int stage) {
  const PriorTrainingOptions& o = *sh.options;
  const TinyPriorConfig& prior = *sh.prior;
  at::set_num_threads(std::max(1, o.threads_per_stage));
  // Initial weights from torch's global generator: one stage at a time, so each gets its seed's.
  TinyStageNet net{nullptr}, ema{nullptr};
  {
    static std::mutex init_mu;
    std::lock_guard<std::mutex> lock(init_mu);
    torch::manual_seed(o.seed * 31 + uint64_t(stage));
    net = TinyStageNet(prior, stage);
    ema = TinyStageNet(prior, stage);
  }
  const std::string ckpt = CheckpointPath(o, stage);
  const int total = o.steps[stage - 1], batch = o.batch[stage - 1];
  if (!fs::exists(ckpt) && WarmStarts(o, stage)) {
    ASSIGN_OR_RETURN(const std::vector<std::string> fresh, WarmStart(net, o, stage));
    if (!o.quiet)
      std::fprintf(stderr, "stage %d: warm start from %s (%zu new tensors%s%s)\n", stage, o.init_from.c_str(),
                   fresh.size(), fresh.empty() ? "" : ", e.g. ", fresh.empty() ? "" : fresh.front().c_str());
  }
  CopyInto(ema, net);
  for (auto& p : ema->parameters()) p.set_requires_grad(false);
  if (total == 0) return SaveStageWeights(ema, (fs::path(o.out) / absl::StrCat("stage", stage, ".pt")).string());
  torch::optim::AdamW opt(net->parameters(), torch::optim::AdamWOptions(o.learning_rate).weight_decay(0));
  int step = 0;
  if (fs::exists(ckpt)) {
    ASSIGN_OR_RETURN(step, LoadTrainState(ckpt, net, ema, opt));
  }
  const int64_t N = sh.images[0].size(0);
  const int T = prior.num_timesteps;
  const torch::Tensor& x_all = sh.images[stage - 1];
  const torch::Tensor& low_all = sh.images[0];
  {
    std::lock_guard<std::mutex> lock(sh.mu);
    sh.done[stage - 1] = step;
    if (sh.progress) sh.progress->AddResumed(step);
  }
  double running = 0;
  bool first = true;  // a resumed run's running loss starts from its own first step, not from 0
  while (step < total) {
    if (sh.stop || (*sh.should_stop && (*sh.should_stop)())) {
      sh.stop = true;
      break;
    }
    at::Generator gen = at::detail::createCPUGenerator(SplitMix64(o.seed * 1'000'003 + uint64_t(stage) * 7'777 + step));
    const torch::Tensor idx = torch::randint(N, {batch}, gen, torch::kInt64);
    const torch::Tensor t = torch::randint(T, {batch}, gen, torch::kInt64);
    const torch::Tensor x0 = x_all.index_select(0, idx);
    const torch::Tensor eps = torch::randn(x0.sizes(), gen);
    const torch::Tensor a = sh.abar.index_select(0, t).view({batch, 1, 1, 1});
    const torch::Tensor z_t = a.sqrt() * x0 + (1 - a).sqrt() * eps;
    torch::Tensor tokens = sh.tokens.index_select(0, idx);
    const torch::Tensor drop = torch::rand({batch, 1}, gen) < o.cfg_dropout;
    tokens = tokens.masked_fill(drop, 0);
    torch::Tensor pred;
    if (stage == 1) {
      pred = net->Raw(z_t, t, tokens);
    } else {
      const torch::Tensor s = torch::randint(prior.augment_max, {batch}, gen, torch::kInt64);
      const torch::Tensor low = low_all.index_select(0, idx);
      const torch::Tensor as = sh.abar.index_select(0, s).view({batch, 1, 1, 1});
      const torch::Tensor z_s = as.sqrt() * low + (1 - as).sqrt() * torch::randn(low.sizes(), gen);
      pred = net->Raw(z_t, t, tokens, z_s, s);
    }
    const torch::Tensor target = net->predicts_v ? a.sqrt() * eps - (1 - a).sqrt() * x0 : eps;
    torch::Tensor loss = torch::mse_loss(pred, target);
    if (stage == 2 && o.detail_weight > 0) {
      const torch::Tensor error = pred - target;
      const int64_t r = error.size(2), f = r / low_all.size(2);
      const torch::Tensor detail = error - torch::upsample_nearest2d(torch::avg_pool2d(error, f), {r, r});
      loss = loss + o.detail_weight * detail.pow(2).mean();
    }
    for (auto& group : opt.param_groups())
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(LearningRate(o, stage, step));
    opt.zero_grad();
    loss.backward();
    torch::nn::utils::clip_grad_norm_(net->parameters(), 1.0);
    opt.step();
    ++step;
    {
      torch::NoGradGuard no_grad;
      const double d = std::min(o.ema_decay, (1.0 + step) / (10.0 + step));
      auto e = ema->parameters(), p = net->parameters();
      for (size_t i = 0; i < e.size(); ++i) e[i].mul_(d).add_(p[i].detach(), 1 - d);
    }
    const double l = loss.item<double>();
    running = first ? l : 0.98 * running + 0.02 * l;
    first = false;
    if (step % o.checkpoint_every == 0 || step == total) {
      RETURN_IF_ERROR(SaveTrainState(ckpt, net, ema, opt, step));
      // The EMA weights so far, so sample-prior can look at a run in progress.
      RETURN_IF_ERROR(SaveStageWeights(ema, (fs::path(o.out) / absl::StrCat("stage", stage, ".pt")).string()));
    }
    std::lock_guard<std::mutex> lock(sh.mu);
    sh.done[stage - 1] = step;
    sh.loss[stage - 1] = running;
    if (sh.log && step % 50 == 0) *sh.log << stage << "," << step << "," << running << "," << LearningRate(o, stage, step - 1) << "\n" << std::flush;
    if (sh.progress)
      sh.progress->Update(sh.done[0] + sh.done[1],
                          absl::StrFormat("loss stage1 %.4f stage2 %.4f", sh.loss[0], sh.loss[1]));
  }
  if (sh.stop) return SaveTrainState(ckpt, net, ema, opt, step);
  return SaveStageWeights(ema, (fs::path(o.out) / absl::StrCat("stage", stage, ".pt")).string());
}

}  // namespace

absl::Status CheckWarmStart(const PriorTrainingOptions& o) {
  if (o.init_from.empty()) return absl::OkStatus();
  if (o.steps.size() != 2) return absl::InvalidArgumentError("steps: one number per stage");
  ASSIGN_OR_RETURN(const TinyPriorConfig init, ReadTinyPriorConfig(o.init_from));
  // A resume keeps its checkpoint's architecture and weights; the folder is not loaded then.
  if (fs::exists(fs::path(o.out) / "checkpoint" / "prior.json")) return absl::OkStatus();
  const TinyPriorConfig target = DefaultTinyPriorConfig(init.vocabulary, o.architecture);
  RETURN_IF_ERROR(UntrainedStagesWarmStart(o));
  for (int stage = 1; stage <= 2; ++stage) {
    if (!WarmStarts(o, stage)) continue;
    TinyStageNet net(target, stage);
    RETURN_IF_ERROR(WarmStart(net, o, stage).status());
  }
  return absl::OkStatus();
}

absl::Status TrainTinyPrior(const PriorTrainingData& data, const PriorTrainingOptions& o,
                            const std::function<bool()>& should_stop) {
  if (!data.pixels || !data.captions || data.captions->empty()) return absl::InvalidArgumentError("no training data");
  const int64_t N = int64_t(data.captions->size()), R = data.resolution;
  if (data.pixels->size() != size_t(N * R * R * 3))
    return absl::InvalidArgumentError(absl::StrCat("training data: ", data.pixels->size(), " bytes for ", N,
                                                   " images of ", R, "x", R, "x3"));
  if (o.steps.size() != 2 || o.batch.size() != 2 || o.steps[0] < 0 || o.steps[1] < 0 || o.batch[0] < 1 ||
      o.batch[1] < 1)
    return absl::InvalidArgumentError("steps and batch: one number per stage (steps >= 0, batch >= 1)");
  if ((o.steps[0] == 0 || o.steps[1] == 0) && o.init_from.empty())
    return absl::InvalidArgumentError("a stage of 0 steps keeps its warm-start weights: give init_from");
  RETURN_IF_ERROR(UntrainedStagesWarmStart(o));
  if (o.checkpoint_every < 1) return absl::InvalidArgumentError("checkpoint_every must be >= 1");
  RETURN_IF_ERROR(EnsureWritableDir((fs::path(o.out) / "checkpoint").string()));

  // The architecture is fixed at the first run; a resume must see the same vocabulary.
  const std::string ckpt_dir = (fs::path(o.out) / "checkpoint").string();
  TinyPriorConfig prior = DefaultTinyPriorConfig(Vocabulary(data), o.architecture);
  if (fs::exists(fs::path(ckpt_dir) / "prior.json")) {
    ASSIGN_OR_RETURN(const TinyPriorConfig saved, ReadTinyPriorConfig(ckpt_dir));
    if (saved.vocabulary != prior.vocabulary)
      return absl::FailedPreconditionError(absl::StrCat(ckpt_dir, ": checkpoint has another vocabulary; the data differ"));
    prior = saved;
  } else if (!o.init_from.empty()) {
    ASSIGN_OR_RETURN(const TinyPriorConfig init, ReadTinyPriorConfig(o.init_from));
    if (init.vocabulary != prior.vocabulary || init.max_tokens != prior.max_tokens)
      return absl::FailedPreconditionError(absl::StrCat(o.init_from, ": another vocabulary than these data's; cannot warm-start from it"));
    // The record says what the warm start's weights came from.
    prior.command = absl::StrCat(init.command.empty() ? o.init_from : init.command, "; warm-started from those weights as: ", o.command);
  }
  if (prior.stages[1].resolution != R)
    return absl::InvalidArgumentError(absl::StrCat("training data are ", R, "x", R, "; stage 2 is ",
                                                   prior.stages[1].resolution));
  if (!(o.detail_weight >= 0)) return absl::InvalidArgumentError("detail_weight must be >= 0");
  if (o.augment_max < 1 || o.augment_max > prior.num_timesteps)
    return absl::InvalidArgumentError(absl::StrCat("augment_max must be in [1, ", prior.num_timesteps, "]"));
  prior.augment_max = o.augment_max;
  // A resume under other flags (e.g. fewer steps) keeps the first command in the record.
  if (prior.command.empty()) {
    prior.command = o.command;
  } else if (!o.command.empty() && prior.command != o.command &&
             !absl::EndsWith(prior.command, absl::StrCat("; resumed as: ", o.command)) &&
             !absl::EndsWith(prior.command, absl::StrCat("; warm-started from those weights as: ", o.command))) {
    prior.command = absl::StrCat(prior.command, "; resumed as: ", o.command);
  }
  prior.seed = o.seed;
  prior.trained_steps = o.steps;
  prior.dataset_size = int(N);
  prior.held_out_captions = data.held_out_captions;
  RETURN_IF_ERROR(WriteTinyPriorConfig(prior, ckpt_dir));
  RETURN_IF_ERROR(WriteTinyPriorConfig(prior, o.out));

  Shared sh;
  sh.options = &o;
  sh.prior = &prior;
  sh.should_stop = &should_stop;
  {
    torch::Tensor u8 = torch::from_blob(const_cast<uint8_t*>(data.pixels->data()), {N, R, R, 3}, torch::kUInt8);
    sh.images[1] = u8.permute({0, 3, 1, 2}).to(torch::kFloat).div_(127.5).sub_(1).contiguous();
    const int factor = int(R / prior.stages[0].resolution);
    sh.images[0] = torch::avg_pool2d(sh.images[1], factor).contiguous();
    std::vector<int64_t> ids;
    ids.reserve(size_t(N) * prior.max_tokens);
    for (const std::string& c : *data.captions) {
      const auto t = TokenizePrompt(prior, c);
      ids.insert(ids.end(), t.begin(), t.end());
    }
    sh.tokens = torch::tensor(ids, torch::kInt64).view({N, prior.max_tokens});
    sh.abar = AlphasCumprod(prior).to(torch::kFloat);
  }
  std::ofstream log((fs::path(o.out) / "log.csv").string(), std::ios::app);
  if (log.tellp() == 0) log << "stage,step,loss_ema,lr\n";
  sh.log = &log;
  std::unique_ptr<ProgressBar> progress;
  if (!o.quiet) progress = std::make_unique<ProgressBar>("train-prior", o.steps[0] + o.steps[1]);
  sh.progress = progress.get();
  absl::Status results[2];
  std::thread threads[2];
  for (int s = 0; s < 2; ++s) threads[s] = std::thread([&, s] { results[s] = TrainStage(sh, s + 1); });
  for (auto& t : threads) t.join();
  for (const absl::Status& r : results) RETURN_IF_ERROR(r);
  if (sh.stop)
    return absl::CancelledError(absl::StrCat("stopped at steps ", sh.done[0], " and ", sh.done[1],
                                             "; the same command resumes from ", ckpt_dir));
  if (progress) progress->Finish(absl::StrFormat("loss stage1 %.4f stage2 %.4f", sh.loss[0], sh.loss[1]));
  return WriteTinyPriorConfig(prior, o.out);
}

}  // namespace pb
