#include "tests/renderer_service/renderer_test_util.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "renderer/mesh.h"

namespace pb::test {
namespace {

int ConnectLoopback(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(uint16_t(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

bool WriteAll(int fd, absl::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = write(fd, bytes.data(), bytes.size());
    if (n <= 0) return false;
    bytes.remove_prefix(size_t(n));
  }
  return true;
}

// One sample line of the text format: `name{k="v",...} value`; false for comments and
// anything it cannot read.
bool ParseSample(absl::string_view line, std::string* name,
                 std::map<std::string, std::string>* labels, double* value) {
  if (line.empty() || line[0] == '#') return false;
  const size_t end = line.find_first_of("{ ");
  if (end == absl::string_view::npos) return false;
  *name = std::string(line.substr(0, end));
  labels->clear();
  size_t i = end;
  if (line[i] == '{') {
    ++i;
    while (i < line.size() && line[i] != '}') {
      const size_t eq = line.find("=\"", i);
      if (eq == absl::string_view::npos) return false;
      const std::string key(line.substr(i, eq - i));
      std::string text;
      for (i = eq + 2; i < line.size() && line[i] != '"'; ++i) {
        if (line[i] == '\\' && i + 1 < line.size()) ++i;
        text.push_back(line[i]);
      }
      (*labels)[key] = text;
      ++i;  // the closing quote
      if (i < line.size() && line[i] == ',') ++i;
    }
    ++i;  // the closing brace
  }
  const std::vector<absl::string_view> rest =
      absl::StrSplit(line.substr(std::min(i, line.size())), ' ', absl::SkipEmpty());
  return !rest.empty() && absl::SimpleAtod(rest[0], value);
}

}  // namespace

EditConfig TinyConfig(uint64_t seed) {
  EditConfig config;
  config.mesh = "builtin:creature";
  config.seed = seed;
  config.views = 2;
  config.stage_resolutions = {16, 32};
  for (FieldConfig* field :
       {&config.model.localization, &config.model.texture, &config.model.background}) {
    field->width = 16;
    field->fourier_features = 16;
    field->depth = 1;
  }
  config.model.threads = 1;
  return config;
}

std::unique_ptr<EditModel> LocalModel(const EditConfig& config) {
  absl::StatusOr<Mesh> mesh = LoadMesh(config.mesh, config.mesh_limits);
  EXPECT_TRUE(mesh.ok()) << mesh.status();
  if (!mesh.ok()) return nullptr;
  absl::StatusOr<std::unique_ptr<EditModel>> created =
      EditModel::Create(*std::move(mesh), ModelConfigFor(config, config.stage_resolutions));
  EXPECT_TRUE(created.ok()) << created.status();
  return created.ok() ? *std::move(created) : nullptr;
}

RemoteEditSpec SpecFor(const std::string& edit_id, const EditConfig& config) {
  RemoteEditSpec spec;
  spec.edit_id = edit_id;
  spec.config_json = EditConfigToJson(config);
  return spec;
}

std::string CheckHealth(const std::string& target, const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(2)));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) return absl::StatusCodeToString(absl::StatusCode(int(status.error_code())));
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
}

std::string AwaitHealth(const std::string& target, const std::string& service,
                        const std::string& want, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  std::string got = CheckHealth(target, service);
  while (got != want && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
    got = CheckHealth(target, service);
  }
  return got;
}

std::string HttpGet(int port, const std::string& path) {
  const int fd = ConnectLoopback(port);
  if (fd < 0) return "";
  std::string response;
  if (WriteAll(fd, absl::StrCat("GET ", path, " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n"))) {
    char buffer[4096];
    for (ssize_t n; (n = read(fd, buffer, sizeof(buffer))) > 0;) response.append(buffer, size_t(n));
  }
  close(fd);
  // HTTP/1.0 asked, so the server closes after the body: no chunking to undo.
  const size_t body = response.find("\r\n\r\n");
  const bool ok = response.rfind("HTTP/1.1 200", 0) == 0 || response.rfind("HTTP/1.0 200", 0) == 0;
  return ok && body != std::string::npos ? response.substr(body + 4) : "";
}

double MetricValue(const std::string& text, const std::string& name,
                   const std::map<std::string, std::string>& labels) {
  std::string sample_name;
  std::map<std::string, std::string> sample_labels;
  double value = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    if (ParseSample(line, &sample_name, &sample_labels, &value) && sample_name == name &&
        sample_labels == labels) {
      return value;
    }
  }
  return -1;
}

IdleHttp2Peer::IdleHttp2Peer(int port) {
  fd_ = ConnectLoopback(port);
  // The client connection preface, then an empty SETTINGS frame (RFC 9113 3.4, 6.5).
  constexpr char kPreface[] = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";
  constexpr char kEmptySettings[9] = {0, 0, 0, 0x4, 0, 0, 0, 0, 0};
  if (fd_ >= 0 && !(WriteAll(fd_, kPreface) &&
                    WriteAll(fd_, absl::string_view(kEmptySettings, sizeof(kEmptySettings))))) {
    close(fd_);
    fd_ = -1;
  }
}

IdleHttp2Peer::~IdleHttp2Peer() {
  if (fd_ >= 0) close(fd_);
}

RendererProcess::RendererProcess(const std::vector<std::string>& args) {
  std::vector<std::string> strings = {
      PB_BINARY_DIR "/paintbrush", "renderer", "--host", "127.0.0.1", "--port", "0"};
  strings.insert(strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : strings) argv.push_back(s.data());
  argv.push_back(nullptr);
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) return;
  pid_ = fork();
  if (pid_ == 0) {
    // Only async-signal-safe calls between fork and exec.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    dup2(fds[1], STDOUT_FILENO);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(fds[1]);
  stdout_fd_ = fds[0];
}

RendererProcess::~RendererProcess() {
  if (pid_ > 0 && !exited_) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  if (stdout_fd_ >= 0) close(stdout_fd_);
}

bool RendererProcess::AwaitListening(absl::Duration timeout) {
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
  line.pop_back();
  line_ = line;
  if (std::sscanf(line.c_str(), "renderer listening on 127.0.0.1:%d", &port_) != 1) return false;
  std::sscanf(line.c_str(), "renderer listening on 127.0.0.1:%*d metrics 127.0.0.1:%d",
              &metrics_port_);
  return true;
}

void RendererProcess::Signal(int signal) {
  if (pid_ > 0 && !exited_) kill(pid_, signal);
}

int RendererProcess::AwaitExit(absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (pid_ > 0 && !exited_) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      exited_ = true;
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    if (absl::Now() >= deadline) return -1;
    absl::SleepFor(absl::Milliseconds(10));
  }
  return -1;
}

}  // namespace pb::test
