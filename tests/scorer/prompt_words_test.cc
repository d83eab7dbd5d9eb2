// A stage with a closed vocabulary refuses prompts with words it does not know, naming them
// and the words it knows; a stage without one reads any text.
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scorer/cascade_stage.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

StageInfo Closed() {
  StageInfo info;
  info.model_id = "tiny:test stage=1";
  info.vocabulary = {"a", "d", "render", "of", "gray", "creature", "with", "yellow", "blue", "tail"};
  info.max_prompt_words = 12;
  return info;
}

TEST(PromptWords, KnownWordsPass) {
  EXPECT_TRUE(CheckPromptWords(Closed(), {"a 3d render of a gray creature with blue tail",
                                          "A 3D Render of a gray creature with yellow tail"})
                  .ok());
}

TEST(PromptWords, UnknownWordsAreNamedOnceWithWhatTheStageKnows) {
  const absl::Status st = CheckPromptWords(
      Closed(), {"a 3d render of a gray creature with blue tail", "a 3d render of a gray cow with blue hat",
                 "a 3d render of a cow with yellow hat"});
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  const std::string m(st.message());
  EXPECT_THAT(m, HasSubstr("tiny:test stage=1 does not know the words \"cow\", \"hat\" "
                           "(in \"a 3d render of a gray cow with blue hat\")"));
  EXPECT_THAT(m, HasSubstr("the words it knows: a blue creature d gray of render tail with yellow"));
  EXPECT_THAT(std::string(CheckPromptWords(Closed(), {"a gray creature with red tail"}).message()),
              HasSubstr("does not know the word \"red\" "));
}

TEST(PromptWords, TooManyWordsAreRefused) {
  const std::string long_prompt = "a 3d render of a gray creature with a blue tail a blue tail";
  EXPECT_THAT(std::string(CheckPromptWords(Closed(), {long_prompt}).message()),
              HasSubstr("has 14 words; tiny:test stage=1 reads only the first 12"));
}

TEST(PromptWords, AnOpenVocabularyReadsAnything) {
  StageInfo open;
  EXPECT_TRUE(CheckPromptWords(open, {"a 3d render of a gray cow with a sparkly gold chain necklace"}).ok());
}

}  // namespace
}  // namespace pb
