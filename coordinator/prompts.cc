#include "coordinator/prompts.h"

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace pb {
namespace {

absl::Status CheckWords(const std::string& field, const std::string& value, bool required) {
  if (required && absl::StripAsciiWhitespace(value).empty())
    return absl::InvalidArgumentError(absl::StrCat(field, ": must not be empty"));
  if (value.size() > size_t(kMaxPromptBytes))
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": ", value.size(), " bytes is longer than the limit of ", kMaxPromptBytes));
  for (unsigned char c : value)
    if (c < 0x20 || c == 0x7f)
      return absl::InvalidArgumentError(absl::StrCat(field, ": contains a control character"));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<BranchPrompts> BuildPrompts(const PromptSpec& spec) {
  const bool all_overridden = !spec.localization.empty() && !spec.texture.empty() && !spec.background.empty();
  RETURN_IF_ERROR(CheckWords("object", spec.object, !all_overridden));
  RETURN_IF_ERROR(CheckWords("edit", spec.edit, !all_overridden));
  RETURN_IF_ERROR(CheckWords("style", spec.style, false));
  RETURN_IF_ERROR(CheckWords("prefix", spec.prefix, false));
  const std::string prefix = spec.prefix.empty() ? "" : absl::StrCat(spec.prefix, " ");
  BranchPrompts p;
  p.localization = absl::StrCat("a 3d render of a gray ", spec.object, " with ", prefix, "yellow ", spec.edit);
  p.texture = spec.style.empty()
                  ? absl::StrCat("a 3d render of a gray ", spec.object, " with ", prefix, spec.edit)
                  : absl::StrCat("a 3d render of a gray ", spec.object, " with ", prefix, spec.style, " ", spec.edit);
  p.background = absl::StrCat("a 3d render of a ", spec.object, " with ", prefix, "yellow ", spec.edit);
  if (!spec.localization.empty()) p.localization = spec.localization;
  if (!spec.texture.empty()) p.texture = spec.texture;
  if (!spec.background.empty()) p.background = spec.background;
  RETURN_IF_ERROR(CheckWords("prompt (localization)", p.localization, true));
  RETURN_IF_ERROR(CheckWords("prompt (texture)", p.texture, true));
  RETURN_IF_ERROR(CheckWords("prompt (background)", p.background, true));
  return p;
}

}  // namespace pb
