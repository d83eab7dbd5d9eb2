/** @file child_process.h
 *  @brief A real `paintbrush` service (scorer, renderer, coordinator) as a child of the test. */
#pragma once

#include <sys/types.h>

#include <ostream>
#include <string>
#include <vector>

#include "absl/time/time.h"

namespace pb::test_support {

/// What a child had come to when last waited for: still running, exited with a code, or
/// killed by a signal. Compare with ==; gtest prints it as "exited with code 1" etc.
struct ProcessEnd {
  enum class Kind { kRunning, kExited, kKilled };
  Kind kind = Kind::kRunning;
  int value = 0;  ///< the exit code (kExited) or the signal number (kKilled)

  static ProcessEnd Running() { return {Kind::kRunning, 0}; }
  static ProcessEnd Exited(int code) { return {Kind::kExited, code}; }
  static ProcessEnd Killed(int signal) { return {Kind::kKilled, signal}; }
  bool operator==(const ProcessEnd& other) const {
    return kind == other.kind && value == other.value;
  }
  bool operator!=(const ProcessEnd& other) const { return !(*this == other); }
};
void PrintTo(const ProcessEnd& end, std::ostream* os);

/// `paintbrush ARGS...` whose first stdout line is "<what> listening on HOST:PORT metrics
/// HOST:MPORT" (or "... metrics none"). SIGKILLed and reaped with the object, and killed by the
/// kernel when the thread that started it dies (PR_SET_PDEATHSIG).
class ChildProcess {
 public:
  /// `log_path`: stderr is appended there; empty, it is the test's. `prefix`: words run before
  /// the binary, e.g. {"ip", "netns", "exec", "ns1"}.
  explicit ChildProcess(const std::vector<std::string>& args, const std::string& log_path = "",
                        const std::vector<std::string>& prefix = {});
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  /// Reads the first stdout line; false when none came within `timeout` or it names no port.
  bool AwaitListening(absl::Duration timeout);
  /// That line without its newline (what was read of it on failure).
  const std::string& listening_line() const { return line_; }
  /// "HOST:PORT" of the gRPC listener, and its port.
  const std::string& address() const { return address_; }
  int port() const { return port_; }
  /// The metrics port; 0 for "metrics none".
  int metrics_port() const { return metrics_port_; }

  void Signal(int signal);
  /// Waits up to `timeout` for the child to end; Running() when it has not.
  ProcessEnd AwaitExit(absl::Duration timeout);
  /// The stderr log so far ("" when stderr is inherited).
  std::string Log() const;

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  bool exited_ = false;
  ProcessEnd end_;
  std::string log_path_, line_, address_;
  int port_ = 0, metrics_port_ = 0;
};

}  // namespace pb::test_support
