// The renderer service over loopback: bitwise agreement with an in-process EditModel, the
// mesh facts Open reports, step discipline, the memory budget, replace, checkpoints, export,
// Close and error messages.
#include "renderer/renderer_server.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/atomic_file.h"
#include "coordinator/edit_config.h"
#include "paintbrush/v1/renderer.grpc.pb.h"
#include "renderer/camera.h"
#include "renderer/edit_model.h"
#include "renderer/mesh.h"
#include "renderer/remote_renderer.h"
#include "tests/renderer_service/renderer_test_util.h"
#include "tests/support/health_check.h"
#include "tests/support/open_watch.h"
#include "tests/support/raw_call.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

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

// A server message names the edit once, in front: `edit "ID": what is wrong`.
void ExpectNamesEdit(const grpc::Status& status, const std::string& edit_id) {
  const std::string prefix = absl::StrCat("edit \"", edit_id, "\": ");
  EXPECT_EQ(status.error_message().rfind(prefix, 0), 0u) << status.error_message();
  EXPECT_EQ(status.error_message().find(prefix, 1), std::string::npos) << status.error_message();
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
    options.decode_model_spec = DecodeModelSpec;
    options.memory_budget_bytes = budget;
    options.drain_grace = absl::Milliseconds(200);
    absl::StatusOr<int> port = server.Start("127.0.0.1:0", options);
    EXPECT_TRUE(port.ok()) << port.status();
    return absl::StrCat("127.0.0.1:", port.ok() ? *port : 0);
  }

  absl::StatusOr<std::unique_ptr<RemoteRenderer>> OpenRemote(const std::string& target,
                                                             const std::string& id,
                                                             const EditConfig& config,
                                                             const std::string& checkpoint = "",
                                                             bool replace = false) {
    RemoteEditSpec spec = test::SpecFor(id, config);
    spec.checkpoint = checkpoint;
    spec.replace = replace;
    return RemoteRenderer::Connect(target, spec, RendererClientOptions());
  }

  std::unique_ptr<v1::Renderer::Stub> Stub() {
    return v1::Renderer::NewStub(grpc::CreateChannel(target_, grpc::InsecureChannelCredentials()));
  }

  const std::vector<Camera> cameras_ = TurntableCameras(2);
  RendererServer server_;
  std::string target_;
};

// Both encodings; the hash grid in chunks, so its keys and the chunk size travel in the config.
TEST_F(RendererServiceTest, RenderAndApplyMatchInProcessBitwise) {
  for (FieldEncoding encoding : {FieldEncoding::kFourier, FieldEncoding::kHashGrid}) {
    SCOPED_TRACE(encoding == FieldEncoding::kFourier ? "fourier" : "hashgrid");
    EditConfig config = test::TinyConfig();
    for (FieldConfig* f : {&config.model.localization, &config.model.texture, &config.model.background}) {
      f->encoding = encoding;
      f->hashgrid.levels = 6;
      f->hashgrid.log2_table_size = 12;
      f->hashgrid.finest_resolution = 100;
      f->hashgrid.width = 16;
    }
    if (encoding == FieldEncoding::kHashGrid) config.model.chunk_points = 256;
    auto remote = OpenRemote(target_, encoding == FieldEncoding::kFourier ? "a" : "b", config);
    ASSERT_TRUE(remote.ok()) << remote.status();
    std::unique_ptr<EditModel> local = test::LocalModel(config);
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
}

TEST_F(RendererServiceTest, TwoEditsInOneServerAreIndependent) {
  const EditConfig config = test::TinyConfig();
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
  auto refused = OpenRemote(target, "a", test::TinyConfig());
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(refused.status().message().find("whole memory budget of 1000 bytes"), std::string::npos)
      << refused.status();
  EXPECT_EQ(small.num_edits(), 0);
  EXPECT_EQ(small.memory_bytes(), 0);

  // A budget for one edit and a half: the second is refused until the first is closed.
  auto first = OpenRemote(target_, "probe", test::TinyConfig());
  ASSERT_TRUE(first.ok()) << first.status();
  const int64_t one = server_.memory_bytes();
  ASSERT_GT(one, 0);
  RendererServer sized;
  const std::string sized_target = StartServer(sized, one + one / 2);
  auto a = OpenRemote(sized_target, "a", test::TinyConfig());
  ASSERT_TRUE(a.ok()) << a.status();
  // Over what is free but not over the whole budget: transient (UNAVAILABLE, worth another
  // renderer); an edit over the whole budget above is deterministic (RESOURCE_EXHAUSTED).
  auto b = OpenRemote(sized_target, "b", test::TinyConfig());
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), absl::StatusCode::kUnavailable) << b.status();
  EXPECT_NE(b.status().message().find("in use by 1 other edits"), std::string::npos) << b.status();
  ASSERT_TRUE((*a)->Close().ok());
  EXPECT_EQ(sized.memory_bytes(), 0);
  EXPECT_TRUE(OpenRemote(sized_target, "b", test::TinyConfig()).ok());
}

