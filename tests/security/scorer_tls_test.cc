// The scorer link over TLS and mutual TLS: an in-process ScorerServer on loopback and
// ConnectScorer clients with right, wrong and missing credentials.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "scorer/scorer_client.h"
#include "scorer/scorer_server.h"
#include "tests/security/certificates_util.h"
#include "tests/security/grpc_log_util.h"

namespace pb {
namespace {

using test::Certificates;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr int kResolution = 16;

StageConfig Gaussian() {
  StageConfig config;
  config.type = "gaussian";
  config.resolution = kResolution;
  return config;
}

ScoreRequest Request() {
  ScoreRequest request;
  request.images = ImageBatch(2, 3, kResolution, kResolution, 0.25f);
  for (size_t i = 0; i < request.images.data.size(); ++i)
    request.images.data[i] = float(i % 17) / 16;
  request.t = {300, 700};
  request.prompt = "a creature with a blue tail";
  request.noise_seeds = {11, 12};
  return request;
}

class ScorerTlsTest : public ::testing::Test {
 protected:
  // Starts a gaussian stage-1 scorer on loopback with `tls` and waits until it serves.
  void Start(const TlsOptions& tls) {
    server_ = std::make_unique<ScorerServer>(CreateStage(Gaussian()).value());
    ScorerServerOptions options;
    options.tls = tls;
    options.drain_grace = absl::ZeroDuration();
    absl::StatusOr<int> port = server_->Start("127.0.0.1:0", options);
    ASSERT_TRUE(port.ok()) << port.status();
    ASSERT_TRUE(server_->WaitUntilReady().ok());
    target_ = absl::StrCat("127.0.0.1:", *port);
  }

  // A refused handshake looks like an unreachable scorer, waited for until connect_timeout:
  // short where a refusal is expected, ample (a loaded machine) where a connection is.
  absl::StatusOr<std::unique_ptr<CascadeStage>> Connect(
      const TlsOptions& tls, absl::Duration connect_timeout = absl::Seconds(30)) {
    ClientOptions options;
    options.tls = tls;
    options.connect_timeout = connect_timeout;
    return ConnectScorer(target_, options);
  }

  // A refused connection: the client waited for one that never came (its message says where
  // to look), gRPC logged the reason on the side that gave up the handshake, and a client with
  // `admitted` credentials still gets in, so it was `refused` that failed, not the address.
  void ExpectRefused(const TlsOptions& refused, const std::string& hint, const std::string& reason,
                     const TlsOptions& admitted) {
    test::GrpcLog log;
    absl::StatusOr<std::unique_ptr<CascadeStage>> remote = Connect(refused, absl::Seconds(1));
    EXPECT_TRUE(absl::IsDeadlineExceeded(remote.status())) << remote.status();
    EXPECT_THAT(remote.status().message(),
                AllOf(HasSubstr(absl::StrCat("scorer ", target_, ": no ready scorer within 1s")),
                      HasSubstr(hint)));
    EXPECT_TRUE(log.AwaitLine(reason, absl::Seconds(30)))
        << "gRPC logged no \"" << reason << "\":\n"
        << log.Text();
    absl::StatusOr<std::unique_ptr<CascadeStage>> control = Connect(admitted);
    EXPECT_TRUE(control.ok()) << control.status();
  }

