#include "coordinator/prompts.h"

#include <string>
#include <utility>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

PromptSpec Cow(const std::string& style, const std::string& edit) {
  PromptSpec spec;
  spec.object = "cow";
  spec.prefix = "a";
  spec.style = style;
  spec.edit = edit;
  return spec;
}

void ExpectRejected(const PromptSpec& spec, const std::string& field) {
  const absl::StatusOr<BranchPrompts> prompts = BuildPrompts(spec);
  ASSERT_FALSE(prompts.ok()) << "accepted, field " << field;
  EXPECT_EQ(prompts.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(prompts.status().message(), HasSubstr(field)) << prompts.status();
}

TEST(BuildPromptsTest, FollowsTheAuthorsTemplates) {
  const absl::StatusOr<BranchPrompts> p = BuildPrompts(Cow("gold chain link", "necklace"));
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->texture, "a 3d render of a gray cow with a gold chain link necklace");
  EXPECT_EQ(p->localization, "a 3d render of a gray cow with a yellow necklace");
  EXPECT_EQ(p->background, "a 3d render of a cow with a yellow necklace");
}

// The example sentences of the reference notes (style "gold", edit "chain link necklace").
TEST(BuildPromptsTest, ReproducesTheReferenceExample) {
  const absl::StatusOr<BranchPrompts> p = BuildPrompts(Cow("gold", "chain link necklace"));
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->localization, "a 3d render of a gray cow with a yellow chain link necklace");
  EXPECT_EQ(p->texture, "a 3d render of a gray cow with a gold chain link necklace");
  EXPECT_EQ(p->background, "a 3d render of a cow with a yellow chain link necklace");
}

TEST(BuildPromptsTest, EmptyPrefixAddsNoSpace) {
  PromptSpec spec;
  spec.object = "person";
  spec.style = "colorful";
  spec.edit = "polo shirt";
  const absl::StatusOr<BranchPrompts> p = BuildPrompts(spec);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->texture, "a 3d render of a gray person with colorful polo shirt");
  EXPECT_EQ(p->localization, "a 3d render of a gray person with yellow polo shirt");
  EXPECT_EQ(p->background, "a 3d render of a person with yellow polo shirt");
}

TEST(BuildPromptsTest, EmptyStyleDropsItFromTheTexturePrompt) {
  const absl::StatusOr<BranchPrompts> p = BuildPrompts(Cow("", "necklace"));
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->texture, "a 3d render of a gray cow with a necklace");
  EXPECT_EQ(p->localization, "a 3d render of a gray cow with a yellow necklace");
}

TEST(BuildPromptsTest, EachOverrideReplacesOnlyItsOwnPrompt) {
  PromptSpec spec = Cow("gold", "necklace");
  spec.texture = "a shiny golden necklace on a cow";
  absl::StatusOr<BranchPrompts> p = BuildPrompts(spec);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->texture, "a shiny golden necklace on a cow");
  EXPECT_EQ(p->localization, "a 3d render of a gray cow with a yellow necklace");
  EXPECT_EQ(p->background, "a 3d render of a cow with a yellow necklace");

  spec = Cow("gold", "necklace");
  spec.localization = "L";
  spec.background = "B";
  p = BuildPrompts(spec);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->localization, "L");
  EXPECT_EQ(p->texture, "a 3d render of a gray cow with a gold necklace");
  EXPECT_EQ(p->background, "B");
}

TEST(BuildPromptsTest, ThreeOverridesMakeObjectAndEditOptional) {
  PromptSpec spec;
  spec.object = "";
  spec.edit = "";
  spec.localization = "L";
  spec.texture = "T";
  spec.background = "B";
  const absl::StatusOr<BranchPrompts> p = BuildPrompts(spec);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->localization, "L");
  EXPECT_EQ(p->texture, "T");
  EXPECT_EQ(p->background, "B");

  // With one template still in use, its words are required again.
  spec.background = "";
  ExpectRejected(spec, "object");
}

TEST(BuildPromptsTest, RejectsEmptyObjectAndEdit) {
  PromptSpec spec = Cow("gold", "necklace");
  spec.object = "";
  ExpectRejected(spec, "object");
  spec.object = "  \t ";
  ExpectRejected(spec, "object");
  spec = Cow("gold", "necklace");
  spec.edit = "";
  ExpectRejected(spec, "edit");
  spec.edit = " ";
  ExpectRejected(spec, "edit");
}

TEST(BuildPromptsTest, RejectsOverlongWordsNamingTheField) {
  const std::string overlong(kMaxPromptBytes + 1, 'x');
  const std::pair<const char*, std::string PromptSpec::*> words[] = {
      {"object", &PromptSpec::object},
      {"edit", &PromptSpec::edit},
      {"style", &PromptSpec::style},
      {"prefix", &PromptSpec::prefix}};
  for (const auto& [name, word] : words) {
    PromptSpec spec = Cow("gold", "necklace");
    spec.*word = overlong;
    ExpectRejected(spec, name);
  }
  PromptSpec spec = Cow("gold", "necklace");
  spec.texture = overlong;
  ExpectRejected(spec, "texture");
}

TEST(BuildPromptsTest, TheLimitIsOnBytesAndInclusive) {
  PromptSpec spec = Cow("gold", "necklace");
  spec.localization = std::string(kMaxPromptBytes, 'x');
  EXPECT_TRUE(BuildPrompts(spec).ok());
  // Two bytes per character: 257 of them are 514 bytes.
  spec = Cow("gold", "necklace");
  spec.style.clear();
  for (int i = 0; i < kMaxPromptBytes / 2 + 1; ++i) spec.style += "\xC3\xA9";
  ExpectRejected(spec, "style");
}

// A composed prompt can pass the per-word checks and still be too long for the scorer.
TEST(BuildPromptsTest, RejectsAComposedPromptOverTheLimit) {
  PromptSpec spec = Cow(std::string(300, 's'), std::string(300, 'e'));
  ExpectRejected(spec, "texture");
}

TEST(BuildPromptsTest, RejectsControlCharactersNamingTheField) {
  PromptSpec spec = Cow("gold\nred", "necklace");
  ExpectRejected(spec, "style");
  spec = Cow("gold", "neck\tlace");
  ExpectRejected(spec, "edit");
  spec = Cow("gold", "necklace");
  spec.prefix = "a\x7f";
  ExpectRejected(spec, "prefix");
  spec = Cow("gold", "necklace");
  spec.object = std::string("c\0w", 3);
  ExpectRejected(spec, "object");
  spec = Cow("gold", "necklace");
  spec.background = "a\rb";
  ExpectRejected(spec, "background");
}

TEST(BuildPromptsTest, AcceptsNonAsciiText) {
  PromptSpec spec = Cow("papier-m\xC3\xA2\x63h\xC3\xA9", "necklace");
  const absl::StatusOr<BranchPrompts> p = BuildPrompts(spec);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->texture, "a 3d render of a gray cow with a papier-m\xC3\xA2\x63h\xC3\xA9 necklace");
}

}  // namespace
}  // namespace pb