TEST_F(RendererServiceTest, BadCallsGetTheRightCodes) {
  const EditConfig config = test::TinyConfig();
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

  const grpc::Status not_found = call_render("nope", 0).first;
  EXPECT_EQ(not_found.error_code(), grpc::StatusCode::NOT_FOUND);
  ExpectNamesEdit(not_found, "nope");
  const auto wrong_step = call_render("a", 3).first;
  EXPECT_EQ(wrong_step.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(wrong_step.error_message().find("step 3"), std::string::npos)
      << wrong_step.error_message();
  ExpectNamesEdit(wrong_step, "a");
  const grpc::Status unrendered = call_apply(0, {});
  EXPECT_EQ(unrendered.error_code(), grpc::StatusCode::FAILED_PRECONDITION)
      << "Apply without a Render";
  ExpectNamesEdit(unrendered, "a");

  auto [rendered, images] = call_render("a", 0);
  ASSERT_TRUE(rendered.ok()) << rendered.error_message();
  v1::RenderResponse wrong_shape = images;
  wrong_shape.mutable_branches(0)->mutable_stages(0)->set_shape(2, 8);
  wrong_shape.mutable_branches(0)->mutable_stages(0)->set_shape(3, 8);
  const grpc::Status bad_gradient = call_apply(0, wrong_shape);
  EXPECT_EQ(bad_gradient.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(bad_gradient.error_message().find("gradients[0].stages[0]"), std::string::npos)
      << bad_gradient.error_message();
  ExpectNamesEdit(bad_gradient, "a");
  ASSERT_TRUE(call_apply(0, images).ok());
  const grpc::Status twice = call_apply(0, images);
  EXPECT_EQ(twice.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(twice.error_message().find("already applied"), std::string::npos)
      << twice.error_message();

  grpc::ClientContext close_context;
  v1::CloseRequest close;
  close.set_edit_id("nope");
  v1::CloseResponse closed;
  const grpc::Status close_missing = stub->Close(&close_context, close, &closed);
  EXPECT_EQ(close_missing.error_code(), grpc::StatusCode::NOT_FOUND);
  ExpectNamesEdit(close_missing, "nope");
}

// Bytes that are no request message at all get INVALID_ARGUMENT naming the method (gRPC's own
// answer is INTERNAL with no text), and the edit open on the server is untouched.
TEST_F(RendererServiceTest, BytesThatAreNoRequestAreInvalidArgument) {
  auto remote = OpenRemote(target_, "a", test::TinyConfig());
  ASSERT_TRUE(remote.ok()) << remote.status();
  auto channel = grpc::CreateChannel(target_, grpc::InsecureChannelCredentials());
  for (const char* method : {"Open", "Render", "Apply", "Close"}) {
    const std::string path = std::string("/paintbrush.v1.Renderer/") + method;
    const grpc::Status status = test_support::RawUnaryCall(channel, path, "\x0a\xff\xff\xff\xff garbage");
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << method << ": " << status.error_message();
    EXPECT_NE(status.error_message().find(path), std::string::npos) << status.error_message();
  }
  EXPECT_EQ(server_.num_edits(), 1);
  EXPECT_TRUE((*remote)->Render(cameras_).ok());
}

TEST_F(RendererServiceTest, ClientErrorsNameTheTargetTheCallAndTheEdit) {
  auto remote = OpenRemote(target_, "a", test::TinyConfig());
  ASSERT_TRUE(remote.ok()) << remote.status();
  auto again = OpenRemote(target_, "a", test::TinyConfig());
  ASSERT_FALSE(again.ok());
  EXPECT_EQ(again.status().message(),
            absl::StrCat("renderer ", target_,
                         ": Open of edit \"a\": already open on this renderer; Close it first or "
                         "Open with replace"));

  ASSERT_TRUE((*remote)->Close().ok());
  const absl::StatusOr<BranchImages> gone = (*remote)->Render(cameras_);
  ASSERT_FALSE(gone.ok());
  EXPECT_EQ(gone.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(gone.status().message(), absl::StrCat("renderer ", target_,
                                                  ": Render of edit \"a\": not open on this "
                                                  "renderer"));

  // Errors of the channel itself (nothing listens there) name the edit too.
  RendererServer stopped;
  const std::string stopped_target = StartServer(stopped);
  stopped.Shutdown();
  RendererClientOptions options;
  options.open_timeout = absl::Seconds(5);
  auto unreachable =
      RemoteRenderer::Connect(stopped_target, test::SpecFor("b", test::TinyConfig()), options);
  ASSERT_FALSE(unreachable.ok());
  EXPECT_EQ(unreachable.status().code(), absl::StatusCode::kUnavailable) << unreachable.status();
  EXPECT_EQ(unreachable.status().message().rfind(
                absl::StrCat("renderer ", stopped_target, ": Open of edit \"b\": "), 0),
            0u)
      << unreachable.status();
}

TEST_F(RendererServiceTest, OpenReportsTheMeshFactsOfTheInProcessModel) {
  const EditConfig config = test::TinyConfig();
  auto remote = OpenRemote(target_, "a", config);
  ASSERT_TRUE(remote.ok()) << remote.status();
  std::unique_ptr<EditModel> local = test::LocalModel(config);
  ASSERT_NE(local, nullptr);
  const RemoteEditInfo& info = (*remote)->info();
  EXPECT_EQ(info.mesh_source, config.mesh);
  EXPECT_EQ(info.mesh_source, local->mesh().source);
  EXPECT_EQ(info.vertices, int64_t(local->mesh().positions.size()));
  EXPECT_EQ(info.faces, int64_t(local->mesh().faces.size()));
  EXPECT_EQ(info.degenerate_skipped, local->mesh().degenerate_skipped);
  EXPECT_EQ(info.atlas_charts, local->atlas_stats().charts);
  EXPECT_EQ(info.atlas_utilization, double(local->atlas_stats().utilization));
  EXPECT_GT(info.atlas_utilization, 0);
  EXPECT_EQ(info.num_parameters, local->num_parameters());
  EXPECT_EQ(info.step, 0);
  EXPECT_EQ((*remote)->num_parameters(), info.num_parameters);
  EXPECT_EQ((*remote)->atlas_charts(), info.atlas_charts);

  absl::StatusOr<BranchImages> images = (*remote)->Render(cameras_);
  ASSERT_TRUE(images.ok()) << images.status();
  ASSERT_TRUE((*remote)->Apply(GradientsFor(*images)).ok());
  EXPECT_EQ((*remote)->info().step, 1);
  EXPECT_EQ((*remote)->step(), 1);
}

TEST_F(RendererServiceTest, OpenWithMeshBytesReportsTheirNameAndTheSkippedFaces) {
  // A tetrahedron (4 faces) and one face with a repeated index, which the loader drops.
  const std::string obj =
      "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
      "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\nf 1 1 2\n";
  test_support::ScratchDir dir;
  EditConfig config = test::TinyConfig();
  config.mesh = dir.Write("tetrahedron.obj", obj);
  std::unique_ptr<EditModel> local = test::LocalModel(config);
  ASSERT_NE(local, nullptr);

  RemoteEditSpec spec = test::SpecFor("bytes", test::TinyConfig());
  spec.mesh_bytes = obj;
  spec.mesh_name = "tetrahedron.obj";
  auto remote = RemoteRenderer::Connect(target_, spec, RendererClientOptions());
  ASSERT_TRUE(remote.ok()) << remote.status();
  const RemoteEditInfo& info = (*remote)->info();
  EXPECT_EQ(info.mesh_source, "tetrahedron.obj");
  EXPECT_EQ(info.faces, 4);
  EXPECT_EQ(info.degenerate_skipped, 1);
  EXPECT_EQ(info.faces, int64_t(local->mesh().faces.size()));
  EXPECT_EQ(info.vertices, int64_t(local->mesh().positions.size()));
  EXPECT_EQ(info.degenerate_skipped, local->mesh().degenerate_skipped);
  EXPECT_EQ(info.atlas_charts, local->atlas_stats().charts);
  EXPECT_EQ(info.atlas_utilization, double(local->atlas_stats().utilization));
}

TEST_F(RendererServiceTest, OpenWithMeshBytesReadsNothingElse) {
  // A .gltf naming a file on the renderer's host, and an OBJ naming an MTL there.
  test_support::ScratchDir dir;
  const std::string host_file = dir.Write("host.bin", std::string(10, 'x'));
  RemoteEditSpec spec = test::SpecFor("upload", test::TinyConfig());
  spec.mesh_bytes = absl::StrCat(R"({"asset":{"version":"2.0"},"buffers":[{"byteLength":10,"uri":")",
                                 host_file, R"("}]})");
  spec.mesh_name = "evil.gltf";
  auto refused = RemoteRenderer::Connect(target_, spec, RendererClientOptions());
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  const std::string message(refused.status().message());
  EXPECT_NE(message.find(absl::StrCat("evil.gltf: buffers[0].uri \"", host_file,
                                      "\": an uploaded mesh must be self-contained")),
            std::string::npos)
      << message;
  EXPECT_EQ(message.find("/mesh.gltf"), std::string::npos) << message;  // the renderer's copy

  const std::string mtl = dir.Write("m.mtl", "newmtl red\nKd 1 0 0\n");
  test_support::OpenWatch watch;
  watch.Watch(mtl);
  spec.mesh_bytes = absl::StrCat("mtllib ", mtl,
                                 "\nusemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                 "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
  spec.mesh_name = "tetrahedron.obj";
  spec.edit_id = "obj";
  auto obj = RemoteRenderer::Connect(target_, spec, RendererClientOptions());
  ASSERT_TRUE(obj.ok()) << obj.status();
  EXPECT_EQ((*obj)->info().faces, 4);
  EXPECT_EQ(watch.Opens(), 0);
}

TEST_F(RendererServiceTest, OpenWithReplaceSwapsTheEditAndFreesItsMemory) {
  const EditConfig config = test::TinyConfig();
  auto first = OpenRemote(target_, "a", config);
  ASSERT_TRUE(first.ok()) << first.status();
  const int64_t one = server_.memory_bytes();
  absl::StatusOr<BranchImages> images = (*first)->Render(cameras_);
  ASSERT_TRUE(images.ok()) << images.status();
  ASSERT_TRUE((*first)->Apply(GradientsFor(*images)).ok());
  absl::StatusOr<std::string> checkpoint = (*first)->SaveCheckpoint();
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  absl::StatusOr<BranchImages> trained = (*first)->Render(cameras_);
  ASSERT_TRUE(trained.ok()) << trained.status();

  auto refused = OpenRemote(target_, "a", config);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kAlreadyExists);

  // A restarted coordinator re-opens its edit from the last checkpoint.
  auto resumed = OpenRemote(target_, "a", config, *checkpoint, /*replace=*/true);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(server_.num_edits(), 1);
  EXPECT_EQ(server_.memory_bytes(), one);
  EXPECT_EQ((*resumed)->step(), 1);
  absl::StatusOr<BranchImages> resumed_images = (*resumed)->Render(cameras_);
  ASSERT_TRUE(resumed_images.ok()) << resumed_images.status();
  ExpectSameImages(*resumed_images, *trained);

  // Fresh fields of another seed replace it too; replace of an id not open is a plain Open.
  auto fresh = OpenRemote(target_, "a", test::TinyConfig(/*seed=*/8), "", /*replace=*/true);
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  EXPECT_EQ((*fresh)->step(), 0);
  std::unique_ptr<EditModel> local = test::LocalModel(test::TinyConfig(/*seed=*/8));
  ASSERT_NE(local, nullptr);
  absl::StatusOr<BranchImages> local_images = local->Render(cameras_);
  absl::StatusOr<BranchImages> fresh_images = (*fresh)->Render(cameras_);
  ASSERT_TRUE(local_images.ok()) << local_images.status();
  ASSERT_TRUE(fresh_images.ok()) << fresh_images.status();
  ExpectSameImages(*fresh_images, *local_images);
  EXPECT_TRUE(OpenRemote(target_, "new", config, "", /*replace=*/true).ok());
  EXPECT_EQ(server_.num_edits(), 2);
}

