// The real processes with mutual TLS on every link and a bearer token on EditService: scorers,
// a renderer and a coordinator, `paintbrush submit|edits` as clients, and the refusals of bad
// security flags at start.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "tests/security/certificates_util.h"
#include "tests/support/child_process.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

using test::Certificates;
using test_support::ChildProcess;
using test_support::RunCommand;
using test_support::ScratchDir;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr char kToken[] = "0123456789abcdef0123456789abcdef";
constexpr char kOtherToken[] = "QUJDREVGR0hJSktMTU5PUA==";
// Six steps of a tiny edit: 16 and 32 px stages, width-16 fields, a 64 px export.
constexpr char kTinyEdit[] = R"({"steps": 6, "views": 2, "checkpoint_every": 3, "snapshots": 2,
  "export": {"resolution": 64}, "mesh": "builtin:creature?seed=4",
  "guidance": {"stage_resolutions": [16, 32]},
  "fields": {"localization": {"width": 16, "fourier_features": 16},
             "texture": {"width": 16, "fourier_features": 16},
             "background": {"width": 16, "fourier_features": 16}}})";

std::string Binary() { return PB_BINARY_DIR "/paintbrush"; }

std::vector<std::string> With(std::vector<std::string> args, const std::vector<std::string>& more) {
  args.insert(args.end(), more.begin(), more.end());
  return args;
}

// Every server: its certificate, and only clients with a certificate from the test CA.
std::vector<std::string> ServerTlsFlags() {
  const test::TestCertificates& c = Certificates();
  return {"--tls-cert", c.server_cert, "--tls-key", c.server_key, "--tls-client-ca", c.ca};
}

// Every client: trust the test CA, present the client certificate.
std::vector<std::string> ClientTlsFlags() {
  const test::TestCertificates& c = Certificates();
  return {"--tls-ca", c.ca, "--tls-client-cert", c.client_cert, "--tls-client-key", c.client_key};
}

std::string RunWords(const std::vector<std::string>& words, int* status) {
  return RunCommand(absl::StrJoin(words, " "), status);
}

TEST(SecureClusterTest, EditRunsOverMutualTlsWithBearerToken) {
  ScratchDir dir;
  const std::string accepted =
      dir.Write("tokens", absl::StrCat("# EditService tokens\n", kToken, "\n", kOtherToken, "\n"));
  const std::string mine = dir.Write("my-token", absl::StrCat(kOtherToken, "\n"));
  const std::string wrong = dir.Write("wrong-token", "ffffffffffffffffffffffffffffffff\n");
  const std::string config = dir.Write("tiny.json", kTinyEdit);

  ChildProcess stage1(With({"scorer", "--host", "127.0.0.1", "--stage", "1", "--resolution", "16"},
                           ServerTlsFlags()),
                      dir / "stage1.log");
  ChildProcess stage2(With({"scorer", "--host", "127.0.0.1", "--stage", "2", "--resolution", "32",
                            "--lower-resolution", "16"},
                           ServerTlsFlags()),
                      dir / "stage2.log");
  ChildProcess renderer(
      With({"renderer", "--host", "127.0.0.1", "--grace-seconds", "1"}, ServerTlsFlags()),
      dir / "renderer.log");
  for (ChildProcess* p : {&stage1, &stage2, &renderer})
    ASSERT_TRUE(p->AwaitListening(absl::Seconds(60))) << p->Log();
  ChildProcess coordinator(
      With(With({"coordinator", "--host", "127.0.0.1", "--data", dir / "data", "--renderers",
                 renderer.address(), "--stage1", stage1.address(), "--stage2", stage2.address(),
                 "--grace-seconds", "1", "--connect-timeout-seconds", "30", "--token-file",
                 accepted},
                ServerTlsFlags()),
           ClientTlsFlags()),
      dir / "coordinator.log");
  ASSERT_TRUE(coordinator.AwaitListening(absl::Seconds(60))) << coordinator.Log();
  EXPECT_THAT(coordinator.Log(), Not(HasSubstr("WARNING")));

  int status = -1;
  const std::vector<std::string> submit =
      With({Binary(), "submit", "--coordinator", coordinator.address(), "--preset", "fast",
            "--config", config, "--threads", "1", "--quiet"},
           ClientTlsFlags());
  const std::string done = RunWords(
      With(submit, {"--edit-id", "secure", "--wait", "--out", dir / "out", "--token-file", mine}),
      &status);
  EXPECT_EQ(status, 0) << done << coordinator.Log();
  EXPECT_THAT(done, HasSubstr("secure succeeded: 6/6 steps"));
  EXPECT_TRUE(std::filesystem::exists(dir / "out/texture.png"));

  const std::string refused =
      RunWords(With(submit, {"--edit-id", "intruder", "--token-file", wrong}), &status);
  EXPECT_NE(status, 0) << refused;
  EXPECT_THAT(refused, HasSubstr("missing or invalid bearer token"));
  EXPECT_THAT(coordinator.Log(),
              AllOf(HasSubstr("refused Submit from ipv4:127.0.0.1:"), Not(HasSubstr("ffffffff"))));

  // The token may come from the environment instead of a file.
  const std::string listed = RunWords(With({"PAINTBRUSH_TOKEN=" + std::string(kToken), Binary(),
                                            "edits", "--coordinator", coordinator.address()},
                                           ClientTlsFlags()),
                                      &status);
  EXPECT_EQ(status, 0) << listed;
  EXPECT_THAT(listed,
              AllOf(HasSubstr("secure"), HasSubstr("succeeded"), Not(HasSubstr("intruder"))));

  const std::string plaintext =
      RunWords({"PAINTBRUSH_TOKEN=" + std::string(kToken), Binary(), "edits", "--coordinator",
                coordinator.address(), "--timeout-seconds", "2"},
               &status);
  EXPECT_NE(status, 0) << plaintext;
  EXPECT_THAT(plaintext, HasSubstr("WARNING: sending the bearer token in plaintext"));
  // The client only saw its deadline pass; the coordinator logged why it dropped the
  // connection (TLS expected, something else came), which a wrong address would not leave.
  EXPECT_THAT(coordinator.Log(), HasSubstr("wrong version number")) << plaintext;
}

