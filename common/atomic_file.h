/** @file atomic_file.h
 *  @brief Whole-file writes that either fully happen or leave the old file untouched. */
#pragma once

#include <string>
#include <string_view>

#include "common/status.h"

namespace pb {

/// Writes to "<path>.tmp.<pid>" then renames over `path`.
absl::Status WriteFileAtomic(const std::string& path, std::string_view bytes);
absl::StatusOr<std::string> ReadFile(const std::string& path);
/// Creates `dir` (and parents) and checks that a file can be created in it.
absl::Status EnsureWritableDir(const std::string& dir);
/// A temporary path beside `path` that WriteFileAtomic-style writers rename into place.
std::string TempPathFor(const std::string& path);

}  // namespace pb
