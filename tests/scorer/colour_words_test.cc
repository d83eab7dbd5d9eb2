#include "scorer/colour_words.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace pb {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Optional;

MATCHER_P(IsColour, expected, "") {
  return std::abs(arg.x - expected.x) < 1e-6f && std::abs(arg.y - expected.y) < 1e-6f &&
         std::abs(arg.z - expected.z) < 1e-6f;
}

Vec3 Named(const char* name) { return ColourByName(name).value_or(Vec3{-1.f, -1.f, -1.f}); }

TEST(ColourWordsTest, PaperColoursAreExact) {
  EXPECT_THAT(ColourByName("yellow"), Optional(IsColour(Vec3{0.8f, 1.0f, 0.0f})));
  EXPECT_THAT(ColourByName("gray"), Optional(IsColour(Vec3{0.71f, 0.71f, 0.71f})));
  EXPECT_THAT(ColourByName("grey"), Optional(IsColour(Vec3{0.71f, 0.71f, 0.71f})));
  EXPECT_THAT(ColourByName("white"), Optional(IsColour(Vec3{1.f, 1.f, 1.f})));
  EXPECT_THAT(ColourByName("black"), Optional(IsColour(Vec3{0.f, 0.f, 0.f})));
}

TEST(ColourWordsTest, VocabularyIsInUnitCube) {
  for (const char* name : {"gold", "red", "green", "blue", "orange", "purple", "pink", "brown",
                           "silver", "cyan", "magenta", "teal", "navy", "beige"}) {
    absl::optional<Vec3> rgb = ColourByName(name);
    ASSERT_TRUE(rgb.has_value()) << name;
    for (int c = 0; c < 3; ++c) {
      EXPECT_GE((*rgb)[c], 0.f) << name;
      EXPECT_LE((*rgb)[c], 1.f) << name;
    }
  }
  EXPECT_FALSE(ColourByName("necklace").has_value());
  EXPECT_FALSE(ColourByName("Yellow").has_value());  // callers lowercase first
}

TEST(ColourWordsTest, PromptWordsAreLowercaseLetterRuns) {
  EXPECT_THAT(PromptWords("A 3D render, of a Gray-cow!"),
              ElementsAre("a", "d", "render", "of", "a", "gray", "cow"));
  EXPECT_TRUE(PromptWords(" 12, ").empty());
}

TEST(ColourWordsTest, LastColourWordIsTheEditColour) {
  EXPECT_THAT(LastColourWord("a 3d render of a gray cow with yellow necklace"),
              Optional(IsColour(Vec3{0.8f, 1.0f, 0.0f})));
  EXPECT_THAT(LastColourWord("a 3d render of a gray cow with gold chain necklace"),
              Optional(IsColour(Named("gold"))));
  EXPECT_THAT(LastColourWord("A 3D Render Of A Cow With RED Flip Flops"),
              Optional(IsColour(Named("red"))));
  // Only whole words count: "reddish", "tangent", "goldfish" are not colours.
  EXPECT_THAT(LastColourWord("a gray tangent with reddish goldfish"),
              Optional(IsColour(Vec3{0.71f, 0.71f, 0.71f})));
  EXPECT_FALSE(LastColourWord("a 3d render of a cow with tiger stripe belt").has_value());
  EXPECT_FALSE(LastColourWord("").has_value());
}

TEST(ColourWordsTest, ParseColourAcceptsWordsAndTriples) {
  absl::StatusOr<Vec3> triple = ParseColour(" 0.1, 0.25 ,1 ");
  ASSERT_TRUE(triple.ok()) << triple.status();
  EXPECT_THAT(*triple, IsColour(Vec3{0.1f, 0.25f, 1.f}));
  absl::StatusOr<Vec3> word = ParseColour("Yellow");
  ASSERT_TRUE(word.ok()) << word.status();
  EXPECT_THAT(*word, IsColour(Vec3{0.8f, 1.f, 0.f}));
}

TEST(ColourWordsTest, ParseColourRejectsMalformedText) {
  for (const char* text : {"", "chartreuse", "0.1,0.2", "0.1,0.2,0.3,0.4", "a,b,c", "1.5,0,0",
                           "-0.1,0,0", "nan,0,0", "0.1,,0.3"}) {
    absl::StatusOr<Vec3> colour = ParseColour(text);
    EXPECT_EQ(colour.status().code(), absl::StatusCode::kInvalidArgument) << text;
    EXPECT_THAT(colour.status().message(), HasSubstr("r,g,b")) << text;
  }
}

}  // namespace
}  // namespace pb
