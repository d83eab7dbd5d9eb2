#include "scorer/tiny_unet.h"

#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "common/atomic_file.h"
#include "scorer/colour_words.h"
#include "scorer/noise_schedule.h"

namespace pb {
namespace {

constexpr int kGroups = 8;
constexpr int kTimeWidth = 64;

// [B] steps -> [B, kTimeWidth] sin/cos features (the DDPM transformer embedding).
torch::Tensor TimeFeatures(const torch::Tensor& t) {
  const int half = kTimeWidth / 2;
  const torch::Tensor freqs = torch::exp(-std::log(10000.0) * torch::arange(half, torch::kFloat) / half);
  const torch::Tensor args = t.to(torch::kFloat).unsqueeze(1) * freqs.unsqueeze(0);
  return torch::cat({torch::sin(args), torch::cos(args)}, 1);
}

torch::nn::Conv2d Conv3(int in, int out, int stride = 1) {
  return torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 3).stride(stride).padding(1));
}

}  // namespace

std::vector<int64_t> TokenizePrompt(const TinyPriorConfig& config, const std::string& prompt) {
  std::vector<int64_t> ids(config.max_tokens, 0);
  int n = 0;
  for (const std::string& word : PromptWords(prompt)) {
    if (n == config.max_tokens) break;
    int64_t id = 1;
    for (size_t i = 2; i < config.vocabulary.size(); ++i)
      if (config.vocabulary[i] == word) id = int64_t(i);
    ids[n++] = id;
  }
  return ids;
}

TokenEncoderImpl::TokenEncoderImpl(int vocabulary, int max_tokens, int width, int cond_dim, bool per_token) {
  words = register_module("words", torch::nn::Embedding(vocabulary, width));
  positions = register_module("positions", torch::nn::Embedding(max_tokens, width));
  fc1 = register_module("fc1", torch::nn::Linear(width, cond_dim));
  fc2 = register_module("fc2", torch::nn::Linear(cond_dim, cond_dim));
  null = register_parameter("null", torch::zeros({cond_dim}));
  if (per_token) {
    token1 = register_module("token1", torch::nn::Linear(width, cond_dim));
    token2 = register_module("token2", torch::nn::Linear(cond_dim, cond_dim));
    null_token = register_parameter("null_token", torch::zeros({cond_dim}));
  }
}

TextCondition TokenEncoderImpl::forward(const torch::Tensor& tokens) {
  const int64_t B = tokens.size(0), L = tokens.size(1);
  const torch::Tensor real = tokens != 0;                      // [B,L]
  const torch::Tensor mask = real.to(torch::kFloat).unsqueeze(2);  // [B,L,1]
  const torch::Tensor e = words(tokens) + positions(torch::arange(L, torch::kInt64)).unsqueeze(0);
  const torch::Tensor count = mask.sum(1);  // [B,1]
  const torch::Tensor mean = (e * mask).sum(1) / count.clamp_min(1);
  const torch::Tensor out = fc2(torch::silu(fc1(mean)));
  TextCondition text;
  text.pooled = torch::where(count > 0, out, null.unsqueeze(0).expand_as(out));
  if (token1) {
    const torch::Tensor per = token2(torch::silu(token1(e)));  // [B,L,D]
    text.tokens = torch::cat({null_token.view({1, 1, -1}).expand({B, 1, per.size(2)}), per}, 1);
    text.mask = torch::cat({torch::ones({B, 1}, torch::kBool), real}, 1);
  }
  return text;
}

CrossAttentionImpl::CrossAttentionImpl(int channels, int cond_dim, int heads_) : heads(heads_) {
  norm = register_module("norm", torch::nn::GroupNorm(kGroups, channels));
  q = register_module("q", torch::nn::Linear(channels, channels));
  k = register_module("k", torch::nn::Linear(cond_dim, channels));
  v = register_module("v", torch::nn::Linear(cond_dim, channels));
  out = register_module("out", torch::nn::Linear(channels, channels));
  torch::NoGradGuard no_grad;
  out->weight.zero_();
  out->bias.zero_();
}

