#include "tests/distributed/cluster_util.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace pb::test {
namespace {

namespace fs = std::filesystem;
namespace v1 = paintbrush::v1;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

ServiceProcess::ServiceProcess(const std::vector<std::string>& args, const std::string& log_path,
                               const std::vector<std::string>& prefix)
    : log_path_(log_path) {
  std::vector<std::string> words = prefix;
  words.push_back(PB_BINARY_DIR "/paintbrush");
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : words) argv.push_back(s.data());
  argv.push_back(nullptr);
  int fds[2];
  if (pipe(fds) != 0) return;
  const int log = open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  pid_ = fork();
  if (pid_ == 0) {
    // Only async-signal-safe calls between fork and exec.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    dup2(fds[1], STDOUT_FILENO);
    if (log >= 0) dup2(log, STDERR_FILENO);
    close(fds[0]);
    close(fds[1]);
    execvp(argv[0], argv.data());
    _exit(127);
  }
  if (log >= 0) close(log);
  close(fds[1]);
  stdout_fd_ = fds[0];
}

ServiceProcess::~ServiceProcess() {
  if (pid_ > 0 && !exited_) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  if (stdout_fd_ >= 0) close(stdout_fd_);
}

bool ServiceProcess::AwaitListening(absl::Duration timeout) {
  if (pid_ <= 0) return false;
  const absl::Time deadline = absl::Now() + timeout;
  std::string line;
  while (line.empty() || line.back() != '\n') {
    const int64_t left_ms = absl::ToInt64Milliseconds(deadline - absl::Now());
    pollfd fd{stdout_fd_, POLLIN, 0};
    if (left_ms <= 0 || poll(&fd, 1, int(left_ms)) <= 0) return false;
    char c;
    if (read(stdout_fd_, &c, 1) != 1) return false;
    line.push_back(c);
  }
  const size_t at = line.find(" listening on ");
  if (at == std::string::npos) return false;
  std::istringstream words(line.substr(at + 14));
  std::string metrics_word, metrics;
  words >> address_ >> metrics_word >> metrics;
  if (const size_t colon = metrics.rfind(':'); colon != std::string::npos)
    metrics_port_ = std::atoi(metrics.c_str() + colon + 1);
  return !address_.empty();
}

void ServiceProcess::Signal(int signal) {
  if (pid_ > 0 && !exited_) kill(pid_, signal);
}

int ServiceProcess::AwaitExit(absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (pid_ > 0 && !exited_) {
    int status = 0;
    const pid_t r = waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      exited_ = true;
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    if (absl::Now() > deadline) return -1;
    absl::SleepFor(absl::Milliseconds(10));
  }
  return -1;
}

std::string ServiceProcess::Log() const { return Slurp(log_path_); }

std::string TinyEditConfig(int steps, int checkpoint_every) {
  return absl::StrCat(R"({"steps": )", steps, R"(, "views": 2, "checkpoint_every": )", checkpoint_every,
                      R"(, "snapshots": 2, "export": {"resolution": 64}, "mesh": "builtin:creature?seed=4",
      "guidance": {"stage_resolutions": [16, 32]},
      "fields": {"localization": {"width": 16, "fourier_features": 16},
                 "texture": {"width": 16, "fourier_features": 16},
                 "background": {"width": 16, "fourier_features": 16}}})");
}

Cluster::Cluster(const std::string& dir, const Options& options) : dir_(dir), options_(options) {
  for (int r = 0; r < options.replicas_per_stage; ++r) {
    stage1_.push_back(std::make_unique<ServiceProcess>(
        std::vector<std::string>{"scorer", "--host", "127.0.0.1", "--stage", "1", "--resolution", "16"},
        absl::StrCat(dir, "/stage1-", r, ".log")));
    stage2_.push_back(std::make_unique<ServiceProcess>(
        std::vector<std::string>{"scorer", "--host", "127.0.0.1", "--stage", "2", "--resolution", "32",
                                 "--lower-resolution", "16"},
        absl::StrCat(dir, "/stage2-", r, ".log")));
  }
  for (int r = 0; r < options.renderers; ++r)
    renderers_.push_back(std::make_unique<ServiceProcess>(
        std::vector<std::string>{"renderer", "--host", "127.0.0.1", "--grace-seconds", "1"},
        absl::StrCat(dir, "/renderer-", r, ".log")));
  for (auto* group : {&stage1_, &stage2_, &renderers_})
    for (auto& p : *group)
      if (!p->AwaitListening(absl::Seconds(60))) {
        ADD_FAILURE() << "a service did not start:\n" << p->Log();
        return;
      }
  ok_ = true;
}

std::string Cluster::Addresses(const std::vector<std::unique_ptr<ServiceProcess>>& ps) const {
  std::vector<std::string> a;
  for (const auto& p : ps) a.push_back(p->address());
  return absl::StrJoin(a, ",");
}

bool Cluster::StartCoordinator() {
  std::vector<std::string> s1;
  for (const auto& p : stage1_) s1.push_back(p->address());
  s1.insert(s1.end(), extra_stage1_.begin(), extra_stage1_.end());
  std::vector<std::string> args{"coordinator", "--host", "127.0.0.1", "--data", data_dir(),
                                "--renderers", Addresses(renderers_), "--stage1", absl::StrJoin(s1, ","),
                                "--stage2", Addresses(stage2_), "--grace-seconds", "1"};
  args.insert(args.end(), options_.coordinator_flags.begin(), options_.coordinator_flags.end());
  coordinator_.reset();  // SIGKILL of the previous one, if any
  coordinator_ = std::make_unique<ServiceProcess>(args, absl::StrCat(dir_, "/coordinator-", coordinator_starts_++,
                                                                     ".log"));
  if (!coordinator_->AwaitListening(absl::Seconds(60))) {
    ADD_FAILURE() << "the coordinator did not start:\n" << coordinator_->Log();
    return false;
  }
  grpc::ChannelArguments channel_args;
  channel_args.SetMaxReceiveMessageSize(256 << 20);
  stub_ = v1::EditService::NewStub(
      grpc::CreateCustomChannel(coordinator_->address(), grpc::InsecureChannelCredentials(), channel_args));
  return true;
}

v1::EditService::Stub& Cluster::client() { return *stub_; }

v1::EditStatus GetStatus(v1::EditService::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::GetRequest request;
  request.set_edit_id(id);
  v1::GetResponse response;
  if (!stub.Get(&context, request, &response).ok()) return v1::EditStatus();
  return response.status();
}

bool IsTerminal(const v1::EditStatus& s) {
  return s.state() == v1::SUCCEEDED || s.state() == v1::FAILED || s.state() == v1::CANCELLED;
}

std::map<std::string, std::string> ResultFiles(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const char* name :
       {"localization.exr", "localization.png", "texture.png", "background.png", "result.glb", "progress.png"}) {
    if (fs::exists(fs::path(dir) / name)) files[name] = Slurp(fs::path(dir) / name);
  }
  if (fs::exists(fs::path(dir) / "edit.json")) {
    nlohmann::json edit = nlohmann::json::parse(Slurp(fs::path(dir) / "edit.json"), nullptr, false);
    if (edit.is_object()) edit.erase("timings_seconds");
    files["edit.json"] = edit.dump(2);
  }
  return files;
}

}  // namespace pb::test
