#include "tests/support/child_process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/time/clock.h"

namespace pb::test_support {
namespace {

// The port after the last ':' of "HOST:PORT"; 0 when there is none.
int PortOf(absl::string_view address) {
  const size_t colon = address.rfind(':');
  int port = 0;
  if (colon == absl::string_view::npos || !absl::SimpleAtoi(address.substr(colon + 1), &port)) {
    return 0;
  }
  return port;
}

}  // namespace

void PrintTo(const ProcessEnd& end, std::ostream* os) {
  switch (end.kind) {
    case ProcessEnd::Kind::kRunning:
      *os << "still running";
      break;
    case ProcessEnd::Kind::kExited:
      *os << "exited with code " << end.value;
      break;
    case ProcessEnd::Kind::kKilled:
      *os << "killed by signal " << end.value << " (" << strsignal(end.value) << ")";
      break;
  }
}

ChildProcess::ChildProcess(const std::vector<std::string>& args, const std::string& log_path,
                           const std::vector<std::string>& prefix)
    : log_path_(log_path) {
  std::vector<std::string> words = prefix;
  words.push_back(PB_BINARY_DIR "/paintbrush");
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& word : words) argv.push_back(word.data());
  argv.push_back(nullptr);
  // Close-on-exec: children started by other threads must not hold this pipe's write end.
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) return;
  const int log = log_path.empty()
                      ? -1
                      : open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  pid_ = fork();
  if (pid_ == 0) {
    // Only async-signal-safe calls between fork and exec.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    dup2(fds[1], STDOUT_FILENO);
    if (log >= 0) dup2(log, STDERR_FILENO);
    execvp(argv[0], argv.data());
    _exit(127);
  }
  if (log >= 0) close(log);
  close(fds[1]);
  stdout_fd_ = fds[0];
}

ChildProcess::~ChildProcess() {
  if (pid_ > 0 && !exited_) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  if (stdout_fd_ >= 0) close(stdout_fd_);
}

bool ChildProcess::AwaitListening(absl::Duration timeout) {
  if (pid_ <= 0) return false;
  const absl::Time deadline = absl::Now() + timeout;
  line_.clear();
  // A byte at a time: what follows the line stays in the pipe, unread.
  for (char c = 0; c != '\n';) {
    const int64_t left_ms = absl::ToInt64Milliseconds(deadline - absl::Now());
    pollfd fd{stdout_fd_, POLLIN, 0};
    if (left_ms <= 0 || poll(&fd, 1, int(left_ms)) <= 0) return false;
    if (read(stdout_fd_, &c, 1) != 1) return false;
    if (c != '\n') line_.push_back(c);
  }
  // "<what> listening on HOST:PORT metrics HOST:MPORT"
  const size_t at = line_.find(" listening on ");
  if (at == std::string::npos) return false;
  const std::vector<std::string> words =
      absl::StrSplit(absl::string_view(line_).substr(at + 14), ' ', absl::SkipEmpty());
  if (words.empty()) return false;
  address_ = words[0];
  port_ = PortOf(address_);
  if (words.size() >= 3 && words[1] == "metrics") metrics_port_ = PortOf(words[2]);
  return port_ > 0;
}

void ChildProcess::Signal(int signal) {
  if (pid_ > 0 && !exited_) kill(pid_, signal);
}

ProcessEnd ChildProcess::AwaitExit(absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (pid_ > 0 && !exited_) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      exited_ = true;
      end_ = WIFSIGNALED(status) ? ProcessEnd::Killed(WTERMSIG(status))
                                 : ProcessEnd::Exited(WEXITSTATUS(status));
      break;
    }
    if (absl::Now() >= deadline) break;
    absl::SleepFor(absl::Milliseconds(10));
  }
  return end_;
}

std::string ChildProcess::Log() const {
  if (log_path_.empty()) return "";
  std::ifstream in(log_path_, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace pb::test_support