torch::Tensor CrossAttentionImpl::forward(const torch::Tensor& x, const TextCondition& text) {
  const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3), L = text.tokens.size(1);
  const int64_t d = C / heads;
  const torch::Tensor h = norm(x).flatten(2).transpose(1, 2);                   // [B,HW,C]
  const torch::Tensor qh = q(h).view({B, H * W, heads, d}).transpose(1, 2);     // [B,h,HW,d]
  const torch::Tensor kh = k(text.tokens).view({B, L, heads, d}).transpose(1, 2);  // [B,h,L,d]
  const torch::Tensor vh = v(text.tokens).view({B, L, heads, d}).transpose(1, 2);
  torch::Tensor logits = torch::matmul(qh, kh.transpose(2, 3)) / std::sqrt(double(d));  // [B,h,HW,L]
  logits = logits.masked_fill(text.mask.logical_not().view({B, 1, 1, L}), -1e9);
  const torch::Tensor a = torch::matmul(torch::softmax(logits, -1), vh);        // [B,h,HW,d]
  const torch::Tensor o = out(a.transpose(1, 2).reshape({B, H * W, C}));        // [B,HW,C]
  return x + o.transpose(1, 2).view({B, C, H, W});
}

ResBlockImpl::ResBlockImpl(int in, int out, int cond_dim, bool attention) {
  norm1 = register_module("norm1", torch::nn::GroupNorm(kGroups, in));
  conv1 = register_module("conv1", Conv3(in, out));
  film = register_module("film", torch::nn::Linear(cond_dim, 2 * out));
  norm2 = register_module("norm2", torch::nn::GroupNorm(kGroups, out));
  conv2 = register_module("conv2", Conv3(out, out));
  if (in != out) skip = register_module("skip", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 1)));
  if (attention) attend = register_module("attend", CrossAttention(out, cond_dim, 4));
  // Start each block as the identity, as diffusion UNets do.
  torch::NoGradGuard no_grad;
  conv2->weight.zero_();
  conv2->bias.zero_();
}

torch::Tensor ResBlockImpl::forward(const torch::Tensor& x, const torch::Tensor& cond, const TextCondition& text) {
  torch::Tensor h = conv1(torch::silu(norm1(x)));
  const auto ss = film(torch::silu(cond)).unsqueeze(2).unsqueeze(3).chunk(2, 1);
  h = norm2(h) * (1 + ss[0]) + ss[1];
  h = conv2(torch::silu(h));
  h = (skip ? skip(x) : x) + h;
  return attend ? attend(h, text) : h;
}

