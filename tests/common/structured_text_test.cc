#include "common/structured_text.h"

#include <gtest/gtest.h>

#include <string>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

namespace pb {
namespace {

using Json = nlohmann::ordered_json;

// The refusal is InvalidArgument and names the source and every given word.
void ExpectRefused(const absl::StatusOr<Json>& parsed, std::initializer_list<const char*> words) {
  ASSERT_FALSE(parsed.ok()) << parsed->dump();
  EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument) << parsed.status();
  EXPECT_NE(parsed.status().message().find("doc"), std::string::npos) << parsed.status();
  for (const char* w : words)
    EXPECT_NE(parsed.status().message().find(w), std::string::npos) << "missing \"" << w << "\": " << parsed.status();
}

TEST(StructuredTextTest, YamlBecomesTypedJson) {
  auto j = ParseYamlText("a: 1\nb: 2.5\nc: true\nd: \"7\"\ne: [x, ~, -3]\nf: {g: .nan}\nh: !!str 12\n", "doc");
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ((*j)["a"], 1);
  EXPECT_EQ((*j)["b"], 2.5);
  EXPECT_EQ((*j)["c"], true);
  EXPECT_EQ((*j)["d"], "7");  // quoted: text
  EXPECT_EQ((*j)["e"], Json::parse(R"(["x", null, -3])"));
  EXPECT_EQ((*j)["f"]["g"], ".nan");  // no digits: text, not a number
  EXPECT_EQ((*j)["h"], "12");         // an explicit tag: text
  // Key order is the document's.
  std::string keys;
  for (auto it = j->begin(); it != j->end(); ++it) keys += it.key();
  EXPECT_EQ(keys, "abcdefh");
}

TEST(StructuredTextTest, AliasesExpandToCopies) {
  auto j = ParseYamlText("base: &b [1, 2]\nother: *b\n", "doc");
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ((*j)["other"], Json::parse("[1, 2]"));
}

TEST(StructuredTextTest, SelfReferencingAliasesAreCycles) {
  ExpectRefused(ParseYamlText("&a [*a]", "doc"), {"line 1", "cycle"});
  ExpectRefused(ParseYamlText("x: &a {y: [1, *a]}", "doc"), {"cycle"});
}

TEST(StructuredTextTest, AliasBombsStopAtTheNodeLimit) {
  // Nine levels of nine aliases each: 9^9 nodes if expanded.
  std::string doc = "a: &a [x, x, x, x, x, x, x, x, x]\n";
  for (char c = 'b'; c <= 'i'; ++c) {
    doc += absl::StrCat(std::string(1, c), ": &", std::string(1, c), " [");
    for (int k = 0; k < 9; ++k) doc += absl::StrCat(k ? ", " : "", "*", std::string(1, char(c - 1)));
    doc += "]\n";
  }
  TextLimits limits;
  limits.max_nodes = 5000;
  ExpectRefused(ParseYamlText(doc, "doc", limits), {"5000 nodes"});
}

TEST(StructuredTextTest, NestingIsBounded) {
  ExpectRefused(ParseYamlText("a: " + std::string(200, '[') + std::string(200, ']'), "doc"), {"deeper than 32"});
  std::string dashes;
  for (int i = 0; i < 5000; ++i) dashes += "- ";
  ExpectRefused(ParseYamlText(dashes + "x", "doc"), {"deeper than 32"});
  ExpectRefused(ParseJsonText("{\"a\":" + std::string(100000, '['), "doc"), {"deeper than 32"});
  // An unclosed flow collection is refused, whatever yaml-cpp makes of it.
  EXPECT_FALSE(ParseYamlText("a: " + std::string(100000, '['), "doc").ok());
}

TEST(StructuredTextTest, DuplicateKeysAreRefused) {
  ExpectRefused(ParseYamlText("steps: 3\nviews: 1\nsteps: 4\n", "doc"), {"line 3", "duplicate key \"steps\""});
  ExpectRefused(ParseJsonText(R"({"a": {"b": 1, "b": 2}})", "doc"), {"duplicate key \"b\""});
  // The same key in two different mappings is fine.
  EXPECT_TRUE(ParseJsonText(R"({"a": {"b": 1}, "c": {"b": 2}})", "doc").ok());
}

TEST(StructuredTextTest, OnlyOneYamlDocument) {
  ExpectRefused(ParseYamlText("a: 1\n---\nb: 2\n", "doc"), {"document"});
}

TEST(StructuredTextTest, SizeIsBounded) {
  TextLimits limits;
  limits.max_bytes = 10;
  ExpectRefused(ParseJsonOrYamlText("{\"steps\": 12345}", "doc", limits), {"over the limit of 10 bytes"});
  ExpectRefused(ParseJsonOrYamlText("steps: 12345", "doc", limits), {"over the limit of 10 bytes"});
}

TEST(StructuredTextTest, ScalarsMustBeUtf8) {
  ExpectRefused(ParseYamlText("style: \"\xff red\"\n", "doc"), {"UTF-8", "0xff"});
  ExpectRefused(ParseJsonText("{\"style\": \"\xc3\"}", "doc"), {"UTF-8"});
  EXPECT_TRUE(ParseYamlText("style: \"gr\xc3\xbcn\"\n", "doc").ok());
}

TEST(StructuredTextTest, EmptyYamlIsAnEmptyMapping) {
  auto j = ParseJsonOrYamlText("# nothing\n", "doc");
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(*j, Json::object());
}

TEST(StructuredTextTest, Utf8Checks) {
  EXPECT_TRUE(CheckUtf8("plain", "s").ok());
  EXPECT_TRUE(CheckUtf8("\xe2\x82\xac \xf0\x9f\x8e\xa8", "s").ok());  // € and an emoji
  for (const char* bad : {"\xff", "\xc0\xaf", "\xe0\x80\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80", "ab\xe2\x82"}) {
    const absl::Status st = CheckUtf8(bad, "prompt");
    EXPECT_FALSE(st.ok()) << absl::CHexEscape(bad);
    EXPECT_NE(st.message().find("prompt: not valid UTF-8"), std::string::npos) << st;
  }
  EXPECT_NE(CheckUtf8("ab\xff", "s").message().find("offset 2"), std::string::npos);
}

}  // namespace
}  // namespace pb
