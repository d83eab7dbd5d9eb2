// `paintbrush health` (the exec probe of TLS servers) as a real process against in-process
// scorers on loopback: plaintext and mutual TLS, loading and draining, nothing listening, a
// listener that never answers, and flags it must refuse.
#include <arpa/inet.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "scorer/cascade_stage.h"
#include "scorer/scorer_client.h"
#include "scorer/scorer_server.h"
#include "tests/security/certificates_util.h"
#include "tests/security/grpc_log_util.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

using test::Certificates;
using test_support::RunCommand;
using test_support::ScratchDir;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr char kScorer[] = "paintbrush.v1.Scorer";

struct Outcome {
  int status = -1;
  std::string output;  // stdout and stderr
};

// Runs `paintbrush health FLAGS...`. A probe gets 60 s (unless FLAGS set --timeout-ms), so a
// loaded machine cannot fail one that should pass; those meant to fail do so at once
// (UNAVAILABLE, NOT_SERVING, bad flags).
Outcome Health(std::vector<std::string> flags) {
  const auto has = [&flags](const char* flag) {
    return std::find(flags.begin(), flags.end(), flag) != flags.end();
  };
  if (has("--address") && !has("--timeout-ms"))
    flags.insert(flags.end(), {"--timeout-ms", "60000"});
  Outcome outcome;
  outcome.output = RunCommand(
      absl::StrCat(PB_BINARY_DIR "/paintbrush health '", absl::StrJoin(flags, "' '"), "'"),
      &outcome.status);
  return outcome;
}

std::vector<std::string> With(std::vector<std::string> flags,
                              const std::vector<std::string>& more) {
  flags.insert(flags.end(), more.begin(), more.end());
  return flags;
}

std::vector<std::string> ClientFlags(const std::string& cert, const std::string& key) {
  return {"--tls-ca", Certificates().ca, "--tls-client-cert", cert, "--tls-client-key", key};
}

std::unique_ptr<CascadeStage> Gaussian() {
  StageConfig config;
  config.type = "gaussian";
  config.resolution = 16;
  return CreateStage(config).value();
}

// One view for Gaussian().
ScoreRequest Request() {
  ScoreRequest request;
  request.images = ImageBatch(1, 3, 16, 16, 0.5f);
  request.t = {500};
  request.prompt = "a creature with a blue tail";
  request.noise_seeds = {1};
  return request;
}

// Gaussian scores that, once Close()d (after the server's warm-up), block until Open(): a call
// held in flight keeps a drain going, and health NOT_SERVING, for as long as the test needs.
class GatedStage : public CascadeStage {
 public:
  const StageInfo& info() const override { return inner_->info(); }
  absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) override {
    if (closed_.load()) {
      entered_.Notify();
      open_.WaitForNotification();
    }
    return inner_->Score(request);
  }
  void Close() { closed_.store(true); }
  void Open() { open_.Notify(); }
  bool AwaitEntered(absl::Duration timeout) {
    return entered_.WaitForNotificationWithTimeout(timeout);
  }

 private:
  std::unique_ptr<CascadeStage> inner_ = Gaussian();
  std::atomic<bool> closed_{false};
  absl::Notification entered_, open_;
};

// A scorer on loopback; Start() returns its "127.0.0.1:PORT" ("" and a test failure on error).
class Scorer {
 public:
  explicit Scorer(StageLoader loader) : server_(std::move(loader)) {}
  explicit Scorer(std::unique_ptr<CascadeStage> stage) : server_(std::move(stage)) {}
  Scorer() : server_(Gaussian()) {}

  std::string Start(const TlsOptions& tls = {}, absl::Duration drain_notice = {},
                    absl::Duration drain_grace = {}) {
    ScorerServerOptions options;
    options.tls = tls;
    options.drain_notice = drain_notice;
    options.drain_grace = drain_grace;
    const absl::StatusOr<int> port = server_.Start("127.0.0.1:0", options);
    EXPECT_TRUE(port.ok()) << port.status();
    return port.ok() ? absl::StrCat("127.0.0.1:", *port) : "";
  }
  ScorerServer& server() { return server_; }

 private:
  ScorerServer server_;
};

// A loopback TCP socket bound to a free port; listening or not. Closed with the object.
class Socket {
 public:
  explicit Socket(bool listen) : fd_(socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t size = sizeof address;
    const bool ok = fd_ >= 0 && bind(fd_, reinterpret_cast<sockaddr*>(&address), size) == 0 &&
                    getsockname(fd_, reinterpret_cast<sockaddr*>(&address), &size) == 0 &&
                    (!listen || ::listen(fd_, 4) == 0);
    EXPECT_TRUE(ok) << "cannot bind a loopback socket";
    address_ = absl::StrCat("127.0.0.1:", ntohs(address.sin_port));
  }
  ~Socket() {
    if (fd_ >= 0) close(fd_);
  }
  Socket(const Socket&) = delete;
  Socket& operator=(const Socket&) = delete;