TinyUNetImpl::TinyUNetImpl(const TinyStageConfig& stage, int cond_dim) : config(stage) {
  const auto& c = stage.channels;
  const int f = stage.space_to_depth;
  const int in = (stage.stage > 1 ? 6 : 3) * f * f;
  t1 = register_module("t1", torch::nn::Linear(kTimeWidth, cond_dim));
  t2 = register_module("t2", torch::nn::Linear(cond_dim, cond_dim));
  if (stage.stage > 1) {
    s1 = register_module("s1", torch::nn::Linear(kTimeWidth, cond_dim));
    s2 = register_module("s2", torch::nn::Linear(cond_dim, cond_dim));
  }
  stem = register_module("stem", Conv3(in, c[0]));
  down = register_module("down", torch::nn::ModuleList());
  downsample = register_module("downsample", torch::nn::ModuleList());
  up = register_module("up", torch::nn::ModuleList());
  const int levels = int(c.size()) - 1;
  // Feature maps are R/f at level 0 and halve per level; attend where they are small enough.
  auto attends = [&](int level) {
    return stage.attention_resolution > 0 && (stage.resolution / f >> level) <= stage.attention_resolution;
  };
  for (int l = 0; l < levels; ++l) {
    down->push_back(ResBlock(l == 0 ? c[0] : c[l - 1], c[l], cond_dim, attends(l)));
    downsample->push_back(Conv3(c[l], c[l], 2));
  }
  mid = register_module("mid", ResBlock(c[levels - 1], c[levels], cond_dim, attends(levels)));
  for (int l = levels - 1; l >= 0; --l) up->push_back(ResBlock(c[l + 1] + c[l], c[l], cond_dim, attends(l)));
  // More blocks per level: same width in and out, so each starts as the identity. Separate lists
  // keep the first blocks' names, which is what lets fewer-block weights warm-start these.
  if (stage.blocks > 1) {
    down_more = register_module("down_more", torch::nn::ModuleList());
    up_more = register_module("up_more", torch::nn::ModuleList());
    for (int l = 0; l < levels; ++l)
      for (int b = 1; b < stage.blocks; ++b) down_more->push_back(ResBlock(c[l], c[l], cond_dim, attends(l)));
    for (int l = levels - 1; l >= 0; --l)
      for (int b = 1; b < stage.blocks; ++b) up_more->push_back(ResBlock(c[l], c[l], cond_dim, attends(l)));
  }
  head_norm = register_module("head_norm", torch::nn::GroupNorm(kGroups, c[0]));
  head = register_module("head", Conv3(c[0], 3 * f * f));
  torch::NoGradGuard no_grad;
  head->weight.zero_();
  head->bias.zero_();
}

torch::Tensor TinyUNetImpl::forward(const torch::Tensor& z_t, const torch::Tensor& t, const TextCondition& text,
                                    const torch::Tensor& z_s_up, const torch::Tensor& s) {
  torch::Tensor c = text.pooled + t2(torch::silu(t1(TimeFeatures(t))));
  torch::Tensor x = z_t;
  if (config.stage > 1) {
    c = c + s2(torch::silu(s1(TimeFeatures(s))));
    x = torch::cat({z_t, z_s_up}, 1);
  }
  const int f = config.space_to_depth;
  if (f > 1) x = torch::pixel_unshuffle(x, f);
  torch::Tensor h = stem(x);
  std::vector<torch::Tensor> skips;
  const int more = config.blocks - 1;
  for (size_t l = 0; l < down->size(); ++l) {
    h = down[l]->as<ResBlock>()->forward(h, c, text);
    for (int b = 0; b < more; ++b) h = down_more[l * more + b]->as<ResBlock>()->forward(h, c, text);
    skips.push_back(h);
    h = downsample[l]->as<torch::nn::Conv2d>()->forward(h);
  }
  h = mid->forward(h, c, text);
  for (size_t k = 0; k < up->size(); ++k) {
    const torch::Tensor& skip = skips[skips.size() - 1 - k];
    h = torch::upsample_nearest2d(h, {skip.size(2), skip.size(3)});
    h = up[k]->as<ResBlock>()->forward(torch::cat({h, skip}, 1), c, text);
    for (int b = 0; b < more; ++b) h = up_more[k * more + b]->as<ResBlock>()->forward(h, c, text);
  }
  h = head(torch::silu(head_norm(h)));
  return f > 1 ? torch::pixel_shuffle(h, f) : h;
}

TinyStageNetImpl::TinyStageNetImpl(const TinyPriorConfig& prior, int stage_number) : stage(stage_number) {
  predicts_v = prior.stages.at(stage_number - 1).prediction == "v";
  abar = AlphasCumprod(prior).to(torch::kFloat);
  text = register_module("text", TokenEncoder(int(prior.vocabulary.size()), prior.max_tokens, prior.text_width,
                                              prior.cond_dim, prior.text_encoder == "tokens"));
  unet = register_module("unet", TinyUNet(prior.stages.at(stage_number - 1), prior.cond_dim));
}

