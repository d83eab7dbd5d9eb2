// PEM and token files as the processes read them at start, and the credential options that
// make sense together.
#include "common/grpc_security.h"

#include <gmock/gmock.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>
#include <gtest/gtest.h>

#include <string>

#include "absl/strings/str_replace.h"
#include "common/atomic_file.h"
#include "tests/security/certificates_util.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

using test::Certificates;
using test_support::ScratchDir;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

std::string Contents(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFile(path);
  EXPECT_TRUE(text.ok()) << text.status();
  return text.value_or("");
}

TEST(ReadPemFileTest, AcceptsCertificatesAndKeysOpensslWrites) {
  const test::TestCertificates& c = Certificates();
  for (const std::string& cert : {c.ca, c.server_cert, c.client_cert, c.other_ca}) {
    absl::StatusOr<std::string> pem = ReadPemFile(cert, PemContent::kCertificates);
    ASSERT_TRUE(pem.ok()) << pem.status();
    EXPECT_EQ(*pem, Contents(cert));
  }
  for (const std::string& key : {c.server_key, c.client_key}) {
    EXPECT_TRUE(ReadPemFile(key, PemContent::kPrivateKey).ok()) << key;
  }
}

TEST(ReadPemFileTest, AcceptsAChainWithTextBetweenBlocks) {
  ScratchDir dir;
  const test::TestCertificates& c = Certificates();
  const std::string chain =
      dir.Write("chain.pem", "subject=/CN=localhost\n" + Contents(c.server_cert) + "\nissuer\n" +
                                 Contents(c.ca));
  EXPECT_TRUE(ReadPemFile(chain, PemContent::kCertificates).ok());
}

TEST(ReadPemFileTest, MissingFileNamesIt) {
  ScratchDir dir;
  const absl::StatusOr<std::string> pem =
      ReadPemFile(dir / "absent.pem", PemContent::kCertificates);
  EXPECT_TRUE(absl::IsNotFound(pem.status())) << pem.status();
  EXPECT_THAT(pem.status().message(), HasSubstr(dir / "absent.pem"));
}

TEST(ReadPemFileTest, GarbageIsNotPem) {
  ScratchDir dir;
  const std::string path = dir.Write("garbage.pem", "this is not a certificate\n");
  for (PemContent content : {PemContent::kCertificates, PemContent::kPrivateKey}) {
    const absl::StatusOr<std::string> pem = ReadPemFile(path, content);
    EXPECT_TRUE(absl::IsInvalidArgument(pem.status()));
    EXPECT_THAT(pem.status().message(), AllOf(HasSubstr(path), HasSubstr("not a PEM file")));
  }
}

TEST(ReadPemFileTest, KeyAndCertificateSwappedAreNamed) {
  const test::TestCertificates& c = Certificates();
  const absl::StatusOr<std::string> as_cert = ReadPemFile(c.server_key, PemContent::kCertificates);
  EXPECT_THAT(
      as_cert.status().message(),
      AllOf(HasSubstr(c.server_key), HasSubstr("no CERTIFICATE block (found PRIVATE KEY)")));
  const absl::StatusOr<std::string> as_key = ReadPemFile(c.server_cert, PemContent::kPrivateKey);
  EXPECT_THAT(as_key.status().message(),
              AllOf(HasSubstr(c.server_cert),
                    HasSubstr("expected one PRIVATE KEY block, found CERTIFICATE")));
}

TEST(ReadPemFileTest, TruncatedAndCorruptedBlocksAreRefused) {
  ScratchDir dir;
  const std::string pem = Contents(Certificates().server_cert);
  const std::string truncated = dir.Write("truncated.pem", pem.substr(0, pem.find("-----END")));
  EXPECT_THAT(ReadPemFile(truncated, PemContent::kCertificates).status().message(),
              HasSubstr("the BEGIN CERTIFICATE of line 1 has no END line"));

  const std::string mismatched = dir.Write(
      "mismatched.pem", absl::StrReplaceAll(pem, {{"END CERTIFICATE", "END PRIVATE KEY"}}));
  EXPECT_THAT(ReadPemFile(mismatched, PemContent::kCertificates).status().message(),
              HasSubstr("does not close the BEGIN CERTIFICATE of line 1"));

  // A '*' in the middle of the base64 body.
  std::string corrupted = pem;
  corrupted[pem.find('\n') + 10] = '*';
  EXPECT_THAT(ReadPemFile(dir.Write("corrupted.pem", corrupted), PemContent::kCertificates)
                  .status()
                  .message(),
              HasSubstr("is not base64 of DER data"));
}

