/** @file structured_text.h
 *  @brief The one place JSON and YAML documents from outside are parsed: every document gets a
 *  size, depth and node bound, YAML aliases are expanded under that bound (cycles refused),
 *  duplicate keys are errors, and every string must be UTF-8. Errors name the source, the line
 *  (YAML) and the limit. */
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "common/status.h"

namespace pb {

struct TextLimits {
  int64_t max_bytes = int64_t(1) << 20;  // configs and state files are a few KiB
  int max_depth = 32;                    // nesting of mappings and lists
  int64_t max_nodes = 100'000;           // after YAML alias expansion
};

/// A JSON document (objects keep their key order).
absl::StatusOr<nlohmann::ordered_json> ParseJsonText(std::string_view text, const std::string& source,
                                                     const TextLimits& limits = {});

/// The same, into nlohmann::json (keys sorted), for readers that use that type.
absl::StatusOr<nlohmann::json> ParseJsonTextSorted(std::string_view text, const std::string& source,
                                                   const TextLimits& limits = {});

/// A YAML document as JSON: plain scalars become booleans/integers/numbers where they read as
/// one, quoted scalars stay strings, `~`/empty is null. One document; keys are scalars.
absl::StatusOr<nlohmann::ordered_json> ParseYamlText(std::string_view text, const std::string& source,
                                                     const TextLimits& limits = {});

/// JSON if the first non-blank character is '{', otherwise YAML (an empty document is {}).
absl::StatusOr<nlohmann::ordered_json> ParseJsonOrYamlText(std::string_view text, const std::string& source,
                                                           const TextLimits& limits = {});

/// OK when `s` is well-formed UTF-8 (no overlong forms, surrogates or code points past U+10FFFF);
/// otherwise InvalidArgument naming `what` and the byte offset of the first bad byte.
absl::Status CheckUtf8(std::string_view s, std::string_view what);

}  // namespace pb
