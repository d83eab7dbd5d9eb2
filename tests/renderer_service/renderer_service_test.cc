// The renderer service over loopback: bitwise agreement with an in-process EditModel, step
// discipline, the memory budget, checkpoints, export and Close.
#include "renderer/renderer_service.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/atomic_file.h"
#include "coordinator/edit_config.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "paintbrush/v1/renderer.grpc.pb.h"
#include "renderer/camera.h"
#include "renderer/edit_model.h"
#include "renderer/mesh.h"
#include "renderer/renderer_client.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

EditConfig TinyConfig(uint64_t seed = 7) {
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
  ModelConfig model = config.model;
  model.seed = config.seed;
  model.stage_resolutions = config.stage_resolutions;
  absl::StatusOr<Mesh> mesh = LoadMesh(config.mesh, config.mesh_limits);
  EXPECT_TRUE(mesh.ok()) << mesh.status();
  absl::StatusOr<std::unique_ptr<EditModel>> created = EditModel::Create(*std::move(mesh), model);
  EXPECT_TRUE(created.ok()) << created.status();
  return created.ok() ? *std::move(created) : nullptr;
}

// d loss / d image that depends on the image, so Apply moves every field.
BranchImages GradientsFor(const BranchImages& images) {
  BranchImages gradients = images;
  for (auto& stages : gradients.images) {
    for (ImageBatch& stage : stages) {
      for (float& v : stage.data) v = 0.1f * (v - 0.3f);
    }
  }
  return gradients;
}

void ExpectSameImages(const BranchImages& a, const BranchImages& b) {
  for (int branch = 0; branch < kNumBranches; ++branch) {
    ASSERT_EQ(a.images[branch].size(), b.images[branch].size()) << BranchName(branch);
    for (size_t s = 0; s < a.images[branch].size(); ++s) {
      ASSERT_TRUE(a.images[branch][s].SameShape(b.images[branch][s]));
      EXPECT_EQ(a.images[branch][s].data, b.images[branch][s].data)
          << BranchName(branch) << " stage " << s;
    }
  }
}

class RendererServiceTest : public ::testing::Test {
 protected:
  void SetUp() override { target_ = StartServer(server_); }

  std::string StartServer(RendererServer& server, int64_t budget = int64_t(1) << 32) {
    RendererServerOptions options;
    options.memory_budget_bytes = budget;
    options.drain_grace = absl::Milliseconds(200);
    absl::StatusOr<int> port = server.Start("127.0.0.1:0", options);
    EXPECT_TRUE(port.ok()) << port.status();
    return absl::StrCat("127.0.0.1:", port.ok() ? *port : 0);
  }

  absl::StatusOr<std::unique_ptr<RemoteRenderer>> OpenRemote(const std::string& target,
                                                             const std::string& id,
                                                             const EditConfig& config,
                                                             const std::string& checkpoint = "") {
    RemoteEditSpec spec;
    spec.edit_id = id;
    spec.config_json = EditConfigToJson(config);
    spec.checkpoint = checkpoint;
    return RemoteRenderer::Open(target, spec, RendererClientOptions());
  }

  std::unique_ptr<v1::Renderer::Stub> Stub() {
    return v1::Renderer::NewStub(grpc::CreateChannel(target_, grpc::InsecureChannelCredentials()));
  }

  const std::vector<Camera> cameras_ = TurntableCameras(2);
  RendererServer server_;
  std::string target_;
};

TEST_F(RendererServiceTest, RenderAndApplyMatchInProcessBitwise) {
  const EditConfig config = TinyConfig();
  auto remote = OpenRemote(target_, "a", config);
  ASSERT_TRUE(remote.ok()) << remote.status();
  std::unique_ptr<EditModel> local = LocalModel(config);
  ASSERT_NE(local, nullptr);
  EXPECT_EQ((*remote)->num_parameters(), local->num_parameters());
  EXPECT_EQ((*remote)->atlas_charts(), local->atlas_stats().charts);

  absl::StatusOr<BranchImages> remote_images = (*remote)->Render(cameras_);
  absl::StatusOr<BranchImages> local_images = local->Render(cameras_);
  ASSERT_TRUE(remote_images.ok()) << remote_images.status();
  ASSERT_TRUE(local_images.ok()) << local_images.status();
  ExpectSameImages(*remote_images, *local_images);
  ASSERT_EQ(remote_images->images[kTextureBranch].size(), 2u);
  EXPECT_EQ(remote_images->images[kTextureBranch][1].height, 32);

  const BranchImages gradients = GradientsFor(*local_images);
  absl::StatusOr<ApplyStats> remote_stats = (*remote)->Apply(gradients);
  absl::StatusOr<ApplyStats> local_stats = local->Apply(gradients);
  ASSERT_TRUE(remote_stats.ok()) << remote_stats.status();
  ASSERT_TRUE(local_stats.ok()) << local_stats.status();
  EXPECT_EQ(remote_stats->grad_norm, local_stats->grad_norm);
  EXPECT_GT(remote_stats->grad_norm, 0);
  EXPECT_EQ(remote_stats->step, 1);
  EXPECT_EQ((*remote)->step(), 1);

  remote_images = (*remote)->Render(cameras_);
  local_images = local->Render(cameras_);
  ASSERT_TRUE(remote_images.ok()) << remote_images.status();
  ASSERT_TRUE(local_images.ok()) << local_images.status();
  ExpectSameImages(*remote_images, *local_images);
}

