#include "tests/service/service_test_util.h"

#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"

namespace pb::test {
namespace {

void FillPattern(ImageBatch& images) {
  const size_t plane = size_t(images.height) * images.width;
  for (size_t i = 0; i < images.data.size(); ++i) {
    const size_t x = i % images.width, y = i / images.width % images.height;
    const size_t c = i / plane % images.channels, b = i / images.image_size();
    images.data[i] = float((7 * x + 3 * y + 11 * c + 5 * b) % 64) / 64.f;
  }
}

}  // namespace

ScoreRequest MakeRequest(int stage, int batch, int resolution, int lower_resolution,
                         const std::string& prompt, uint64_t seed_base) {
  ScoreRequest request;
  request.stage = stage;
  request.images = ImageBatch(batch, 3, resolution, resolution);
  FillPattern(request.images);
  if (stage > 1) {
    request.lower_images = ImageBatch(batch, 3, lower_resolution, lower_resolution);
    FillPattern(request.lower_images);
  }
  request.prompt = prompt;
  for (int b = 0; b < batch; ++b) {
    request.t.push_back(400 + 13 * b);
    if (stage > 1) request.s.push_back(250 + 9 * b);
    request.noise_seeds.push_back(seed_base + b);
  }
  return request;
}

std::unique_ptr<CascadeStage> MakeMockStage(const std::string& type, int stage, int resolution,
                                            int lower_resolution, int max_batch) {
  StageConfig config;
  config.type = type;
  config.stage = stage;
  config.resolution = resolution;
  config.lower_resolution = lower_resolution;
  config.params["max_batch"] = std::to_string(max_batch);
  absl::StatusOr<std::unique_ptr<CascadeStage>> made = MakeStage(config);
  EXPECT_TRUE(made.ok()) << made.status();
  return made.ok() ? std::move(*made) : nullptr;
}

absl::StatusOr<ImageBatch> InstrumentedStage::Score(const ScoreRequest& request) {
  return inner_->Score(request);
}

std::vector<absl::StatusOr<ImageBatch>> InstrumentedStage::ScoreMany(
    const std::vector<const ScoreRequest*>& requests) {
  ++calls_;
  std::shared_ptr<absl::Notification> gate, entered;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    gate = gate_;
    entered = entered_;
  }
  if (gate != nullptr && !gate->HasBeenNotified()) {
    if (!entered->HasBeenNotified()) entered->Notify();
    gate->WaitForNotification();
  }
  if (delay_ > absl::ZeroDuration()) absl::SleepFor(delay_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const ScoreRequest* r : requests) prompts_.push_back(r->prompt);
  }
  return inner_->ScoreMany(requests);
}

void InstrumentedStage::CloseGate() {
  std::lock_guard<std::mutex> lock(mutex_);
  gate_ = std::make_shared<absl::Notification>();
  entered_ = std::make_shared<absl::Notification>();
}

void InstrumentedStage::Open() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (gate_ != nullptr && !gate_->HasBeenNotified()) gate_->Notify();
}

bool InstrumentedStage::WaitEntered(absl::Duration timeout) {
  std::shared_ptr<absl::Notification> entered;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    entered = entered_;
  }
  return entered != nullptr && entered->WaitForNotificationWithTimeout(timeout);
}

std::vector<std::string> InstrumentedStage::computed_prompts() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return prompts_;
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
    absl::SleepFor(absl::Milliseconds(10));
    got = CheckHealth(target, service);
  }
  return got;
}

double MetricValue(const std::string& text, const std::string& name,
                   const std::vector<std::pair<std::string, std::string>>& labels) {
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    if (!absl::StartsWith(line, name) || line.size() <= name.size()) continue;
    const char next = line[name.size()];
    if (next != '{' && next != ' ') continue;
    bool match = true;
    for (const auto& [key, value] : labels) {
      match = match && absl::StrContains(line, absl::StrCat(key, "=\"", value, "\""));
    }
    double number = 0;
    const size_t space = line.rfind(' ');
    if (match && space != absl::string_view::npos &&
        absl::SimpleAtod(line.substr(space + 1), &number)) {
      return number;
    }
  }
  return -1;
}

std::string HttpGet(int port, const std::string& path) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "";
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(uint16_t(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string response;
  if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0) {
    const std::string request = absl::StrCat("GET ", path, " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n");
    if (write(fd, request.data(), request.size()) == ssize_t(request.size())) {
      char buffer[4096];
      ssize_t n;
      while ((n = read(fd, buffer, sizeof(buffer))) > 0) response.append(buffer, size_t(n));
    }
  }
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  if (response.rfind("HTTP/1.1 200", 0) != 0 && response.rfind("HTTP/1.0 200", 0) != 0) return "";
  return body == std::string::npos ? "" : response.substr(body + 4);
}

CommandResult RunCommand(const std::string& command) {
  CommandResult result;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) result.output.append(buffer, n);
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

ScorerProcess::ScorerProcess(const std::vector<std::string>& args) {
  std::vector<std::string> argv_strings = {PB_BINARY_DIR "/paintbrush",
                                           "scorer",
                                           "--host",
                                           "127.0.0.1",
                                           "--port",
                                           "0",
                                           "--metrics-port",
                                           "0"};
  argv_strings.insert(argv_strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : argv_strings) argv.push_back(s.data());
  argv.push_back(nullptr);
  int fds[2];
  if (pipe(fds) != 0) return;
  pid_ = fork();
  if (pid_ == 0) {
    // Only async-signal-safe calls between fork and exec.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    dup2(fds[1], STDOUT_FILENO);
    close(fds[0]);
    close(fds[1]);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(fds[1]);
  stdout_fd_ = fds[0];
}

ScorerProcess::~ScorerProcess() {
  if (pid_ > 0 && !exited_) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  if (stdout_fd_ >= 0) close(stdout_fd_);
}

bool ScorerProcess::AwaitListening(absl::Duration timeout) {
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
  return std::sscanf(line.c_str(), "scorer listening on 127.0.0.1:%d metrics 127.0.0.1:%d", &port_,
                     &metrics_port_) == 2;
}

void ScorerProcess::Signal(int signal) {
  if (pid_ > 0 && !exited_) kill(pid_, signal);
}

int ScorerProcess::AwaitExit(absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (pid_ > 0 && !exited_) {
    int status = 0;
    const pid_t done = waitpid(pid_, &status, WNOHANG);
    if (done == pid_) {
      exited_ = true;
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    if (absl::Now() >= deadline) return -1;
    absl::SleepFor(absl::Milliseconds(10));
  }
  return -1;
}

}  // namespace pb::test
