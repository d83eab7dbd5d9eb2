// The renderer link over mutual TLS: an in-process RendererServer on loopback, opened by
// RemoteRenderer clients with and without the right client certificate.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "coordinator/edit_config.h"
#include "renderer/camera.h"
#include "renderer/edit_model.h"
#include "renderer/mesh.h"
#include "renderer/remote_renderer.h"
#include "renderer/renderer_server.h"
#include "tests/security/certificates_util.h"
#include "tests/security/grpc_log_util.h"

namespace pb {
namespace {

using test::Certificates;
using ::testing::AllOf;
using ::testing::HasSubstr;

// builtin:creature at 16 and 32 px with width-16 fields: an Open and a Render take milliseconds.
EditConfig TinyConfig() {
  EditConfig config;
  config.mesh = "builtin:creature";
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

class RendererTlsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    RendererServerOptions options;
    options.decode_model_spec = DecodeModelSpec;
    options.tls = Certificates().Server(/*mutual=*/true);
    options.drain_grace = absl::ZeroDuration();
    absl::StatusOr<int> port = server_.Start("127.0.0.1:0", options);
    ASSERT_TRUE(port.ok()) << port.status();
    target_ = absl::StrCat("127.0.0.1:", *port);
  }

  absl::StatusOr<std::unique_ptr<RemoteRenderer>> Open(const std::string& edit_id,
                                                       const TlsOptions& tls) {
    RemoteEditSpec spec;
    spec.edit_id = edit_id;
    spec.config_json = EditConfigToJson(config_);
    RendererClientOptions options;
    options.tls = tls;
    options.open_timeout = absl::Seconds(30);
    return RemoteRenderer::Connect(target_, spec, options);
  }

  const EditConfig config_ = TinyConfig();
  RendererServer server_;
  std::string target_;
};

TEST_F(RendererTlsTest, MutualTlsOpensAndRendersAsInProcess) {
  absl::StatusOr<std::unique_ptr<RemoteRenderer>> remote =
      Open("tls", Certificates().Client(/*with_cert=*/true));
  ASSERT_TRUE(remote.ok()) << remote.status();
  EXPECT_EQ(server_.num_edits(), 1);

  absl::StatusOr<Mesh> mesh = LoadMesh(config_.mesh, config_.mesh_limits);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  absl::StatusOr<std::unique_ptr<EditModel>> local =
      EditModel::Create(*std::move(mesh), ModelConfigFor(config_, config_.stage_resolutions));
  ASSERT_TRUE(local.ok()) << local.status();
  EXPECT_EQ((*remote)->num_parameters(), (*local)->num_parameters());

  const std::vector<Camera> cameras = TurntableCameras(2);
  absl::StatusOr<BranchImages> over_tls = (*remote)->Render(cameras);
  absl::StatusOr<BranchImages> in_process = (*local)->Render(cameras);
  ASSERT_TRUE(over_tls.ok()) << over_tls.status();
  ASSERT_TRUE(in_process.ok()) << in_process.status();
  for (int branch = 0; branch < kNumBranches; ++branch) {
    ASSERT_EQ(over_tls->images[branch].size(), in_process->images[branch].size()) << branch;
    for (size_t s = 0; s < over_tls->images[branch].size(); ++s) {
      EXPECT_TRUE(over_tls->images[branch][s].SameShape(in_process->images[branch][s]));
      EXPECT_EQ(over_tls->images[branch][s].data, in_process->images[branch][s].data)
          << branch << "/" << s;
    }
  }
  EXPECT_TRUE((*remote)->Close().ok());
}

TEST_F(RendererTlsTest, RefusesClientsWithoutTheRightCertificate) {
  TlsOptions stranger = Certificates().Client(/*with_cert=*/true);
  stranger.cert_file = Certificates().other_client_cert;
  stranger.key_file = Certificates().other_client_key;
  TlsOptions wrong_trust = Certificates().Client(/*with_cert=*/true);
  wrong_trust.ca_file = Certificates().other_ca;
  // What the client is told (Open does not wait for a connection, so gRPC's own reason comes
  // back), and what gRPC logs on the side that gave the handshake up. A server that drops the
  // handshake leaves its client only "Socket closed"; a wrong port would be "Connection refused".
  const struct {
    const char* what;
    TlsOptions tls;
    const char* told;
    const char* logged;
  } clients[] = {
      {"plaintext", TlsOptions{}, "Socket closed", "wrong version number"},
      {"no certificate", Certificates().Client(/*with_cert=*/false), "Socket closed",
       "peer did not return a certificate"},
      {"certificate from another CA", stranger, "Socket closed", "certificate verify failed"},
      {"trusting another CA", wrong_trust, "Ssl handshake failed: SSL_ERROR_SSL",
       "certificate verify failed"}};
  for (const auto& client : clients) {
    test::GrpcLog log;
    absl::StatusOr<std::unique_ptr<RemoteRenderer>> remote = Open("refused", client.tls);
    EXPECT_TRUE(absl::IsUnavailable(remote.status())) << client.what << ": " << remote.status();
    EXPECT_THAT(remote.status().message(),
                AllOf(HasSubstr(absl::StrCat("ipv4:", target_, ": ", client.told)),
                      HasSubstr("failed to connect to all addresses")))
        << client.what;
    EXPECT_TRUE(log.AwaitLine(client.logged, absl::Seconds(30)))
        << client.what << ": gRPC logged no \"" << client.logged << "\":\n"
        << log.Text();
  }
  EXPECT_EQ(server_.num_edits(), 0);
  // The same address admits the right certificate.
  EXPECT_TRUE(Open("admitted", Certificates().Client(/*with_cert=*/true)).ok());
  EXPECT_EQ(server_.num_edits(), 1);
}

}  // namespace
}  // namespace pb