TEST_F(RendererServiceTest, TwoEditsInOneServerAreIndependent) {
  const EditConfig config = TinyConfig();
  auto a = OpenRemote(target_, "a", config);
  auto b = OpenRemote(target_, "b", config);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(server_.num_edits(), 2);
  absl::StatusOr<BranchImages> before = (*a)->Render(cameras_);
  ASSERT_TRUE(before.ok()) << before.status();
  ASSERT_TRUE((*a)->Apply(GradientsFor(*before)).ok());

  // b never saw a's step: it still renders the untrained fields at step 0.
  EXPECT_EQ((*b)->step(), 0);
  absl::StatusOr<BranchImages> b_images = (*b)->Render(cameras_);
  ASSERT_TRUE(b_images.ok()) << b_images.status();
  ExpectSameImages(*b_images, *before);
  absl::StatusOr<BranchImages> after = (*a)->Render(cameras_);
  ASSERT_TRUE(after.ok()) << after.status();
  EXPECT_NE(after->images[kTextureBranch][0].data, before->images[kTextureBranch][0].data);
}

TEST_F(RendererServiceTest, OpenOverTheMemoryBudgetIsRefused) {
  RendererServer small;
  const std::string target = StartServer(small, /*budget=*/1000);
  auto refused = OpenRemote(target, "a", TinyConfig());
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(refused.status().message().find("budget of 1000 bytes"), std::string::npos)
      << refused.status();
  EXPECT_EQ(small.num_edits(), 0);
  EXPECT_EQ(small.memory_bytes(), 0);

  // A budget for one edit and a half: the second is refused until the first is closed.
  auto first = OpenRemote(target_, "probe", TinyConfig());
  ASSERT_TRUE(first.ok()) << first.status();
  const int64_t one = server_.memory_bytes();
  ASSERT_GT(one, 0);
  RendererServer sized;
  const std::string sized_target = StartServer(sized, one + one / 2);
  auto a = OpenRemote(sized_target, "a", TinyConfig());
  ASSERT_TRUE(a.ok()) << a.status();
  auto b = OpenRemote(sized_target, "b", TinyConfig());
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), absl::StatusCode::kResourceExhausted);
  ASSERT_TRUE((*a)->Close().ok());
  EXPECT_EQ(sized.memory_bytes(), 0);
  EXPECT_TRUE(OpenRemote(sized_target, "b", TinyConfig()).ok());
}

