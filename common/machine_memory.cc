#include "common/machine_memory.h"

#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <string>

namespace pb {
namespace {

// A cgroup limit file's number; 0 for "max", a missing file or an unlimited v1 value.
int64_t CgroupLimit(const char* path) {
  std::ifstream in(path);
  std::string text;
  if (!(in >> text) || text == "max") return 0;
  try {
    const long long v = std::stoll(text);
    return v > 0 && v < (int64_t(1) << 60) ? v : 0;
  } catch (...) {
    return 0;
  }
}

}  // namespace

int64_t MachineMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  int64_t bytes = pages > 0 && page > 0 ? int64_t(pages) * page : 0;
  for (const char* path : {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"})
    if (const int64_t limit = CgroupLimit(path); limit > 0) bytes = bytes > 0 ? std::min(bytes, limit) : limit;
  return bytes;
}

int64_t DefaultMemoryBudgetBytes() {
  const int64_t bytes = MachineMemoryBytes();
  return bytes > 0 ? bytes / 5 * 4 : int64_t(8) << 30;
}

}  // namespace pb
