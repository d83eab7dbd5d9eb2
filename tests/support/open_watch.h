/** @file open_watch.h
 *  @brief Seeing whether code under test opened a file: inotify IN_OPEN on chosen files. */
#pragma once

#include <string>

namespace pb::test_support {

/// Counts the opens of the files it watches. The kernel queues the event in the open call
/// itself, so the count is complete once the code under test returns. Identical events in a
/// row are merged: read the count after each operation.
class OpenWatch {
 public:
  OpenWatch();  // a test failure when inotify is unavailable
  ~OpenWatch();
  OpenWatch(const OpenWatch&) = delete;
  OpenWatch& operator=(const OpenWatch&) = delete;

  void Watch(const std::string& path);  // a test failure when it cannot be watched
  /// Opens seen since the last call.
  int Opens();

 private:
  int fd_;
};

}  // namespace pb::test_support
