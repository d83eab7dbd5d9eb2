/** @file fuzz_support.h
 *  @brief What the libFuzzer harnesses share: the loaders read files, so inputs go through a
 *  per-process scratch folder (in memory under /dev/shm where there is one). */
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace pb::fuzz {

/// Writes `bytes` to `name` in this process's scratch folder and returns the file's path; the
/// same name is overwritten by the next input. The folder goes when the process exits.
std::string WriteScratchFile(const std::string& name, const std::string& bytes);

/// The fuzz input as a string.
inline std::string AsString(const uint8_t* data, size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

/// Aborts (a libFuzzer crash) with `what` when `ok` is false: for invariants an accepted input
/// must satisfy.
void Require(bool ok, const char* what);

}  // namespace pb::fuzz