  const std::string& address() const { return address_; }

 private:
  int fd_;
  std::string address_;
};

// The status in-process (plaintext), to wait for a state before probing it with the binary.
bool AwaitNotServing(const std::string& address, absl::Duration timeout) {
  auto stub = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  for (const absl::Time deadline = absl::Now() + timeout; absl::Now() < deadline;) {
    grpc::ClientContext context;
    context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(1)));
    grpc::health::v1::HealthCheckResponse response;
    if (stub->Check(&context, {}, &response).ok() &&
        response.status() == grpc::health::v1::HealthCheckResponse::NOT_SERVING)
      return true;
    absl::SleepFor(absl::Milliseconds(5));
  }
  return false;
}

TEST(HealthCommandTest, ServingPlaintextScorerExitsZero) {
  Scorer scorer;
  const std::string address = scorer.Start();
  ASSERT_TRUE(scorer.server().WaitUntilReady().ok());
  for (const std::string service : {"", kScorer}) {
    const Outcome got = Health({"--address", address, "--service", service});
    EXPECT_EQ(got.status, 0) << got.output;
    EXPECT_THAT(got.output,
                HasSubstr(absl::StrCat(address, service.empty() ? "" : " ", service, ": SERVING")));
  }
}

TEST(HealthCommandTest, ScorerStillLoadingExitsOneUntilItServes) {
  absl::Notification loaded;
  Scorer scorer([&]() -> absl::StatusOr<std::unique_ptr<CascadeStage>> {
    loaded.WaitForNotification();
    return Gaussian();
  });
  const std::string address = scorer.Start();
  const Outcome loading = Health({"--address", address, "--service", kScorer});
  EXPECT_EQ(loading.status, 1) << loading.output;
  EXPECT_THAT(loading.output, HasSubstr("NOT_SERVING"));

  loaded.Notify();
  ASSERT_TRUE(scorer.server().WaitUntilReady().ok());
  const Outcome ready = Health({"--address", address, "--service", kScorer});
  EXPECT_EQ(ready.status, 0) << ready.output;
}

TEST(HealthCommandTest, DrainingScorerExitsOne) {
  auto gated = std::make_unique<GatedStage>();
  GatedStage* stage = gated.get();
  Scorer scorer(std::move(gated));
  // No notice: the drain lasts while a call is in flight (up to the grace), i.e. until the
  // gate opens, however long the probe process takes to start.
  const std::string address = scorer.Start({}, absl::ZeroDuration(), absl::Seconds(120));
  ASSERT_TRUE(scorer.server().WaitUntilReady().ok());
  stage->Close();
  absl::StatusOr<ImageBatch> held;
  std::thread call([&] {
    absl::StatusOr<std::unique_ptr<CascadeStage>> client = ConnectScorer(address, {});
    held = client.ok() ? (*client)->Score(Request()) : client.status();
  });
  const bool entered = stage->AwaitEntered(absl::Seconds(60));
  EXPECT_TRUE(entered) << "the call never reached the stage";
  std::thread drain([&] { scorer.server().Shutdown(); });
  EXPECT_TRUE(AwaitNotServing(address, absl::Seconds(60)));
  const Outcome draining = Health({"--address", address});
  EXPECT_EQ(draining.status, 1) << draining.output;
  EXPECT_THAT(draining.output, HasSubstr(absl::StrCat(address, ": NOT_SERVING")));
  stage->Open();
  call.join();
  drain.join();
  EXPECT_TRUE(held.ok()) << held.status();  // the call in flight was served through the drain
}

TEST(HealthCommandTest, UnknownServiceExitsOne) {
  Scorer scorer;
  const std::string address = scorer.Start();
  ASSERT_TRUE(scorer.server().WaitUntilReady().ok());
  const Outcome got = Health({"--address", address, "--service", "no.such.Service"});
  EXPECT_EQ(got.status, 1) << got.output;
  EXPECT_THAT(got.output, AllOf(HasSubstr(address), HasSubstr("NOT_FOUND"),
                                HasSubstr("no health for service \"no.such.Service\"")));
}

TEST(HealthCommandTest, NothingListeningExitsOneNamingTheAddress) {
  const Socket closed(/*listen=*/false);
  const Outcome got = Health({"--address", closed.address()});
  EXPECT_EQ(got.status, 1) << got.output;
  EXPECT_THAT(got.output, AllOf(HasSubstr(closed.address()), HasSubstr("UNAVAILABLE"),
                                HasSubstr("nothing listening")));
}

