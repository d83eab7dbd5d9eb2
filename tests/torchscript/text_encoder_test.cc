#include "scorer/internal/text_encoder.h"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/torchscript/torchscript_test_util.h"

namespace pb {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr int kMaxLength = 77;
constexpr int kTextDim = 32;
constexpr int64_t kEos = 1;  // T5's ids, kept by the stand-in tokenizer

struct TokenCase {
  std::string prompt;
  int length = 0;  // tokens before padding, EOS included
  std::vector<int64_t> ids;
};

// reference/tokens.txt: "<length> <77 ids>\t<prompt>" per line.
std::vector<TokenCase> ReadTokenCases(const StandinModels& models) {
  std::ifstream file(fs::path(models.reference) / "tokens.txt");
  std::vector<TokenCase> cases;
  for (std::string line; std::getline(file, line);) {
    const size_t tab = line.find('\t');
    TokenCase c;
    c.prompt = line.substr(tab + 1);
    std::vector<std::string> words = absl::StrSplit(line.substr(0, tab), ' ', absl::SkipEmpty());
    EXPECT_TRUE(absl::SimpleAtoi(words.at(0), &c.length));
    for (size_t i = 1; i < words.size(); ++i) {
      int64_t id = -1;
      EXPECT_TRUE(absl::SimpleAtoi(words[i], &id));
      c.ids.push_back(id);
    }
    cases.push_back(std::move(c));
  }
  return cases;
}

std::vector<float> Values(const torch::Tensor& tensor) {
  const torch::Tensor flat = tensor.contiguous().view(-1);
  return std::vector<float>(flat.data_ptr<float>(), flat.data_ptr<float>() + flat.numel());
}

class TextEncoderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(Standins().ok()) << Standins().status();
    models_ = *Standins();
  }

  std::string TokenizerPath() const {
    return (fs::path(models_.stage1) / "tokenizer.model").string();
  }
  std::string EncoderPath() const {
    return (fs::path(models_.stage1) / "text_encoder.pt").string();
  }

  std::unique_ptr<TextEncoder> Load(size_t cache_size = 64) {
    TextEncoder::Options options;
    options.max_length = kMaxLength;
    options.text_dim = kTextDim;
    options.cache_size = cache_size;
    absl::StatusOr<std::unique_ptr<TextEncoder>> encoder =
        TextEncoder::Load(TokenizerPath(), EncoderPath(), options);
    EXPECT_TRUE(encoder.ok()) << encoder.status();
    return encoder.ok() ? std::move(*encoder) : nullptr;
  }

  StandinModels models_;
};

TEST_F(TextEncoderTest, TokenIdsMatchPythonSentencepiece) {
  absl::StatusOr<std::unique_ptr<T5Tokenizer>> tokenizer =
      T5Tokenizer::Load(TokenizerPath(), kMaxLength);
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status();
  const std::vector<TokenCase> cases = ReadTokenCases(models_);
  ASSERT_EQ(cases.size(), 5u);
  for (const TokenCase& c : cases) {
    SCOPED_TRACE(c.prompt);
    absl::StatusOr<PromptTokens> tokens = (*tokenizer)->Encode(c.prompt);
    ASSERT_TRUE(tokens.ok()) << tokens.status();
    EXPECT_EQ(tokens->ids, c.ids);
    std::vector<int64_t> mask(kMaxLength, 0);
    std::fill_n(mask.begin(), c.length, 1);
    EXPECT_EQ(tokens->mask, mask);
    // Every prompt ends with EOS, also when truncated; padding follows.
    ASSERT_GE(c.length, 1);
    EXPECT_EQ(tokens->ids[c.length - 1], kEos);
    for (int i = c.length; i < kMaxLength; ++i) EXPECT_EQ(tokens->ids[i], 0);
  }
  EXPECT_EQ(cases.back().length, kMaxLength);  // the long prompt is truncated
  EXPECT_EQ(cases[1].length, 1);               // the empty prompt is EOS alone
}

TEST_F(TextEncoderTest, CaseAndSurroundingSpaceDoNotChangeTokens) {
  absl::StatusOr<std::unique_ptr<T5Tokenizer>> tokenizer =
      T5Tokenizer::Load(TokenizerPath(), kMaxLength);
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status();
  absl::StatusOr<PromptTokens> plain = (*tokenizer)->Encode("a gray cow with gold crown");
  absl::StatusOr<PromptTokens> shouted = (*tokenizer)->Encode(" \tA Gray COW with Gold Crown\n");
  ASSERT_TRUE(plain.ok() && shouted.ok());
  EXPECT_EQ(plain->ids, shouted->ids);
  EXPECT_EQ(T5Tokenizer::Normalize(" \tA Gray COW\n"), "a gray cow");
}

