#include "tests/support/open_watch.h"

#include <gtest/gtest.h>
#include <sys/inotify.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace pb::test_support {

OpenWatch::OpenWatch() : fd_(inotify_init1(IN_NONBLOCK | IN_CLOEXEC)) {
  if (fd_ < 0) ADD_FAILURE() << "inotify_init1: " << std::strerror(errno);
}

OpenWatch::~OpenWatch() {
  if (fd_ >= 0) close(fd_);
}

void OpenWatch::Watch(const std::string& path) {
  if (inotify_add_watch(fd_, path.c_str(), IN_OPEN) < 0)
    ADD_FAILURE() << "inotify_add_watch " << path << ": " << std::strerror(errno);
}

int OpenWatch::Opens() {
  int opens = 0;
  alignas(inotify_event) char buffer[4096];
  for (ssize_t n; (n = read(fd_, buffer, sizeof buffer)) > 0;)
    for (const char* p = buffer; p < buffer + n;) {
      const auto* event = reinterpret_cast<const inotify_event*>(p);
      opens += (event->mask & IN_OPEN) != 0;
      p += sizeof(inotify_event) + event->len;
    }
  return opens;
}

}  // namespace pb::test_support
