#include "tests/support/scratch_dir.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace pb::test_support {

namespace fs = std::filesystem;

ScratchDir::ScratchDir() {
  // mkdtemp: unique even across the parallel test processes ctest starts.
  std::string pattern = ::testing::TempDir() + "pb_test_XXXXXX";
  if (mkdtemp(pattern.data()) == nullptr) {
    ADD_FAILURE() << "mkdtemp " << pattern << ": " << std::strerror(errno);
    pattern.clear();
  }
  path_ = pattern;
}

ScratchDir::~ScratchDir() {
  std::error_code ec;
  if (!path_.empty()) fs::remove_all(path_, ec);
}

std::string ScratchDir::operator/(const std::string& name) const {
  return (fs::path(path_) / name).string();
}

std::string ScratchDir::Write(const std::string& name, const std::string& contents) const {
  const fs::path path = fs::path(path_) / name;
  std::error_code ec;
  fs::create_directories(path.parent_path(), ec);
  std::ofstream(path, std::ios::binary) << contents;
  return path.string();
}

}  // namespace pb::test_support