  std::unique_ptr<ScorerServer> server_;
  std::string target_;
};

TEST_F(ScorerTlsTest, MutualTlsScoresExactlyAsInProcess) {
  Start(Certificates().Server(/*mutual=*/true));
  absl::StatusOr<std::unique_ptr<CascadeStage>> remote =
      Connect(Certificates().Client(/*with_cert=*/true));
  ASSERT_TRUE(remote.ok()) << remote.status();
  EXPECT_EQ((*remote)->info().resolution, kResolution);

  absl::StatusOr<ImageBatch> over_tls = (*remote)->Score(Request());
  absl::StatusOr<ImageBatch> local = CreateStage(Gaussian()).value()->Score(Request());
  ASSERT_TRUE(over_tls.ok() && local.ok()) << over_tls.status() << " " << local.status();
  EXPECT_TRUE(over_tls->SameShape(*local));
  EXPECT_EQ(over_tls->data, local->data);
}

TEST_F(ScorerTlsTest, ServerOnlyTlsTakesClientsWithoutCertificates) {
  Start(Certificates().Server(/*mutual=*/false));
  absl::StatusOr<std::unique_ptr<CascadeStage>> remote =
      Connect(Certificates().Client(/*with_cert=*/false));
  ASSERT_TRUE(remote.ok()) << remote.status();
  EXPECT_TRUE((*remote)->Score(Request()).ok());
}

// In the refusals below, the OpenSSL reason gRPC logs is what tells them from a wrong address.
TEST_F(ScorerTlsTest, PlaintextClientCannotTalkToTlsServer) {
  Start(Certificates().Server(/*mutual=*/false));
  ExpectRefused(TlsOptions{}, "or it serves TLS to this plaintext client", "wrong version number",
                Certificates().Client(/*with_cert=*/false));
}

TEST_F(ScorerTlsTest, TlsClientCannotTalkToPlaintextServer) {
  Start(TlsOptions{});
  ExpectRefused(Certificates().Client(/*with_cert=*/false), "or the TLS handshake failed",
                "wrong version number", TlsOptions{});
}

TEST_F(ScorerTlsTest, ClientTrustingAnotherCaRefusesTheServer) {
  Start(Certificates().Server(/*mutual=*/false));
  TlsOptions wrong_trust = Certificates().Client(/*with_cert=*/false);
  wrong_trust.ca_file = Certificates().other_ca;
  ExpectRefused(wrong_trust, "or the TLS handshake failed", "certificate verify failed",
                Certificates().Client(/*with_cert=*/false));
}

TEST_F(ScorerTlsTest, MutualTlsRefusesClientWithoutCertificate) {
  Start(Certificates().Server(/*mutual=*/true));
  ExpectRefused(Certificates().Client(/*with_cert=*/false), "or the TLS handshake failed",
                "peer did not return a certificate", Certificates().Client(/*with_cert=*/true));
}

TEST_F(ScorerTlsTest, MutualTlsRefusesCertificateFromAnotherCa) {
  Start(Certificates().Server(/*mutual=*/true));
  TlsOptions stranger = Certificates().Client(/*with_cert=*/true);
  stranger.cert_file = Certificates().other_client_cert;
  stranger.key_file = Certificates().other_client_key;
  ExpectRefused(stranger, "or the TLS handshake failed", "certificate verify failed",
                Certificates().Client(/*with_cert=*/true));
}

TEST_F(ScorerTlsTest, AddressListNeedsTheServersName) {
  Start(Certificates().Server(/*mutual=*/true));
  const std::string list = absl::StrCat("ipv4:", target_, ",", target_);
  ClientOptions options;
  options.tls = Certificates().Client(/*with_cert=*/true);
  options.connect_timeout = absl::Seconds(30);
  absl::StatusOr<std::unique_ptr<CascadeStage>> unnamed = ConnectScorer(list, options);
  EXPECT_TRUE(absl::IsInvalidArgument(unnamed.status())) << unnamed.status();
  EXPECT_THAT(unnamed.status().message(), HasSubstr("server_name"));

  options.tls.server_name = "localhost";  // a DNS name in the server certificate
  absl::StatusOr<std::unique_ptr<CascadeStage>> named = ConnectScorer(list, options);
  ASSERT_TRUE(named.ok()) << named.status();
  EXPECT_TRUE((*named)->Score(Request()).ok());
}

TEST_F(ScorerTlsTest, StartRefusesKeyOfAnotherCertificate) {
  ScorerServer server(CreateStage(Gaussian()).value());
  ScorerServerOptions options;
  options.tls = Certificates().Server(/*mutual=*/false);
  options.tls.key_file = Certificates().client_key;
  const absl::StatusOr<int> port = server.Start("127.0.0.1:0", options);
  EXPECT_TRUE(absl::IsUnavailable(port.status())) << port.status();
  EXPECT_THAT(port.status().message(), HasSubstr("does not match the certificate"));
}

TEST_F(ScorerTlsTest, StartRefusesUnreadableCertificate) {
  ScorerServer server(CreateStage(Gaussian()).value());
  ScorerServerOptions options;
  options.tls = Certificates().Server(/*mutual=*/false);
  options.tls.key_file = Certificates().dir + "/absent.key";
  const absl::StatusOr<int> port = server.Start("127.0.0.1:0", options);
  EXPECT_FALSE(port.ok());
  EXPECT_THAT(port.status().message(), HasSubstr(options.tls.key_file));
}

}  // namespace
}  // namespace pb
