#include "scorer/internal/text_encoder.h"

#include <dlfcn.h>
#include <unistd.h>

#include <algorithm>
#include <climits>
#include <cstdlib>
#include <exception>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "scorer/sentencepiece_shim.h"

namespace pb {

struct SentencePieceApi {
  decltype(&PbSentencePieceLoad) load;
  decltype(&PbSentencePieceFree) free;
  decltype(&PbSentencePieceEosId) eos_id;
  decltype(&PbSentencePiecePadId) pad_id;
  decltype(&PbSentencePieceEncode) encode;
};

namespace {

constexpr char kShimName[] = "libpb_sentencepiece_shim.so";
constexpr size_t kErrorSize = 512;

std::string ShapeString(const torch::Tensor& tensor) {
  return absl::StrCat("[", absl::StrJoin(tensor.sizes(), ","), "]");
}

std::vector<std::string> ShimCandidates() {
  std::vector<std::string> paths;
  if (const char* env = std::getenv("PB_SENTENCEPIECE_SHIM"); env != nullptr && *env != 0) {
    paths.push_back(env);
  }
  char exe[PATH_MAX];
  if (const ssize_t n = readlink("/proc/self/exe", exe, sizeof(exe) - 1); n > 0) {
    const std::string path(exe, size_t(n));
    paths.push_back(absl::StrCat(path.substr(0, path.rfind('/') + 1), kShimName));
  }
  paths.push_back(PB_SENTENCEPIECE_SHIM);
  return paths;
}

// Its own symbol scope keeps sentencepiece's bundled protobuf away from the system one (see
// sentencepiece_shim.h). Loaded once and never unloaded.
absl::StatusOr<SentencePieceApi> LoadShim() {
  std::vector<std::string> failures;
  for (const std::string& path : ShimCandidates()) {
    void* library = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND);
    if (library == nullptr) {
      failures.push_back(dlerror());
      continue;
    }
    SentencePieceApi api;
    api.load = reinterpret_cast<decltype(api.load)>(dlsym(library, "PbSentencePieceLoad"));
    api.free = reinterpret_cast<decltype(api.free)>(dlsym(library, "PbSentencePieceFree"));
    api.eos_id = reinterpret_cast<decltype(api.eos_id)>(dlsym(library, "PbSentencePieceEosId"));
    api.pad_id = reinterpret_cast<decltype(api.pad_id)>(dlsym(library, "PbSentencePiecePadId"));
    api.encode = reinterpret_cast<decltype(api.encode)>(dlsym(library, "PbSentencePieceEncode"));
    if (api.load && api.free && api.eos_id && api.pad_id && api.encode) return api;
    failures.push_back(absl::StrCat(path, ": lacks the PbSentencePiece* functions"));
  }
  return absl::FailedPreconditionError(
      absl::StrCat("cannot load ", kShimName,
                   " (set PB_SENTENCEPIECE_SHIM to its path): ", absl::StrJoin(failures, "; ")));
}

absl::StatusOr<const SentencePieceApi*> Shim() {
  static const auto* api = new absl::StatusOr<SentencePieceApi>(LoadShim());
  if (!api->ok()) return api->status();
  return &**api;
}

}  // namespace

T5Tokenizer::T5Tokenizer(const SentencePieceApi* api, PbSentencePiece* model, int max_length)
    : api_(api),
      model_(model),
      max_length_(max_length),
      eos_id_(api->eos_id(model)),
      pad_id_(std::max(api->pad_id(model), 0)) {}

T5Tokenizer::~T5Tokenizer() { api_->free(model_); }

absl::StatusOr<std::unique_ptr<T5Tokenizer>> T5Tokenizer::Load(const std::string& path,
                                                               int max_length) {
  if (max_length < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_length: expected at least 2 (a token and EOS), got ", max_length));
  }
  ASSIGN_OR_RETURN(const SentencePieceApi* api, Shim());
  char error[kErrorSize] = "";
  PbSentencePiece* model = api->load(path.c_str(), error, sizeof(error));
  if (model == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a sentencepiece model: ", error));
  }
  auto tokenizer = std::unique_ptr<T5Tokenizer>(new T5Tokenizer(api, model, max_length));
  if (tokenizer->eos_id_ < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": the tokenizer defines no EOS id (T5 uses 1)"));
  }
  return tokenizer;
}

std::string T5Tokenizer::Normalize(const std::string& prompt) {
  return absl::AsciiStrToLower(absl::StripAsciiWhitespace(prompt));
}

