#include "tests/renderer_service/renderer_test_util.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include "absl/strings/string_view.h"
#include "renderer/mesh.h"
#include "tests/support/loopback.h"

namespace pb::test {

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

IdleHttp2Peer::IdleHttp2Peer(int port) {
  fd_ = test_support::ConnectLoopback(port);
  // The client connection preface, then an empty SETTINGS frame (RFC 9113 3.4, 6.5).
  constexpr char kPreface[] = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";
  constexpr char kEmptySettings[9] = {0, 0, 0, 0x4, 0, 0, 0, 0, 0};
  if (fd_ >= 0 &&
      !(test_support::WriteAll(fd_, kPreface) &&
        test_support::WriteAll(fd_, absl::string_view(kEmptySettings, sizeof(kEmptySettings))))) {
    close(fd_);
    fd_ = -1;
  }
}

IdleHttp2Peer::~IdleHttp2Peer() {
  if (fd_ >= 0) close(fd_);
}

std::vector<std::string> LoopbackRendererArgs(const std::vector<std::string>& flags) {
  std::vector<std::string> args = {"renderer", "--host", "127.0.0.1", "--port", "0"};
  args.insert(args.end(), flags.begin(), flags.end());
  return args;
}

}  // namespace pb::test