torch::Tensor TinyStageNetImpl::forward(const torch::Tensor& z_t, const torch::Tensor& t, const torch::Tensor& tokens,
                                        const torch::Tensor& z_s, const torch::Tensor& s) {
  const torch::Tensor out = Raw(z_t, t, tokens, z_s, s);
  if (!predicts_v) return out;
  // eps = sqrt(1 - abar) z_t + sqrt(abar) v.
  const torch::Tensor a = abar.index_select(0, t).view({-1, 1, 1, 1});
  return (1 - a).sqrt() * z_t + a.sqrt() * out;
}

torch::Tensor TinyStageNetImpl::Raw(const torch::Tensor& z_t, const torch::Tensor& t, const torch::Tensor& tokens,
                                    const torch::Tensor& z_s, const torch::Tensor& s) {
  const TextCondition cond = text(tokens);
  if (stage == 1) return unet(z_t, t, cond);
  const torch::Tensor up = torch::upsample_bilinear2d(z_s, {z_t.size(2), z_t.size(3)}, /*align_corners=*/false);
  return unet(z_t, t, cond, up, s);
}

absl::StatusOr<TinyStageNet> LoadTinyStage(const std::string& folder, const TinyPriorConfig& prior, int stage) {
  const std::string path = (std::filesystem::path(folder) / absl::StrCat("stage", stage, ".pt")).string();
  if (stage < 1 || stage > int(prior.stages.size()))
    return absl::InvalidArgumentError(absl::StrCat(folder, ": prior.json has no stage ", stage));
  if (!std::filesystem::exists(path)) return absl::NotFoundError(absl::StrCat(path, ": no such file"));
  TinyStageNet net(prior, stage);
  // Tensor for tensor both ways: torch::load would skip a block the file has and prior.json
  // does not, and so run another network than the one trained.
  const absl::StatusOr<std::vector<std::string>> missing = LoadMatchingWeights(net, path);
  if (!missing.ok())
    return absl::InvalidArgumentError(absl::StrCat("not weights of this prior.json: ", missing.status().message()));
  if (!missing->empty())
    return absl::InvalidArgumentError(absl::StrCat(path, ": not weights of this prior.json: lacks ", missing->size(),
                                                   " of its tensors (", missing->front(), ", ...)"));
  net->eval();
  return net;
}

absl::Status SaveStageWeights(TinyStageNet& net, const std::string& path) {
  std::ostringstream bytes;
  try {
    torch::save(net, bytes);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(path, ": ", e.what()));
  }
  return WriteFileAtomic(path, bytes.str());
}

namespace {

void AllTensorNames(torch::nn::Module& m, const std::string& prefix, std::vector<std::string>& names) {
  for (const auto& p : m.named_parameters(/*recurse=*/true)) names.push_back(prefix + p.key());
  for (const auto& b : m.named_buffers(/*recurse=*/true)) names.push_back(prefix + b.key());
}

absl::Status LoadInto(torch::nn::Module& m, torch::serialize::InputArchive& archive, const std::string& prefix,
                      const std::string& path, std::vector<std::string>& fresh) {
  std::set<std::string> known;
  auto copy = [&](const std::string& key, torch::Tensor& into, bool buffer) -> absl::Status {
    known.insert(key);
    torch::Tensor saved;
    if (!archive.try_read(key, saved, buffer)) {
      fresh.push_back(prefix + key);
      return absl::OkStatus();
    }
    if (saved.sizes() != into.sizes())
      return absl::InvalidArgumentError(absl::StrCat(path, ": ", prefix, key, " is ", c10::str(saved.sizes()),
                                                     " there and ", c10::str(into.sizes()), " here"));
    into.copy_(saved);
    return absl::OkStatus();
  };
  for (auto& p : m.named_parameters(/*recurse=*/false)) RETURN_IF_ERROR(copy(p.key(), p.value(), false));
  for (auto& b : m.named_buffers(/*recurse=*/false)) RETURN_IF_ERROR(copy(b.key(), b.value(), true));
  for (const auto& child : m.named_children()) {
    known.insert(child.key());
    torch::serialize::InputArchive sub;
    if (archive.try_read(child.key(), sub)) {
      RETURN_IF_ERROR(LoadInto(*child.value(), sub, absl::StrCat(prefix, child.key(), "."), path, fresh));
    } else {
      AllTensorNames(*child.value(), absl::StrCat(prefix, child.key(), "."), fresh);
    }
  }
  for (const std::string& key : archive.keys())
    if (!known.count(key))
      return absl::InvalidArgumentError(absl::StrCat(path, ": holds ", prefix, key,
                                                     ", which this architecture does not have (not a warm start of it)"));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<std::string>> LoadMatchingWeights(TinyStageNet& net, const std::string& path) {
  if (!std::filesystem::exists(path)) return absl::NotFoundError(absl::StrCat(path, ": no such file"));
  std::vector<std::string> fresh;
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    torch::NoGradGuard no_grad;
    RETURN_IF_ERROR(LoadInto(*net, archive, "", path, fresh));
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": cannot read these weights: ", e.what()));
  }
  return fresh;
}

