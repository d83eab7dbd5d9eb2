/** @file scratch_dir.h
 *  @brief A fresh folder per test under the test temp dir, removed with the object. */
#pragma once

#include <string>

namespace pb::test_support {

class ScratchDir {
 public:
  ScratchDir();  // a test failure (and an empty path) when it cannot be made
  ~ScratchDir();
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;

  const std::string& path() const { return path_; }
  /// path()/name.
  std::string operator/(const std::string& name) const;
  /// Writes `contents` to path()/name (creating sub-folders) and returns the full path.
  std::string Write(const std::string& name, const std::string& contents) const;

 private:
  std::string path_;
};

}  // namespace pb::test_support
