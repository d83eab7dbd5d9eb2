#include "tests/cli/cli_test_util.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace pb::cli_test {
namespace {

namespace fs = std::filesystem;

// Small enough for a 6-step edit to take a fraction of a second beyond start-up.
constexpr char kTinyConfig[] = R"({
  "guidance": {"stage_resolutions": [16, 32]},
  "fields": {
    "localization": {"width": 16, "fourier_features": 16},
    "texture": {"width": 16, "fourier_features": 16},
    "background": {"width": 16, "fourier_features": 16}
  },
  "snapshots": 2
}
)";

std::string ReadAll(std::FILE* f) {
  std::string text;
  if (f == nullptr) return text;
  std::rewind(f);
  char buffer[4096];
  size_t n = 0;
  while ((n = std::fread(buffer, 1, sizeof buffer, f)) > 0) text.append(buffer, n);
  return text;
}

// Runs of SharedTinyEdit and the config file they read, removed when the process exits.
struct SharedRuns {
  ScratchDir dir;
  std::string config_path;
  std::map<uint64_t, std::string> outs;
};

SharedRuns* shared_runs = nullptr;

void DeleteSharedRuns() {
  delete shared_runs;
  shared_runs = nullptr;
}

SharedRuns& Shared() {
  if (shared_runs == nullptr) {
    shared_runs = new SharedRuns;
    shared_runs->config_path = shared_runs->dir.Write("tiny.json", kTinyConfig);
    std::atexit(DeleteSharedRuns);
  }
  return *shared_runs;
}

}  // namespace

Subprocess::Subprocess(const std::vector<std::string>& argv) {
  out_ = std::tmpfile();
  err_ = std::tmpfile();
  // Only the child's stdout and stderr refer to them, not its siblings' descriptors.
  for (std::FILE* f : {out_, err_})
    if (f != nullptr) fcntl(fileno(f), F_SETFD, FD_CLOEXEC);
  // Everything the child needs is built before fork(): it only calls async-signal-safe functions.
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  std::fflush(nullptr);
  pid_ = fork();
  if (pid_ == 0) {
    const int null_fd = open("/dev/null", O_RDONLY);
    if (null_fd >= 0) dup2(null_fd, STDIN_FILENO);
    if (out_ != nullptr) dup2(fileno(out_), STDOUT_FILENO);
    if (err_ != nullptr) dup2(fileno(err_), STDERR_FILENO);
    execvp(args[0], args.data());
    const char message[] = "cannot run ";
    (void)!write(STDERR_FILENO, message, sizeof message - 1);
    (void)!write(STDERR_FILENO, args[0], std::strlen(args[0]));
    (void)!write(STDERR_FILENO, "\n", 1);
    _exit(127);
  }
  if (pid_ < 0) {
    reaped_ = true;
    status_ = 127 << 8;  // reads as exit code 127, as for a command that cannot be run
  }
}

Subprocess::~Subprocess() {
  if (running()) {
    Kill();
    Wait();
  }
  if (out_ != nullptr) std::fclose(out_);
  if (err_ != nullptr) std::fclose(err_);
}

bool Subprocess::running() {
  if (reaped_) return false;
  const pid_t r = waitpid(pid_, &status_, WNOHANG);
  if (r == pid_) reaped_ = true;
  return !reaped_;
}

void Subprocess::Pause() {
  if (!reaped_) kill(pid_, SIGSTOP);
}

void Subprocess::Continue() {
  if (!reaped_) kill(pid_, SIGCONT);
}

void Subprocess::Kill() {
  if (!reaped_) kill(pid_, SIGKILL);
}

CommandResult Subprocess::Wait() {
  while (!reaped_) {
    const pid_t r = waitpid(pid_, &status_, 0);
    if (r == pid_ || (r < 0 && errno != EINTR)) reaped_ = true;
  }
  CommandResult result;
  if (WIFEXITED(status_)) result.exit_code = WEXITSTATUS(status_);
  if (WIFSIGNALED(status_)) result.signal = WTERMSIG(status_);
  result.out = ReadAll(out_);
  result.err = ReadAll(err_);
  return result;
}

CommandResult RunCommand(const std::vector<std::string>& argv) { return Subprocess(argv).Wait(); }

std::vector<CommandResult> RunCommands(const std::vector<std::vector<std::string>>& commands) {
  std::vector<std::unique_ptr<Subprocess>> children;
  for (const auto& argv : commands) children.push_back(std::make_unique<Subprocess>(argv));
  std::vector<CommandResult> results;
  for (auto& child : children) results.push_back(child->Wait());
  return results;
}

std::string PaintbrushPath() { return PB_BINARY_DIR "/paintbrush"; }

std::vector<std::string> Paintbrush(const std::vector<std::string>& args) {
  std::vector<std::string> argv{PaintbrushPath()};
  argv.insert(argv.end(), args.begin(), args.end());
  return argv;
}

CommandResult RunPaintbrush(const std::vector<std::string>& args) {
  return RunCommand(Paintbrush(args));
}

std::vector<std::string> ListFiles(const std::string& dir) {
  std::vector<std::string> files;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return files;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::end(it);
       it.increment(ec))
    if (it->is_regular_file()) files.push_back(fs::relative(it->path(), dir).string());
  std::sort(files.begin(), files.end());
  return files;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  return bytes.str();
}

const std::vector<std::string>& EditOutputFiles() {
  static const auto* files = new std::vector<std::string>{
      "localization.exr", "localization.png", "texture.png", "background.png",
      "result.glb",       "progress.png",     "edit.json"};
  return *files;
}

std::vector<std::string> TinyEditArgs(const std::string& out, uint64_t seed,
                                      const std::vector<std::string>& extra) {
  std::vector<std::string> args = absl::StrSplit(
      "edit --preset fast --steps 6 --checkpoint-every 3 --views 2 --export-res 64 --quiet", ' ');
  args.insert(args.end(),
              {"--config", Shared().config_path, "--seed", absl::StrCat(seed), "--out", out});
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}

std::string SharedTinyEdit(uint64_t seed) {
  SharedRuns& shared = Shared();
  if (const auto it = shared.outs.find(seed); it != shared.outs.end()) return it->second;
  const std::string out = shared.dir / absl::StrCat("seed-", seed);
  const CommandResult r = RunPaintbrush(TinyEditArgs(out, seed));
  const bool ok = r.exit_code == 0;
  if (!ok)
    ADD_FAILURE() << "tiny edit with seed " << seed << " failed (" << r.exit_code << "):\n"
                  << r.err;
  return shared.outs[seed] = ok ? out : "";
}

}  // namespace pb::cli_test