absl::StatusOr<std::vector<std::string>> UnfoldSpaceToDepth(TinyStageNet& from, TinyStageNet& into) {
  const int f = from->unet->config.space_to_depth;
  if (into->unet->config.space_to_depth != 1 || f < 2)
    return absl::InvalidArgumentError(absl::StrCat("unfolding space-to-depth goes from a factor above 1 to 1, not from ", f,
                                                   " to ", into->unet->config.space_to_depth));
  std::map<std::string, torch::Tensor> source;
  for (const auto& p : from->named_parameters()) source[p.key()] = p.value();
  for (const auto& b : from->named_buffers()) source[b.key()] = b.value();
  std::vector<std::string> fresh;
  torch::NoGradGuard no_grad;
  auto copy = [&](const std::string& name, torch::Tensor& to) -> absl::Status {
    auto it = source.find(name);
    if (it == source.end()) {
      fresh.push_back(name);
      return absl::OkStatus();
    }
    const torch::Tensor& w = it->second;
    if (w.sizes() == to.sizes()) {
      to.copy_(w);
    } else if (name == "unet.stem.weight" && w.dim() == 4 && w.size(1) == to.size(1) * f * f) {
      // pixel_unshuffle puts sub-pixel (i, j) of channel c at c*f*f + i*f + j.
      to.copy_(w.view({w.size(0), to.size(1), f * f, w.size(2), w.size(3)}).sum(2));
    } else if ((name == "unet.head.weight" || name == "unet.head.bias") && w.size(0) == to.size(0) * f * f) {
      std::vector<int64_t> shape = w.sizes().vec();
      shape[0] = to.size(0);
      shape.insert(shape.begin() + 1, f * f);
      to.copy_(w.view(shape).mean(1));
    } else {
      return absl::InvalidArgumentError(absl::StrCat(name, " is ", c10::str(w.sizes()), " there and ", c10::str(to.sizes()),
                                                     " here: not the same network at another space-to-depth"));
    }
    source.erase(it);
    return absl::OkStatus();
  };
  for (auto& p : into->named_parameters()) RETURN_IF_ERROR(copy(p.key(), p.value()));
  for (auto& b : into->named_buffers()) RETURN_IF_ERROR(copy(b.key(), b.value()));
  if (!source.empty())
    return absl::InvalidArgumentError(absl::StrCat("holds ", source.begin()->first, ", which the full-resolution network does not have"));
  return fresh;
}

torch::Tensor AlphasCumprod(const TinyPriorConfig& prior) {
  absl::StatusOr<NoiseSchedule> schedule = MakeSchedule(prior.schedule, prior.num_timesteps);
  const std::vector<double>& a = schedule.ok() ? schedule->alphas_cumprod : CosineSchedule(prior.num_timesteps).alphas_cumprod;
  return torch::tensor(a, torch::kFloat64);
}

}  // namespace pb