TEST_F(RendererServiceTest, BadCallsGetTheRightCodes) {
  const EditConfig config = TinyConfig();
  auto remote = OpenRemote(target_, "a", config);
  ASSERT_TRUE(remote.ok()) << remote.status();
  auto again = OpenRemote(target_, "a", config);
  ASSERT_FALSE(again.ok());
  EXPECT_EQ(again.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_NE(again.status().message().find(target_), std::string::npos) << again.status();

  auto stub = Stub();
  auto call_render = [&](const std::string& id, int step) {
    v1::RenderRequest request;
    request.set_edit_id(id);
    request.set_step(step);
    v1::Camera* camera = request.add_cameras();
    for (float v : {0.f, 0.5f, 1.5f}) camera->add_eye(v);
    for (float v : {0.f, 0.25f, 0.f}) camera->add_target(v);
    for (float v : {0.f, 1.f, 0.f}) camera->add_up(v);
    camera->set_fov_y_deg(60);
    grpc::ClientContext context;
    v1::RenderResponse response;
    return std::make_pair(stub->Render(&context, request, &response), response);
  };
  auto call_apply = [&](int step, const v1::RenderResponse& images) {
    v1::ApplyRequest request;
    request.set_edit_id("a");
    request.set_step(step);
    *request.mutable_gradients() = images.branches();
    request.set_update_localization(true);
    request.set_update_texture(true);
    grpc::ClientContext context;
    v1::ApplyResponse response;
    return stub->Apply(&context, request, &response);
  };

  EXPECT_EQ(call_render("nope", 0).first.error_code(), grpc::StatusCode::NOT_FOUND);
  const auto wrong_step = call_render("a", 3).first;
  EXPECT_EQ(wrong_step.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(wrong_step.error_message().find("step 3"), std::string::npos)
      << wrong_step.error_message();
  EXPECT_EQ(call_apply(0, {}).error_code(), grpc::StatusCode::FAILED_PRECONDITION)
      << "Apply without a Render";

  auto [rendered, images] = call_render("a", 0);
  ASSERT_TRUE(rendered.ok()) << rendered.error_message();
  v1::RenderResponse wrong_shape = images;
  wrong_shape.mutable_branches(0)->mutable_stages(0)->set_shape(2, 8);
  wrong_shape.mutable_branches(0)->mutable_stages(0)->set_shape(3, 8);
  EXPECT_EQ(call_apply(0, wrong_shape).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  ASSERT_TRUE(call_apply(0, images).ok());
  const grpc::Status twice = call_apply(0, images);
  EXPECT_EQ(twice.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(twice.error_message().find("already applied"), std::string::npos)
      << twice.error_message();
}

TEST_F(RendererServiceTest, CheckpointResumesOnAnotherServer) {
  const EditConfig config = TinyConfig();
  auto remote = OpenRemote(target_, "a", config);
  ASSERT_TRUE(remote.ok()) << remote.status();
  absl::StatusOr<BranchImages> images = (*remote)->Render(cameras_);
  ASSERT_TRUE(images.ok()) << images.status();
  ASSERT_TRUE((*remote)->Apply(GradientsFor(*images)).ok());
  absl::StatusOr<std::string> checkpoint = (*remote)->SaveCheckpoint();
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();

  RendererServer second;
  const std::string second_target = StartServer(second);
  auto resumed = OpenRemote(second_target, "a", config, *checkpoint);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ((*resumed)->step(), 1);
  absl::StatusOr<BranchImages> original = (*remote)->Render(cameras_);
  absl::StatusOr<BranchImages> copy = (*resumed)->Render(cameras_);
  ASSERT_TRUE(original.ok()) << original.status();
  ASSERT_TRUE(copy.ok()) << copy.status();
  ExpectSameImages(*copy, *original);
}

TEST_F(RendererServiceTest, ExportReturnsTheFilesAndCloseFreesTheEdit) {
  auto remote = OpenRemote(target_, "a", TinyConfig());
  ASSERT_TRUE(remote.ok()) << remote.status();
  RemoteExportOptions options;
  options.resolution = 32;
  options.files.dilate_texels = 2;
  absl::StatusOr<std::map<std::string, std::string>> files = (*remote)->Export(options);
  ASSERT_TRUE(files.ok()) << files.status();
  for (const char* name :
       {"localization.exr", "localization.png", "texture.png", "background.png", "result.glb"}) {
    ASSERT_TRUE(files->count(name)) << name;
    EXPECT_FALSE(files->at(name).empty()) << name;
  }
  const std::string glb =
      (std::filesystem::path(::testing::TempDir()) / "renderer_service_result.glb").string();
  ASSERT_TRUE(WriteFileAtomic(glb, files->at("result.glb")).ok());
  absl::StatusOr<Mesh> mesh = LoadMesh(glb);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_GT(mesh->num_faces(), 0);
  std::filesystem::remove(glb);

  ASSERT_TRUE((*remote)->Close().ok());
  EXPECT_EQ(server_.num_edits(), 0);
  absl::StatusOr<BranchImages> gone = (*remote)->Render(cameras_);
  ASSERT_FALSE(gone.ok());
  EXPECT_EQ(gone.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ((*remote)->Close().code(), absl::StatusCode::kNotFound);
}

TEST_F(RendererServiceTest, HealthIsServingOnceStarted) {
  auto health = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(target_, grpc::InsecureChannelCredentials()));
  for (const char* service : {"", "paintbrush.v1.Renderer"}) {
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(service);
    grpc::health::v1::HealthCheckResponse response;
    grpc::ClientContext context;
    ASSERT_TRUE(health->Check(&context, request, &response).ok()) << service;
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING) << service;
  }
}

}  // namespace
}  // namespace pb