TEST(HealthCommandTest, SilentListenerExitsOneAfterTheTimeout) {
  const Socket silent(/*listen=*/true);  // accepts connections, never answers
  const Outcome got = Health({"--address", silent.address(), "--timeout-ms", "300"});
  EXPECT_EQ(got.status, 1) << got.output;
  EXPECT_THAT(got.output, AllOf(HasSubstr(silent.address()), HasSubstr("DEADLINE_EXCEEDED"),
                                HasSubstr("no answer within 300ms")));
}

// A scorer that admits only clients with a certificate from the test CA.
class MutualTlsHealthTest : public ::testing::Test {
 protected:
  void SetUp() override {
    address_ = scorer_.Start(Certificates().Server(/*mutual=*/true));
    ASSERT_TRUE(scorer_.server().WaitUntilReady().ok());
  }

  std::vector<std::string> Probe(const std::vector<std::string>& tls) const {
    return With({"--address", address_, "--service", kScorer}, tls);
  }

  // A probe the server refused: exit 1; UNAVAILABLE and "Socket closed" from gRPC (the server
  // dropped the handshake; nothing listening would be "Connection refused"), the probe's `hint`,
  // and the server's `reason` in gRPC's log.
  void ExpectRefused(const std::vector<std::string>& tls, const std::string& hint,
                     const std::string& reason) {
    test::GrpcLog log;
    const Outcome got = Health(Probe(tls));
    EXPECT_EQ(got.status, 1) << got.output;
    EXPECT_THAT(got.output,
                AllOf(HasSubstr(absl::StrCat(address_, " ", kScorer, ": UNAVAILABLE")),
                      HasSubstr(absl::StrCat(address_, ": Socket closed")), HasSubstr(hint)));
    EXPECT_TRUE(log.AwaitLine(reason, absl::Seconds(30)))
        << "gRPC logged no \"" << reason << "\":\n"
        << log.Text();
  }

  Scorer scorer_;
  std::string address_;
};

TEST_F(MutualTlsHealthTest, ProbeWithTheRightCertificatesExitsZero) {
  const test::TestCertificates& c = Certificates();
  const Outcome right = Health(Probe(ClientFlags(c.client_cert, c.client_key)));
  EXPECT_EQ(right.status, 0) << right.output;
  EXPECT_THAT(right.output, HasSubstr(absl::StrCat(address_, " ", kScorer, ": SERVING")));
  const Outcome named = Health(
      Probe(With(ClientFlags(c.client_cert, c.client_key), {"--tls-server-name", "localhost"})));
  EXPECT_EQ(named.status, 0) << named.output;
}

TEST_F(MutualTlsHealthTest, ProbeWithoutTlsOrClientCertificateExitsOne) {
  ExpectRefused({}, "pass --tls-ca", "wrong version number");
  ExpectRefused({"--tls-ca", Certificates().ca}, "TLS handshake failed",
                "peer did not return a certificate");
}

TEST_F(MutualTlsHealthTest, ProbeWithAStrangersCertificateOrAnotherNameExitsOne) {
  const test::TestCertificates& c = Certificates();
  ExpectRefused(ClientFlags(c.other_client_cert, c.other_client_key), "TLS handshake failed",
                "certificate verify failed");
  // The probe itself refuses a server certificate without the name it asked for.
  const Outcome wrong_name = Health(
      Probe(With(ClientFlags(c.client_cert, c.client_key), {"--tls-server-name", "elsewhere"})));
  EXPECT_EQ(wrong_name.status, 1) << wrong_name.output;
  EXPECT_THAT(wrong_name.output,
              AllOf(HasSubstr(absl::StrCat(address_, " ", kScorer, ": UNAVAILABLE")),
                    HasSubstr("Peer name elsewhere is not in peer certificate")));
}

