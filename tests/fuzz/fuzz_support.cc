#include "tests/fuzz/fuzz_support.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <system_error>

namespace pb::fuzz {
namespace {

namespace fs = std::filesystem;

const fs::path& ScratchDir() {
  static const fs::path* dir = [] {
    std::error_code error;
    const fs::path base = fs::is_directory("/dev/shm", error) ? fs::path("/dev/shm") : fs::temp_directory_path();
    auto* path = new fs::path(base / ("pb-fuzz-" + std::to_string(getpid())));
    fs::create_directories(*path, error);
    if (error) {
      std::fprintf(stderr, "fuzz: cannot create %s: %s\n", path->c_str(), error.message().c_str());
      std::abort();
    }
    std::atexit([] {
      std::error_code ignored;
      fs::remove_all(ScratchDir(), ignored);
    });
    return path;
  }();
  return *dir;
}

}  // namespace

std::string WriteScratchFile(const std::string& name, const std::string& bytes) {
  const fs::path path = ScratchDir() / name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), std::streamsize(bytes.size()));
  out.close();
  Require(bool(out), "writing the scratch file failed");
  return path.string();
}

void Require(bool ok, const char* what) {
  if (ok) return;
  std::fprintf(stderr, "fuzz: invariant broken: %s\n", what);
  std::abort();
}

}  // namespace pb::fuzz