TEST_F(TextEncoderTest, EmbeddingsMatchPython) {
  std::unique_ptr<TextEncoder> encoder = Load();
  ASSERT_NE(encoder, nullptr);
  const std::string prompt = ReadReferenceValues(models_)["prompt"];
  absl::StatusOr<torch::Tensor> text = encoder->Embed(prompt);
  absl::StatusOr<torch::Tensor> uncond = encoder->Embed("");
  ASSERT_TRUE(text.ok()) << text.status();
  ASSERT_TRUE(uncond.ok()) << uncond.status();
  EXPECT_EQ(text->sizes(), (std::vector<int64_t>{kMaxLength, kTextDim}));
  EXPECT_LE(MaxAbsDiff(Values(*text), ReadFloats(models_, "text_embedding.f32")), 1e-6);
  EXPECT_LE(MaxAbsDiff(Values(*uncond), ReadFloats(models_, "uncond_embedding.f32")), 1e-6);
}

TEST_F(TextEncoderTest, CacheHitReturnsTheSameEmbedding) {
  std::unique_ptr<TextEncoder> encoder = Load();
  ASSERT_NE(encoder, nullptr);
  const int64_t hits = encoder->cache_hits(), misses = encoder->cache_misses();
  absl::StatusOr<torch::Tensor> first = encoder->Embed("a 3d render of a cow with red hat");
  absl::StatusOr<torch::Tensor> again = encoder->Embed("  A 3D render of a cow with RED hat ");
  ASSERT_TRUE(first.ok() && again.ok());
  EXPECT_EQ(encoder->cache_misses(), misses + 1);
  EXPECT_EQ(encoder->cache_hits(), hits + 1);
  EXPECT_TRUE(first->is_same(*again));
  EXPECT_EQ(Values(*first), Values(*again));
  // The text matters: another prompt gives another embedding.
  absl::StatusOr<torch::Tensor> other = encoder->Embed("a 3d render of a cow with blue hat");
  ASSERT_TRUE(other.ok());
  EXPECT_GT(MaxAbsDiff(Values(*first), Values(*other)), 1e-3);
}

TEST_F(TextEncoderTest, CacheEvictsTheLeastRecentlyUsedPrompt) {
  std::unique_ptr<TextEncoder> encoder = Load(/*cache_size=*/2);
  ASSERT_NE(encoder, nullptr);
  for (const char* prompt : {"a cow", "a horse", "a cow", "a dog"}) {
    ASSERT_TRUE(encoder->Embed(prompt).ok());
  }
  // Cache after the loop: {dog, cow}; horse was evicted.
  const int64_t misses = encoder->cache_misses();
  ASSERT_TRUE(encoder->Embed("a cow").ok());
  EXPECT_EQ(encoder->cache_misses(), misses);
  ASSERT_TRUE(encoder->Embed("a horse").ok());
  EXPECT_EQ(encoder->cache_misses(), misses + 1);
}

TEST_F(TextEncoderTest, ConcurrentEmbedsAgree) {
  std::unique_ptr<TextEncoder> encoder = Load(/*cache_size=*/1);
  ASSERT_NE(encoder, nullptr);
  const std::vector<std::string> prompts = {"a cow with gold crown", "a dog with red scarf"};
  std::vector<std::vector<float>> expected;
  for (const std::string& prompt : prompts) expected.push_back(Values(*encoder->Embed(prompt)));
  std::vector<std::thread> threads;
  std::vector<int> failures(4, 0);
  for (int k = 0; k < 4; ++k) {
    threads.emplace_back([&, k] {
      for (int i = 0; i < 10; ++i) {
        const size_t p = size_t(k + i) % prompts.size();
        absl::StatusOr<torch::Tensor> embedding = encoder->Embed(prompts[p]);
        if (!embedding.ok() || MaxAbsDiff(Values(*embedding), expected[p]) > 0) ++failures[k];
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(failures, std::vector<int>(4, 0));
}

TEST_F(TextEncoderTest, RejectsBadFilesAndShapes) {
  TextEncoder::Options options;
  options.max_length = kMaxLength;
  options.text_dim = kTextDim;
  absl::StatusOr<std::unique_ptr<TextEncoder>> encoder =
      TextEncoder::Load(EncoderPath(), EncoderPath(), options);
  EXPECT_THAT(std::string(encoder.status().message()),
              HasSubstr(EncoderPath() + ": not a sentencepiece model"));
  encoder = TextEncoder::Load(TokenizerPath(), TokenizerPath(), options);
  EXPECT_THAT(std::string(encoder.status().message()),
              HasSubstr(TokenizerPath() + ": cannot load the TorchScript text encoder"));
  options.max_length = 40;  // the stand-in's position table has 77 rows, so 40 still runs
  encoder = TextEncoder::Load(TokenizerPath(), EncoderPath(), options);
  EXPECT_TRUE(encoder.ok()) << encoder.status();
  options.max_length = 100;
  encoder = TextEncoder::Load(TokenizerPath(), EncoderPath(), options);
  EXPECT_THAT(std::string(encoder.status().message()),
              HasSubstr(EncoderPath() + ": forward(input_ids [1,100]"));
}

}  // namespace
}  // namespace pb