// What k8s/components/tls does: the pod's own certificate, made for its Service's name with
// server and client usages, is both the server's and its probe's, dialled on 127.0.0.1.
TEST(HealthCommandTest, PodCertificateWithBothUsagesProbesItsOwnServer) {
  const test::TestCertificates& c = Certificates();
  ScratchDir dir;
  const std::string name = "paintbrush-stage1.ns.svc.cluster.local";
  const std::string ext = dir.Write(
      "pod.ext", absl::StrCat("basicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth,clientAuth\n"
                              "subjectAltName=DNS:",
                              name, "\n"));
  int status = -1;
  const std::string made = RunCommand(
      absl::StrCat("(openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -subj "
                   "/CN=scorer -keyout ",
                   dir / "pod.key", " -out ", dir / "pod.csr", " && openssl x509 -req -in ",
                   dir / "pod.csr", " -CA ", c.ca, " -CAkey ", c.ca_key,
                   " -set_serial 9 -days 2 -extfile ", ext, " -out ", dir / "pod.pem", ")"),
      &status);
  ASSERT_EQ(status, 0) << made;
  TlsOptions pod;
  pod.cert_file = dir / "pod.pem";
  pod.key_file = dir / "pod.key";
  pod.ca_file = c.ca;
  pod.require_client_cert = true;
  Scorer scorer;
  const std::string address = scorer.Start(pod);
  ASSERT_TRUE(scorer.server().WaitUntilReady().ok());

  const std::vector<std::string> probe =
      With({"--address", address, "--service", kScorer, "--tls-server-name", name},
           ClientFlags(pod.cert_file, pod.key_file));
  const Outcome got = Health(probe);
  EXPECT_EQ(got.status, 0) << got.output;
  // Without the name the probe checks the certificate for 127.0.0.1, which it does not carry.
  const Outcome unnamed = Health(
      With({"--address", address, "--service", kScorer}, ClientFlags(pod.cert_file, pod.key_file)));
  EXPECT_EQ(unnamed.status, 1) << unnamed.output;
  EXPECT_THAT(unnamed.output, HasSubstr("Peer name 127.0.0.1 is not in peer certificate"));
}

TEST(HealthCommandTest, HelpListsTheFlags) {
  const Outcome got = Health({"--help"});
  EXPECT_EQ(got.status, 0) << got.output;
  for (const char* flag : {"--address", "--service", "--timeout-ms", "--tls-ca",
                           "--tls-client-cert", "--tls-client-key", "--tls-server-name"})
    EXPECT_THAT(got.output, HasSubstr(flag));
}

// A command line `paintbrush health` must refuse with exit 2 before calling anything, and a
// text its message must hold; {ca}, {client_cert}, {client_key} and {garbage} stand for files.
struct BadFlags {
  std::vector<std::string> flags;
  std::string expected;
};

// Test names show the flags, not the object's bytes.
void PrintTo(const BadFlags& flags, std::ostream* os) {
  for (const std::string& a : flags.flags) *os << a << ' ';
}

class HealthBadFlagsTest : public ::testing::TestWithParam<BadFlags> {};

TEST_P(HealthBadFlagsTest, ExitsTwoNamingTheFlag) {
  ScratchDir dir;
  const std::string garbage = dir.Write("garbage.pem", "not a certificate\n");
  const auto expand = [&](std::string word) {
    const test::TestCertificates& c = Certificates();
    for (const auto& [key, value] : {std::pair<std::string, std::string>{"{ca}", c.ca},
                                     {"{client_cert}", c.client_cert},
                                     {"{client_key}", c.client_key},
                                     {"{garbage}", garbage}})
      if (const size_t at = word.find(key); at != std::string::npos)
        word.replace(at, key.size(), value);
    return word;
  };
  std::vector<std::string> flags;
  for (const std::string& flag : GetParam().flags) flags.push_back(expand(flag));
  const Outcome got = Health(flags);
  EXPECT_EQ(got.status, 2) << got.output;
  EXPECT_THAT(got.output, HasSubstr(expand(GetParam().expected)));
}

INSTANTIATE_TEST_SUITE_P(
    Refused, HealthBadFlagsTest,
    ::testing::Values(BadFlags{{"--service", kScorer}, "--address is required"},
                      BadFlags{{"--address", "127.0.0.1:1", "--timeout-ms", "0"},
                               "--timeout-ms: expected [1,"},
                      BadFlags{{"--address", "127.0.0.1:1", "--timeout-ms", "soon"},
                               "--timeout-ms: expected an integer"},
                      BadFlags{{"--address", "127.0.0.1:1", "--port", "1"}, "unknown flag --port"},
                      BadFlags{{"--address", "127.0.0.1:1", "--tls-server-name", "localhost"},
                               "--tls-server-name needs --tls-ca"},
                      BadFlags{{"--address", "127.0.0.1:1", "--tls-ca", "{garbage}"},
                               "--tls-ca: {garbage}: not a PEM file"},
                      BadFlags{{"--address", "127.0.0.1:1", "--tls-ca", "{ca}", "--tls-client-cert",
                                "{client_cert}"},
                               "go together"},
                      BadFlags{{"--address", "ipv4:127.0.0.1:1,127.0.0.1:2", "--tls-ca", "{ca}"},
                               "server_name"}));

}  // namespace
}  // namespace pb