TEST(ReadPemFileTest, EncryptedKeyIsRefusedWithAHint) {
  ScratchDir dir;
  int status = -1;
  const std::string output =
      test_support::RunCommand("openssl pkey -in " + Certificates().client_key +
                                   " -aes256 -passout pass:secret -out " + (dir / "encrypted.key"),
                               &status);
  ASSERT_EQ(status, 0) << output;
  const absl::StatusOr<std::string> key =
      ReadPemFile(dir / "encrypted.key", PemContent::kPrivateKey);
  EXPECT_THAT(key.status().message(), AllOf(HasSubstr("is encrypted"), HasSubstr("openssl pkey")));
}

TEST(ReadTokenFileTest, SkipsCommentsAndBlankLinesAndTrims) {
  ScratchDir dir;
  const std::string path = dir.Write("tokens",
                                     "# tokens of the paintbrush coordinator\n"
                                     "\n"
                                     "  0123456789abcdef0123456789abcdef  \n"
                                     "# rotated in next week:\n"
                                     "QUJDREVGR0hJSktMTU5PUA==\r\n");
  const absl::StatusOr<std::vector<std::string>> tokens = ReadTokenFile(path);
  ASSERT_TRUE(tokens.ok()) << tokens.status();
  EXPECT_THAT(*tokens, ::testing::ElementsAre("0123456789abcdef0123456789abcdef",
                                              "QUJDREVGR0hJSktMTU5PUA=="));
}

TEST(ReadTokenFileTest, ErrorsNameTheLineButNeverEchoTheToken) {
  ScratchDir dir;
  const std::string bad_char =
      dir.Write("bad", "# ok\n0123456789abcdef0123456789abcdef\nsecret token with spaces\n");
  const absl::Status status = ReadTokenFile(bad_char).status();
  EXPECT_THAT(status.message(),
              AllOf(HasSubstr(bad_char + ":3: not a token"), Not(HasSubstr("secret"))));

  const std::string short_token = dir.Write("short", "abc123\n");
  EXPECT_THAT(ReadTokenFile(short_token).status().message(),
              AllOf(HasSubstr(short_token + ":1: token of 6 characters; use at least 16"),
                    Not(HasSubstr("abc123"))));

  const std::string empty = dir.Write("empty", "# nothing yet\n\n");
  EXPECT_THAT(ReadTokenFile(empty).status().message(), HasSubstr(empty + ": holds no token"));
  EXPECT_TRUE(absl::IsNotFound(ReadTokenFile(dir / "absent").status()));
}

TEST(CredentialsTest, EmptyOptionsArePlaintext) {
  const TlsOptions none;
  EXPECT_FALSE(none.enabled());
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> server = ServerCredentials(none);
  absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> channel = ChannelCredentials(none);
  ASSERT_TRUE(server.ok() && channel.ok());
  EXPECT_NE(*server, nullptr);
  EXPECT_NE(*channel, nullptr);
}

TEST(CredentialsTest, IncompleteOptionsAreRefused) {
  const test::TestCertificates& c = Certificates();
  TlsOptions no_key;
  no_key.cert_file = c.server_cert;
  EXPECT_THAT(ServerCredentials(no_key).status().message(), HasSubstr("key_file"));
  EXPECT_THAT(ChannelCredentials(no_key).status().message(), HasSubstr("ca_file"));

  TlsOptions mutual_without_ca = c.Server(/*mutual=*/false);
  mutual_without_ca.require_client_cert = true;
  EXPECT_THAT(ServerCredentials(mutual_without_ca).status().message(), HasSubstr("ca_file"));

  TlsOptions client_without_key = c.Client(/*with_cert=*/false);
  client_without_key.cert_file = c.client_cert;
  EXPECT_THAT(ChannelCredentials(client_without_key).status().message(), HasSubstr("go together"));
}

TEST(CredentialsTest, BadFilesSurfaceWithTheirNames) {
  ScratchDir dir;
  const std::string garbage = dir.Write("garbage.pem", "garbage");
  TlsOptions server = Certificates().Server(/*mutual=*/true);
  server.ca_file = garbage;
  EXPECT_THAT(ServerCredentials(server).status().message(), HasSubstr(garbage));
  TlsOptions client = Certificates().Client(/*with_cert=*/true);
  client.key_file = dir / "absent.key";
  EXPECT_THAT(ChannelCredentials(client).status().message(), HasSubstr(dir / "absent.key"));
}

TEST(CredentialsTest, CompleteOptionsBuild) {
  const test::TestCertificates& c = Certificates();
  for (bool mutual : {false, true}) {
    absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> server =
        ServerCredentials(c.Server(mutual));
    ASSERT_TRUE(server.ok()) << server.status();
    absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> channel =
        ChannelCredentials(c.Client(mutual));
    ASSERT_TRUE(channel.ok()) << channel.status();
  }
  EXPECT_EQ(BearerValue("abc"), "Bearer abc");
}

}  // namespace
}  // namespace pb