// A command line every process must refuse at start, before it starts anything: `paintbrush
// args...` exits 2 and its output holds every `expected` text. In both, {NAME} stands for a
// file: one of the test certificates (ca, server_cert, server_key, client_cert, client_key), or
// garbage (not PEM), absent, short_token (a 3-character token on line 2); {dir} for a scratch
// folder.
struct RefusedFlags {
  std::vector<std::string> args;
  std::vector<std::string> expected;
};

// Test names show the command line, not the object's bytes.
void PrintTo(const RefusedFlags& flags, std::ostream* os) {
  for (const std::string& a : flags.args) *os << a << ' ';
}

class SecurityFlagsTest : public ::testing::TestWithParam<RefusedFlags> {
 protected:
  std::string Expand(const std::string& word) const {
    const test::TestCertificates& c = Certificates();
    return absl::StrReplaceAll(word, {{"{ca}", c.ca},
                                      {"{server_cert}", c.server_cert},
                                      {"{server_key}", c.server_key},
                                      {"{client_cert}", c.client_cert},
                                      {"{client_key}", c.client_key},
                                      {"{garbage}", garbage_},
                                      {"{absent}", dir_ / "absent.pem"},
                                      {"{short_token}", short_token_},
                                      {"{dir}", dir_.path()}});
  }

  ScratchDir dir_;
  const std::string garbage_ = dir_.Write("garbage.pem", "not a certificate\n");
  const std::string short_token_ = dir_.Write("short-token", "# too short\nabc\n");
};

TEST_P(SecurityFlagsTest, ExitsTwoNamingWhatIsWrong) {
  std::vector<std::string> words = {Binary()};
  for (const std::string& arg : GetParam().args) words.push_back(Expand(arg));
  int status = -1;
  const std::string output = RunWords(words, &status);
  EXPECT_EQ(status, 2) << output;
  for (const std::string& expected : GetParam().expected)
    EXPECT_THAT(output, HasSubstr(Expand(expected)));
}

RefusedFlags Coordinator(const std::vector<std::string>& flags,
                         const std::vector<std::string>& expected) {
  return {With({"coordinator", "--data", "{dir}/data", "--renderers", "127.0.0.1:1", "--stage1",
                "127.0.0.1:1", "--stage2", "127.0.0.1:1"},
               flags),
          expected};
}

INSTANTIATE_TEST_SUITE_P(
    BadFiles, SecurityFlagsTest,
    ::testing::Values(
        RefusedFlags{{"scorer", "--tls-cert", "{garbage}", "--tls-key", "{server_key}"},
                     {"--tls-cert: {garbage}: not a PEM file"}},
        RefusedFlags{{"renderer", "--tls-cert", "{server_cert}", "--tls-key", "{server_cert}"},
                     {"--tls-key: {server_cert}: expected one PRIVATE KEY block"}},
        RefusedFlags{{"renderer", "--tls-cert", "{server_cert}", "--tls-key", "{server_key}",
                      "--tls-client-ca", "{absent}"},
                     {"--tls-client-ca: cannot open {absent}"}},
        Coordinator({"--tls-ca", "{absent}"}, {"--tls-ca: cannot open {absent}"}),
        Coordinator({"--token-file", "{short_token}"},
                    {"--token-file: {short_token}:2: token of 3 characters"}),
        RefusedFlags{{"submit", "--tls-ca", "{ca}", "--tls-client-cert", "{garbage}",
                      "--tls-client-key", "{client_key}"},
                     {"--tls-client-cert: {garbage}"}},
        RefusedFlags{{"edits", "--tls-ca", "{ca}", "--token-file", "{absent}"},
                     {"--token-file: cannot open {absent}"}},
        RefusedFlags{{"edit", "--scorer", "grpc", "--stage1", "127.0.0.1:1", "--stage2",
                      "127.0.0.1:1", "--out", "{dir}/out", "--tls-ca", "{server_key}"},
                     {"--tls-ca: {server_key}: holds no CERTIFICATE block"}}));

INSTANTIATE_TEST_SUITE_P(
    IncompleteSets, SecurityFlagsTest,
    ::testing::Values(RefusedFlags{{"scorer", "--tls-cert", "{server_cert}"},
                                   {"--tls-cert and --tls-key go together"}},
                      RefusedFlags{{"renderer", "--tls-client-ca", "{ca}"},
                                   {"--tls-client-ca needs --tls-cert and --tls-key"}},
                      RefusedFlags{{"submit", "--tls-client-cert", "{client_cert}",
                                    "--tls-client-key", "{client_key}"},
                                   {"--tls-client-cert needs --tls-ca"}},
                      RefusedFlags{
                          {"edit", "--scorer", "mock", "--out", "{dir}/out", "--tls-ca", "{ca}"},
                          {"need every stage scored over gRPC"}}));

}  // namespace
}  // namespace pb
