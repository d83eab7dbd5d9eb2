/** @file colour_words.h
 *  @brief The colour vocabulary the analytic stages read from prompts ("... with yellow
 *  necklace"), and a parser for colours given as settings. */
#pragma once

#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "absl/types/optional.h"
#include "common/status.h"
#include "common/vec.h"

namespace pb {

/// The highlight colour of the localization branch (the paper's yellow).
inline constexpr Vec3 kHighlightColour{0.8f, 1.0f, 0.0f};
/// The neutral colour of the object outside the region (the paper's gray).
inline constexpr Vec3 kGrayColour{0.71f, 0.71f, 0.71f};

/// The words of `text`: maximal runs of ASCII letters, lowercased (as T5's preprocessing).
std::vector<std::string> PromptWords(absl::string_view text);

/// RGB in [0,1] of a lowercase colour word ("yellow", "gold", "grey", ...), if it is one.
absl::optional<Vec3> ColourByName(absl::string_view name);

/// The last colour word of `text` (whole words, case-insensitive), e.g. gold for
/// "a 3d render of a gray cow with gold chain necklace"; nullopt when it names none.
absl::optional<Vec3> LastColourWord(absl::string_view text);

/// Parses a colour word or "r,g,b" with each component in [0,1].
absl::StatusOr<Vec3> ParseColour(absl::string_view text);

}  // namespace pb