TEST_F(RendererServiceTest, ReplaceCountsTheReplacedEditsMemoryAsFree) {
  auto probe = OpenRemote(target_, "probe", test::TinyConfig());
  ASSERT_TRUE(probe.ok()) << probe.status();
  const int64_t one = server_.memory_bytes();
  RendererServer full;
  const std::string target = StartServer(full, one + one / 2);
  auto a = OpenRemote(target, "a", test::TinyConfig());
  ASSERT_TRUE(a.ok()) << a.status();
  auto replaced = OpenRemote(target, "a", test::TinyConfig(/*seed=*/9), "", /*replace=*/true);
  ASSERT_TRUE(replaced.ok()) << replaced.status();
  EXPECT_EQ(full.memory_bytes(), one);
  EXPECT_EQ(full.num_edits(), 1);

  // A replace that cannot be built (a bad checkpoint) leaves the edit closed, memory freed.
  auto broken = OpenRemote(target, "a", test::TinyConfig(), "not a checkpoint", /*replace=*/true);
  ASSERT_FALSE(broken.ok());
  EXPECT_NE(broken.status().message().find("checkpoint"), std::string::npos) << broken.status();
  EXPECT_EQ(full.num_edits(), 0);
  EXPECT_EQ(full.memory_bytes(), 0);
  EXPECT_EQ((*replaced)->Render(cameras_).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(RendererServiceTest, CheckpointResumesOnAnotherServer) {
  const EditConfig config = test::TinyConfig();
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
  auto remote = OpenRemote(target_, "a", test::TinyConfig());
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
  for (const char* service : {"", "paintbrush.v1.Renderer"}) {
    EXPECT_EQ(test_support::CheckHealth(target_, service), "SERVING") << service;
  }
}

}  // namespace
}  // namespace pb