absl::StatusOr<PromptTokens> T5Tokenizer::Encode(const std::string& prompt) const {
  const std::string text = Normalize(prompt);
  // As the HF tokenizer with truncation: room is kept for EOS.
  std::vector<int> pieces(size_t(max_length_ - 1));
  char error[kErrorSize] = "";
  const int64_t count = api_->encode(model_, text.data(), text.size(), pieces.data(), pieces.size(),
                                     error, sizeof(error));
  if (count < 0) return absl::InternalError(absl::StrCat("tokenizer: ", error));
  pieces.resize(std::min(pieces.size(), size_t(count)));
  pieces.push_back(eos_id_);
  PromptTokens tokens;
  tokens.ids.assign(pieces.begin(), pieces.end());
  tokens.mask.assign(pieces.size(), 1);
  tokens.ids.resize(max_length_, pad_id_);
  tokens.mask.resize(max_length_, 0);
  return tokens;
}

TextEncoder::TextEncoder(std::unique_ptr<T5Tokenizer> tokenizer, torch::jit::Module encoder,
                         std::string encoder_path, const Options& options)
    : tokenizer_(std::move(tokenizer)),
      encoder_path_(std::move(encoder_path)),
      options_(options),
      encoder_(std::move(encoder)) {}

absl::StatusOr<std::unique_ptr<TextEncoder>> TextEncoder::Load(const std::string& tokenizer_path,
                                                               const std::string& encoder_path,
                                                               const Options& options) {
  if (options.text_dim < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("text_dim: expected a positive width, got ", options.text_dim));
  }
  ASSIGN_OR_RETURN(std::unique_ptr<T5Tokenizer> tokenizer,
                   T5Tokenizer::Load(tokenizer_path, options.max_length));
  torch::jit::Module module;
  try {
    module = torch::jit::load(encoder_path, torch::kCPU);
    module.eval();
    // CPU LibTorch 1.13 has no float16 kernels for linear, softmax or norms.
    module.to(torch::kFloat);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(encoder_path, ": cannot load the TorchScript text encoder: ", e.what()));
  }
  auto encoder = std::unique_ptr<TextEncoder>(
      new TextEncoder(std::move(tokenizer), std::move(module), encoder_path, options));
  // The empty prompt is every request's unconditional embedding; encoding it now also checks
  // the encoder's signature and output shape at load time.
  RETURN_IF_ERROR(encoder->Embed("").status());
  return encoder;
}

absl::StatusOr<torch::Tensor> TextEncoder::Run(const PromptTokens& tokens) {
  const int64_t length = options_.max_length;
  const torch::Tensor ids = torch::tensor(tokens.ids, torch::kInt64).view({1, length});
  const torch::Tensor mask = torch::tensor(tokens.mask, torch::kInt64).view({1, length});
  torch::Tensor out;
  try {
    c10::InferenceMode inference;
    std::lock_guard<std::mutex> lock(encoder_mutex_);
    torch::jit::IValue result = encoder_.forward({ids, mask});
    // A traced HF encoder may return (last_hidden_state, ...).
    if (result.isTuple()) result = result.toTupleRef().elements().at(0);
    if (!result.isTensor()) {
      return absl::InvalidArgumentError(absl::StrCat(encoder_path_, ": forward returned ",
                                                     result.tagKind(), ", expected a tensor"));
    }
    out = result.toTensor();
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(encoder_path_, ": forward(input_ids [1,", length,
                                                   "], attention_mask [1,", length,
                                                   "]) failed: ", e.what()));
  }
  if (out.dim() != 3 || out.size(0) != 1 || out.size(1) != length ||
      out.size(2) != options_.text_dim) {
    return absl::InvalidArgumentError(absl::StrCat(encoder_path_, ": returned ", ShapeString(out),
                                                   ", expected [1,", length, ",", options_.text_dim,
                                                   "] (manifest text_dim)"));
  }
  return out[0].to(torch::kFloat).contiguous();
}

absl::StatusOr<torch::Tensor> TextEncoder::Embed(const std::string& prompt) {
  const std::string key = T5Tokenizer::Normalize(prompt);
  {
    std::lock_guard<std::mutex> lock(cache_mutex_);
    if (const auto it = index_.find(key); it != index_.end()) {
      lru_.splice(lru_.begin(), lru_, it->second);
      ++hits_;
      return it->second->second;
    }
    ++misses_;
  }
  // Encoded outside the cache lock, so hits for other prompts are not held up.
  ASSIGN_OR_RETURN(const PromptTokens tokens, tokenizer_->Encode(prompt));
  ASSIGN_OR_RETURN(torch::Tensor embedding, Run(tokens));
  if (options_.cache_size == 0) return embedding;
  std::lock_guard<std::mutex> lock(cache_mutex_);
  if (const auto it = index_.find(key); it != index_.end()) return it->second->second;
  lru_.emplace_front(key, embedding);
  index_[key] = lru_.begin();
  if (lru_.size() > options_.cache_size) {
    index_.erase(lru_.back().first);
    lru_.pop_back();
  }
  return embedding;
}

int64_t TextEncoder::cache_hits() const {
  std::lock_guard<std::mutex> lock(cache_mutex_);
  return hits_;
}

int64_t TextEncoder::cache_misses() const {
  std::lock_guard<std::mutex> lock(cache_mutex_);
  return misses_;
}

}  // namespace pb
