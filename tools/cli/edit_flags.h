/** @file edit_flags.h
 *  @brief The flags that define an edit, shared by `paintbrush edit` (runs it here) and
 *  `paintbrush submit` (sends it to a coordinator), so both accept the same edit. */
#pragma once

#include "coordinator/edit_config.h"
#include "tools/cli/args.h"

namespace pb::cli {

/// Declares the edit flags; `local` adds the scorer choice (--scorer, --stage1, --stage2),
/// which a coordinator decides for itself.
void AddEditFlags(Args& args, bool local);
/// The names AddEditFlags declared (for "cannot be combined with" checks).
const std::vector<std::string>& EditFlagNames();
/// --preset, then --config, then the other flags, each over the last.
absl::Status BuildEditConfig(const Args& args, EditConfig& config);

}  // namespace pb::cli
