/** @file text_encoder.h
 *  @brief T5 prompt embeddings as DeepFloyd IF computes them: a sentencepiece tokenizer, a
 *  TorchScript encoder and a per-prompt LRU cache (internal to pb_scorer_torch). */
#pragma once

#include <torch/script.h>

#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "common/status.h"

struct PbSentencePiece;  // scorer/sentencepiece_shim.h

namespace pb {

struct SentencePieceApi;  // the shim's functions, resolved once per process

/// Token ids and attention mask of one prompt, both max_length long.
struct PromptTokens {
  std::vector<int64_t> ids;
  std::vector<int64_t> mask;  // 1 for the prompt's tokens and EOS, 0 for padding
};

/// diffusers' IF text preprocessing: lowercase and strip (ASCII), sentencepiece ids truncated
/// to max_length - 1, the model's EOS id (1 for T5), padding with the pad id (0 for T5).
class T5Tokenizer {
 public:
  /// Loads a sentencepiece model (through libpb_sentencepiece_shim.so, found via the
  /// environment variable PB_SENTENCEPIECE_SHIM, next to the executable, or at its build
  /// path); the model must define an EOS id.
  static absl::StatusOr<std::unique_ptr<T5Tokenizer>> Load(const std::string& path, int max_length);
  ~T5Tokenizer();

  /// The cache key of a prompt: the text the tokenizer actually sees.
  static std::string Normalize(const std::string& prompt);
  absl::StatusOr<PromptTokens> Encode(const std::string& prompt) const;
  int max_length() const { return max_length_; }

 private:
  T5Tokenizer(const SentencePieceApi* api, PbSentencePiece* model, int max_length);
  T5Tokenizer(const T5Tokenizer&) = delete;
  T5Tokenizer& operator=(const T5Tokenizer&) = delete;

  const SentencePieceApi* api_;
  PbSentencePiece* model_;  // owned
  int max_length_;
  int eos_id_;
  int pad_id_;
};

/// Prompt -> [max_length, text_dim] float32 embedding (T5 last_hidden_state), cached by
/// normalized prompt with least-recently-used eviction. Thread-safe.
class TextEncoder {
 public:
  struct Options {
    int max_length = 77;
    int text_dim = 4096;
    size_t cache_size = 64;  // prompts kept; 0 disables the cache
  };

  /// Loads both files; the encoder runs in float32 (CPU) whatever its stored dtype.
  static absl::StatusOr<std::unique_ptr<TextEncoder>> Load(const std::string& tokenizer_path,
                                                           const std::string& encoder_path,
                                                           const Options& options);

  /// The embedding of `prompt`; callers must not modify it (cached tensors are shared).
  absl::StatusOr<torch::Tensor> Embed(const std::string& prompt);

  const T5Tokenizer& tokenizer() const { return *tokenizer_; }
  int64_t cache_hits() const;
  int64_t cache_misses() const;

 private:
  TextEncoder(std::unique_ptr<T5Tokenizer> tokenizer, torch::jit::Module encoder,
              std::string encoder_path, const Options& options);
  absl::StatusOr<torch::Tensor> Run(const PromptTokens& tokens);

  std::unique_ptr<T5Tokenizer> tokenizer_;
  std::string encoder_path_;  // for error messages
  Options options_;

  std::mutex encoder_mutex_;
  torch::jit::Module encoder_;

  using Entry = std::pair<std::string, torch::Tensor>;
  mutable std::mutex cache_mutex_;
  std::list<Entry> lru_;  // most recently used first
  std::unordered_map<std::string, std::list<Entry>::iterator> index_;
  int64_t hits_ = 0;
  int64_t misses_ = 0;
};

}  // namespace pb
