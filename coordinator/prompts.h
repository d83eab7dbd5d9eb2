/** @file prompts.h
 *  @brief The three branch prompts built from object / edit / style / prefix (authors' templates). */
#pragma once

#include <string>

#include "common/status.h"

namespace pb {

struct PromptSpec {
  std::string object = "creature";
  std::string edit = "tail";
  std::string style = "blue";
  std::string prefix;  // e.g. "a" -> "... with a gold chain necklace"
  // Non-empty overrides replace the template outright.
  std::string localization, texture, background;
};

struct BranchPrompts {
  std::string localization;  // y_l: "a 3d render of a gray {object} with {prefix}yellow {edit}"
  std::string texture;       // y_t: "a 3d render of a gray {object} with {prefix}{style} {edit}"
  std::string background;    // y_b: "a 3d render of a {object} with {prefix}yellow {edit}"
};

constexpr int kMaxPromptBytes = 512;

/// Fails with InvalidArgument naming the field when a word is empty, too long or not printable.
absl::StatusOr<BranchPrompts> BuildPrompts(const PromptSpec& spec);

}  // namespace pb
