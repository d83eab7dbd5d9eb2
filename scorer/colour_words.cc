#include "scorer/colour_words.h"

#include <cmath>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace pb {
namespace {

struct NamedColour {
  absl::string_view name;
  Vec3 rgb;
};

// Single words only: prompts are matched word by word. Yellow and gray are the paper's
// highlight and neutral colours, so that the prompts y_l and y_t name exactly those.
constexpr NamedColour kColours[] = {
    {"yellow", kHighlightColour},
    {"gray", kGrayColour},
    {"grey", kGrayColour},
    {"gold", {1.0f, 0.84f, 0.0f}},
    {"golden", {1.0f, 0.84f, 0.0f}},
    {"silver", {0.75f, 0.75f, 0.78f}},
    {"bronze", {0.8f, 0.5f, 0.2f}},
    {"copper", {0.72f, 0.45f, 0.2f}},
    {"red", {0.9f, 0.1f, 0.1f}},
    {"crimson", {0.86f, 0.08f, 0.24f}},
    {"maroon", {0.5f, 0.0f, 0.0f}},
    {"orange", {1.0f, 0.5f, 0.0f}},
    {"brown", {0.5f, 0.3f, 0.12f}},
    {"tan", {0.82f, 0.71f, 0.55f}},
    {"beige", {0.92f, 0.86f, 0.7f}},
    {"green", {0.1f, 0.7f, 0.2f}},
    {"lime", {0.6f, 1.0f, 0.2f}},
    {"teal", {0.0f, 0.5f, 0.5f}},
    {"turquoise", {0.25f, 0.88f, 0.82f}},
    {"cyan", {0.0f, 0.85f, 0.9f}},
    {"blue", {0.1f, 0.3f, 0.9f}},
    {"navy", {0.05f, 0.1f, 0.4f}},
    {"purple", {0.5f, 0.2f, 0.7f}},
    {"violet", {0.56f, 0.0f, 1.0f}},
    {"magenta", {0.9f, 0.0f, 0.9f}},
    {"pink", {1.0f, 0.6f, 0.75f}},
    {"white", {1.0f, 1.0f, 1.0f}},
    {"black", {0.0f, 0.0f, 0.0f}},
};

}  // namespace

absl::optional<Vec3> ColourByName(absl::string_view name) {
  for (const NamedColour& colour : kColours) {
    if (colour.name == name) return colour.rgb;
  }
  return absl::nullopt;
}

std::vector<std::string> PromptWords(absl::string_view text) {
  std::vector<std::string> words;
  size_t i = 0;
  while (i < text.size()) {
    if (!absl::ascii_isalpha(text[i])) {
      ++i;
      continue;
    }
    size_t end = i;
    while (end < text.size() && absl::ascii_isalpha(text[end])) ++end;
    words.push_back(absl::AsciiStrToLower(text.substr(i, end - i)));
    i = end;
  }
  return words;
}

absl::optional<Vec3> LastColourWord(absl::string_view text) {
  const std::vector<std::string> words = PromptWords(text);
  for (auto it = words.rbegin(); it != words.rend(); ++it) {
    if (absl::optional<Vec3> rgb = ColourByName(*it)) return rgb;
  }
  return absl::nullopt;
}

absl::StatusOr<Vec3> ParseColour(absl::string_view text) {
  const absl::string_view trimmed = absl::StripAsciiWhitespace(text);
  if (absl::optional<Vec3> named = ColourByName(absl::AsciiStrToLower(trimmed))) return *named;
  const std::vector<absl::string_view> parts = absl::StrSplit(trimmed, ',');
  float rgb[3];
  bool ok = parts.size() == 3;
  for (size_t c = 0; ok && c < 3; ++c) {
    ok = absl::SimpleAtof(absl::StripAsciiWhitespace(parts[c]), &rgb[c]) && std::isfinite(rgb[c]) &&
         rgb[c] >= 0.f && rgb[c] <= 1.f;
  }
  if (!ok) {
    return absl::InvalidArgumentError(
        absl::StrCat("expected a colour word or r,g,b with components in [0,1], got '", text, "'"));
  }
  return Vec3{rgb[0], rgb[1], rgb[2]};
}

}  // namespace pb
