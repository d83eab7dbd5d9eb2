// Bad Open, Render and Apply requests to one real `paintbrush renderer` on loopback. Two tiny
// edits stay open through the suite: "victim", which the Render and Apply cases aim at, and
// "other", which no case touches. After each case the victim takes a good step at the step it
// was at (so a refused Apply applied nothing), "other" takes a step too (other edits are
// unaffected), a good Open succeeds, and a refused Open left no edit and no temporary file.
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "paintbrush/v1/renderer.grpc.pb.h"
#include "tests/bad_input/bad_input_util.h"
#include "tests/distributed/cluster_util.h"
#include "tests/support/scratch_dir.h"

namespace pb::bad_input {
namespace {

namespace fs = std::filesystem;
namespace v1 = paintbrush::v1;
using S = grpc::StatusCode;

constexpr char kVictim[] = "victim", kOther[] = "other";
constexpr int kMemoryBudgetMb = 1024;

enum class Call { kOpen, kRender, kApply, kRaw };

struct RendererCase {
  std::string name;
  Call call;
  std::function<void(v1::OpenRequest&)> open;      // kOpen: damages a good Open of a new edit
  std::function<void(v1::RenderRequest&)> render;  // kRender: damages a good Render of the victim
  std::function<void(v1::ApplyRequest&)> apply;    // kApply: damages a good Apply of the victim
  std::string method;                              // kRaw: these bytes go to this method
  std::function<std::string()> raw;
  Want want;
};

void PrintTo(const RendererCase& c, std::ostream* os) { *os << c.name; }

RendererCase Open(const std::string& name, std::function<void(v1::OpenRequest&)> damage, S code,
                  std::vector<std::string> words, std::vector<std::string> forbidden = {}) {
  return {name,    Call::kOpen, std::move(damage), nullptr,
          nullptr, "",          nullptr,           {code, std::move(words), std::move(forbidden)}};
}
RendererCase Render(const std::string& name, std::function<void(v1::RenderRequest&)> damage, S code,
                    std::vector<std::string> words) {
  return {name,    Call::kRender,           nullptr, std::move(damage), nullptr, "",
          nullptr, {code, std::move(words)}};
}
RendererCase Apply(const std::string& name, std::function<void(v1::ApplyRequest&)> damage, S code,
                   std::vector<std::string> words) {
  return {name,
          Call::kApply,
          nullptr,
          nullptr,
          std::move(damage),
          "",
          nullptr,
          {code, std::move(words)}};
}
RendererCase Raw(const std::string& name, const std::string& method,
                 std::function<std::string()> bytes, std::vector<std::string> words) {
  return {name,
          Call::kRaw,
          nullptr,
          nullptr,
          nullptr,
          "/paintbrush.v1.Renderer/" + method,
          std::move(bytes),
          {S::INVALID_ARGUMENT, std::move(words)}};
}

// The tiny edit of the distributed tests: builtin creature, 16 and 32 px, 16-wide fields.
std::string TinyConfigJson() { return test::TinyEditConfig(2, 0); }

// The tiny config with `key_json` (e.g. `"render": {"threads": -4}`) merged in.
std::string TinyConfigWith(const std::string& key_json) {
  return MergeJson(TinyConfigJson(), key_json);
}

void SetVec3(google::protobuf::RepeatedField<float>* out, float x, float y, float z) {
  out->Clear();
  out->Add(x);
  out->Add(y);
  out->Add(z);
}

v1::Camera* AddCamera(v1::RenderRequest& r, float x, float y, float z) {
  v1::Camera* c = r.add_cameras();
  SetVec3(c->mutable_eye(), x, y, z);
  SetVec3(c->mutable_target(), 0, 0.25f, 0);
  SetVec3(c->mutable_up(), 0, 1, 0);
  c->set_fov_y_deg(60);
  return c;
}

// Two views of the creature, as the coordinator's cameras see it.
v1::RenderRequest RenderOf(const std::string& id, int step) {
  v1::RenderRequest r;
  r.set_edit_id(id);
  r.set_step(step);
  AddCamera(r, 0, 0.5f, 1.5f);
  AddCamera(r, 1.5f, 0.5f, 0);
  return r;
}

// Zero gradients shaped like `rendered`, every branch updated.
v1::ApplyRequest ApplyOf(const std::string& id, int step, const v1::RenderResponse& rendered) {
  v1::ApplyRequest a;
  a.set_edit_id(id);
  a.set_step(step);
  for (const v1::BranchImages& b : rendered.branches()) {
    v1::BranchImages* g = a.add_gradients();
    g->set_branch(b.branch());
    for (const v1::Tensor& t : b.stages())
      *g->add_stages() = FloatTensor({t.shape().begin(), t.shape().end()}, 0.f);
  }
  a.set_update_localization(true);
  a.set_update_texture(true);
  a.set_update_background(true);
  return a;
}

void SetMesh(v1::OpenRequest& o, const std::string& name, const std::string& bytes) {
  o.set_mesh_name(name);
  o.set_mesh(bytes);
}

// The tiny edit of the builtin creature (`creature`), or of an uploaded triangle: an Open that
// takes milliseconds, for the cases and the good Open after each.
v1::OpenRequest OpenOf(const std::string& id, bool creature = false) {
  v1::OpenRequest o;
  o.set_edit_id(id);
  o.set_model_config_json(TinyConfigJson());
  if (!creature) SetMesh(o, "tri.obj", TriangleObj());
  return o;
}

// Pixel `i` of the first gradient tensor.
void SetGradient(v1::ApplyRequest& a, size_t i, float v) {
  std::memcpy(a.mutable_gradients(0)->mutable_stages(0)->mutable_data()->data() + 4 * i, &v, 4);
}

// The checkpoint of the open "other" edit (16-wide fields), for the wrong-model case.
std::string& OtherCheckpoint() {
  static std::string* bytes = new std::string;
  return *bytes;
}

const std::vector<std::string> kUnparsableOpen = {"parse|decode|malformed|deserial|OpenRequest"};
const std::string kHostPathWords = "pb-renderer-";  // the folder an upload is loaded from
const float kNan = std::numeric_limits<float>::quiet_NaN();

std::vector<RendererCase> Cases() {
  const std::string obj = TriangleObj();
  return {
      // --- Open: the config. ---
      Open("OpenGoodBuiltinMesh", [](v1::OpenRequest& o) { o = OpenOf(o.edit_id(), true); }, S::OK,
           {}),
      Open("OpenGoodObjUpload", [](v1::OpenRequest&) {}, S::OK, {}),
      Open("OpenGoodGltfUpload", [](v1::OpenRequest& o) { SetMesh(o, "tri.gltf", TriangleGltf()); },
           S::OK, {}),
      Open("ConfigNotJson", [](v1::OpenRequest& o) { o.set_model_config_json("{\"steps\": "); },
           S::INVALID_ARGUMENT, {"model_config_json"}),
      Open("ConfigUnknownKey",
           [](v1::OpenRequest& o) { o.set_model_config_json(TinyConfigWith(R"("bogus": 1)")); },
           S::INVALID_ARGUMENT, {"bogus"}),
      Open("ConfigThreadsNegative",
           [](v1::OpenRequest& o) {
             o.set_model_config_json(TinyConfigWith(R"("render": {"threads": -4})"));
           },
           S::INVALID_ARGUMENT, {"render.threads", "-4"}),
      Open("ConfigWidthZero",
           [](v1::OpenRequest& o) {
             o.set_model_config_json(TinyConfigWith(R"("fields": {"texture": {"width": 0}})"));
           },
           S::INVALID_ARGUMENT, {"fields.texture.width"}),
      Open("ConfigWidthHuge",
           [](v1::OpenRequest& o) {
             o.set_model_config_json(TinyConfigWith(R"("fields": {"texture": {"width": 100000}})"));
           },
           S::INVALID_ARGUMENT, {"fields.texture.width", "100000"}),
      Open("ConfigYamlAliasCycle",
           [](v1::OpenRequest& o) { o.set_model_config_json("steps: &a [*a]\n"); },
           S::INVALID_ARGUMENT, {"model_config_json", "alias|anchor|recurs|cycl"}),
      Open("ConfigYamlAliasBomb",
           [](v1::OpenRequest& o) { o.set_model_config_json(AliasBomb("steps", 9, 10)); },
           S::INVALID_ARGUMENT, {"model_config_json", "alias|expan|nodes|too large|too many"}),
      Open("ConfigDeepJson",
           [](v1::OpenRequest& o) {
             o.set_model_config_json(
                 absl::StrCat(R"({"steps": )", Nested("[", "1", "]", 100000), "}"));
           },
           S::INVALID_ARGUMENT, {"steps"}),
      Open("OverMemoryBudget",
           [](v1::OpenRequest& o) {
             o.set_model_config_json(TinyConfigWith(R"("views": 64)"));
             o.add_stage_resolutions(256);
             o.add_stage_resolutions(1024);
           },
           S::RESOURCE_EXHAUSTED,
           {"memory|budget", std::to_string(int64_t(kMemoryBudgetMb) << 20) + "|1024 MiB|1 GiB"}),
      // --- Open: stage resolutions and ids. ---
      Open("StageResolutionZero", [](v1::OpenRequest& o) { o.add_stage_resolutions(0); },
           S::INVALID_ARGUMENT, {"stage_resolutions"}),
      Open("StageResolutionNegative",
           [](v1::OpenRequest& o) {
             o.add_stage_resolutions(-16);
             o.add_stage_resolutions(32);
           },
           S::INVALID_ARGUMENT, {"stage_resolutions", "-16"}),
      Open("StageResolutionsDescending",
           [](v1::OpenRequest& o) {
             o.add_stage_resolutions(32);
             o.add_stage_resolutions(16);
           },
           S::INVALID_ARGUMENT, {"stage_resolutions"}),
      Open("StageResolutionHuge",
           [](v1::OpenRequest& o) {
             o.add_stage_resolutions(16);
             o.add_stage_resolutions(100000);
           },
           S::INVALID_ARGUMENT, {"stage_resolutions", "100000"}),
      Open("EditIdEmpty", [](v1::OpenRequest& o) { o.set_edit_id(""); }, S::INVALID_ARGUMENT,
           {"edit_id"}),
      Open("EditIdAlreadyOpen", [](v1::OpenRequest& o) { o.set_edit_id(kOther); },
           S::ALREADY_EXISTS, {"other"}),
      // --- Open: uploaded meshes. ---
      Open("MeshNameExe", [obj](v1::OpenRequest& o) { SetMesh(o, "m.exe", obj); },
           S::INVALID_ARGUMENT, {"mesh_name", "m.exe"}),
      Open("MeshNameEmpty", [obj](v1::OpenRequest& o) { SetMesh(o, "", obj); }, S::INVALID_ARGUMENT,
           {"mesh_name"}),
      Open("MeshObjGarbage",
           [](v1::OpenRequest& o) {
             SetMesh(o, "m.obj",
                     std::string("\x7f"
                                 "ELF\x02\x01 v f\xff\n",
                                 12));
           },
           S::INVALID_ARGUMENT, {"m.obj"}, {kHostPathWords}),
      Open("MeshObjIndexInt64Min",
           [](v1::OpenRequest& o) {
             SetMesh(o, "m.obj", TriangleObj("f 1 2 -9223372036854775808\n"));
           },
           S::INVALID_ARGUMENT, {"m.obj", "line 5|:5", "-9223372036854775808"}, {kHostPathWords}),
      Open(
          "MeshObjNanCoordinate",
          [](v1::OpenRequest& o) { SetMesh(o, "m.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n"); },
          S::INVALID_ARGUMENT, {"m.obj", "line 2|:2"}, {kHostPathWords}),
      Open("MeshGlbTruncated",
           [](v1::OpenRequest& o) {
             const std::string glb = TriangleGlb();
             SetMesh(o, "m.glb", glb.substr(0, glb.size() / 2));
           },
           S::INVALID_ARGUMENT, {"m.glb"}, {kHostPathWords}),
      Open("MeshGltfBufferParentUri",
           [](v1::OpenRequest& o) {
             SetMesh(o, "m.gltf", GltfWithBufferUri("../../../../etc/hostname"));
           },
           S::INVALID_ARGUMENT, {"../../../../etc/hostname"}, {kHostPathWords}),
      Open("MeshGltfBufferAbsoluteUri",
           [](v1::OpenRequest& o) { SetMesh(o, "m.gltf", GltfWithBufferUri("/etc/hostname")); },
           S::INVALID_ARGUMENT, {"/etc/hostname"}, {kHostPathWords}),
      Open("MeshGltfBufferFileUri",
           [](v1::OpenRequest& o) {
             SetMesh(o, "m.gltf", GltfWithBufferUri("file:///etc/hostname"));
           },
           S::INVALID_ARGUMENT, {"file:///etc/hostname"}, {kHostPathWords}),
      Open("MeshGltfBufferSiblingUri",
           [](v1::OpenRequest& o) { SetMesh(o, "m.gltf", GltfWithBufferUri("mesh.bin")); },
           S::INVALID_ARGUMENT, {"mesh.bin"}, {kHostPathWords}),
      Open("MeshGltfImageParentUri",
           [](v1::OpenRequest& o) { SetMesh(o, "m.gltf", GltfWithImageUri("../secret.png")); },
           S::INVALID_ARGUMENT, {"../secret.png"}, {kHostPathWords}),
      Open("MeshGltfImageFileUri",
           [](v1::OpenRequest& o) { SetMesh(o, "m.gltf", GltfWithImageUri("file:///etc/passwd")); },
           S::INVALID_ARGUMENT, {"file:///etc/passwd"}, {kHostPathWords}),
      Open("MeshGltfHugeDataUri",
           [](v1::OpenRequest& o) {
             SetMesh(
                 o, "m.gltf",
                 GltfWithBufferUri("data:application/octet-stream;base64," + Repeat("A", 4 << 20)));
           },
           S::INVALID_ARGUMENT, {"m.gltf"}, {kHostPathWords, Repeat("A", 64)}),
      Open(
          "MeshGltfUnknownRequiredExtension",
          [](v1::OpenRequest& o) { SetMesh(o, "m.gltf", GltfRequiring("EXT_paintbrush_made_up")); },
          S::INVALID_ARGUMENT, {"EXT_paintbrush_made_up"}, {kHostPathWords}),
      // --- Open: checkpoints. ---
      Open("CheckpointGarbage",
           [](v1::OpenRequest& o) { o.set_checkpoint("PK\x03\x04 not a checkpoint"); },
           S::INVALID_ARGUMENT, {"checkpoint"}),
      Open("CheckpointOfAnotherModel",
           [](v1::OpenRequest& o) {
             o.set_model_config_json(TinyConfigWith(R"("fields": {"texture": {"width": 32}})"));
             o.set_checkpoint(OtherCheckpoint());
           },
           S::INVALID_ARGUMENT, {"checkpoint"}),
      Raw(
          "RawOpenGarbage", "Open", [] { return std::string(24, '\xff'); }, kUnparsableOpen),
      Raw("RawOpenConfigNotUtf8", "Open",
          [] {
            v1::OpenRequest o = OpenOf("raw-utf8");
            o.set_model_config_json(TinyConfigWith(R"("style": "bZue")"));
            std::string bytes = o.SerializeAsString();
            return bytes.replace(bytes.find("bZue"), 4, "b\xff\xfeu");
          },
          {"parse|decode|malformed|deserial|OpenRequest|UTF-8"}),

      // --- Render. ---
      Render("RenderUnknownEdit", [](v1::RenderRequest& r) { r.set_edit_id("nope"); }, S::NOT_FOUND,
             {"nope"}),
      Render("RenderStepAhead", [](v1::RenderRequest& r) { r.set_step(r.step() + 5); },
             S::FAILED_PRECONDITION, {"step"}),
      Render("RenderStepNegative", [](v1::RenderRequest& r) { r.set_step(-1); },
             S::FAILED_PRECONDITION, {"step", "-1"}),
      Render("RenderNoCameras", [](v1::RenderRequest& r) { r.clear_cameras(); },
             S::INVALID_ARGUMENT, {"cameras"}),
      Render("RenderTooManyCameras",
             [](v1::RenderRequest& r) {
               for (int i = 0; i < 200; ++i) AddCamera(r, 0, 0.5f, 1.5f);
             },
             S::INVALID_ARGUMENT, {"cameras"}),
      Render("RenderEyeTwoValues",
             [](v1::RenderRequest& r) { r.mutable_cameras(0)->mutable_eye()->RemoveLast(); },
             S::INVALID_ARGUMENT, {"cameras[0].eye"}),
      Render("RenderEyeNan", [](v1::RenderRequest& r) { r.mutable_cameras(0)->set_eye(1, kNan); },
             S::INVALID_ARGUMENT, {"cameras[0].eye", "nan|finite"}),
      Render(
          "RenderEyeOnTarget",
          [](v1::RenderRequest& r) { SetVec3(r.mutable_cameras(1)->mutable_eye(), 0, 0.25f, 0); },
          S::INVALID_ARGUMENT, {"cameras[1]"}),
      Render("RenderUpAlongTheView",
             [](v1::RenderRequest& r) {
               SetVec3(r.mutable_cameras(0)->mutable_up(), 0, -0.25f, -1.5f);
             },
             S::INVALID_ARGUMENT, {"cameras[0].up"}),
      Render("RenderFovNan",
             [](v1::RenderRequest& r) { r.mutable_cameras(0)->set_fov_y_deg(kNan); },
             S::INVALID_ARGUMENT, {"cameras[0].fov_y_deg"}),
      Raw("RawRenderGarbage", "Render", [] { return std::string("\x12\xff\xff\xff\xff\x0f", 6); },
          {"parse|decode|malformed|deserial|RenderRequest"}),

      // --- Apply. ---
      Apply("ApplyUnknownEdit", [](v1::ApplyRequest& a) { a.set_edit_id("nope"); }, S::NOT_FOUND,
            {"nope"}),
      Apply("ApplyStepBehind", [](v1::ApplyRequest& a) { a.set_step(a.step() - 1); },
            S::FAILED_PRECONDITION, {"step"}),
      Apply("ApplyStepAhead", [](v1::ApplyRequest& a) { a.set_step(a.step() + 1); },
            S::FAILED_PRECONDITION, {"step"}),
      Apply("ApplyWrongHeight",
            [](v1::ApplyRequest& a) {
              auto* t = a.mutable_gradients(0)->mutable_stages(0);
              *t = FloatTensor({t->shape(0), 3, t->shape(2) + 1, t->shape(3)}, 0.f);
            },
            S::INVALID_ARGUMENT, {"gradient"}),
      Apply("ApplyWrongBatch",
            [](v1::ApplyRequest& a) {
              auto* t = a.mutable_gradients(1)->mutable_stages(1);
              *t = FloatTensor({t->shape(0) + 1, 3, t->shape(2), t->shape(3)}, 0.f);
            },
            S::INVALID_ARGUMENT, {"gradient"}),
      Apply("ApplyFourChannels",
            [](v1::ApplyRequest& a) {
              auto* t = a.mutable_gradients(0)->mutable_stages(0);
              *t = FloatTensor({t->shape(0), 4, t->shape(2), t->shape(3)}, 0.f);
            },
            S::INVALID_ARGUMENT, {"gradient"}),
      Apply("ApplyRank3",
            [](v1::ApplyRequest& a) {
              auto* t = a.mutable_gradients(0)->mutable_stages(0);
              *t = FloatTensor({t->shape(0), 3, t->shape(2)}, 0.f);
            },
            S::INVALID_ARGUMENT, {"gradient"}),
      Apply("ApplyDataShort",
            [](v1::ApplyRequest& a) {
              a.mutable_gradients(0)->mutable_stages(0)->mutable_data()->resize(12);
            },
            S::INVALID_ARGUMENT, {"gradient"}),
      Apply("ApplyDtypeUnspecified",
            [](v1::ApplyRequest& a) {
              a.mutable_gradients(0)->mutable_stages(0)->set_dtype(v1::DTYPE_UNSPECIFIED);
            },
            S::INVALID_ARGUMENT, {"gradient", "dtype"}),
      Apply("ApplyNan", [](v1::ApplyRequest& a) { SetGradient(a, 10, kNan); }, S::INVALID_ARGUMENT,
            {"gradient", "nan|finite"}),
      Apply("ApplyInfinite",
            [](v1::ApplyRequest& a) { SetGradient(a, 0, std::numeric_limits<float>::infinity()); },
            S::INVALID_ARGUMENT, {"gradient", "inf|finite"}),
      Apply("ApplyBranchOutOfRange",
            [](v1::ApplyRequest& a) { a.mutable_gradients(0)->set_branch(7); }, S::INVALID_ARGUMENT,
            {"branch"}),
      Apply("ApplyBranchTwice", [](v1::ApplyRequest& a) { a.mutable_gradients(1)->set_branch(0); },
            S::INVALID_ARGUMENT, {"branch"}),
      Apply("ApplyStageMissing",
            [](v1::ApplyRequest& a) { a.mutable_gradients(1)->mutable_stages()->RemoveLast(); },
            S::INVALID_ARGUMENT, {"gradient"}),
      Apply("ApplyStageExtra",
            [](v1::ApplyRequest& a) {
              auto* g = a.mutable_gradients(1);
              *g->add_stages() = g->stages(0);
            },
            S::INVALID_ARGUMENT, {"gradient"}),
      Apply(
          "ApplyStagesSwapped",
          [](v1::ApplyRequest& a) { a.mutable_gradients(0)->mutable_stages()->SwapElements(0, 1); },
          S::INVALID_ARGUMENT, {"gradient"}),
      Raw("RawApplyGarbage", "Apply", [] { return std::string("\x1a\x05\x08\x01\x12", 5); },
          {"parse|decode|malformed|deserial|ApplyRequest"}),
  };
}

class RendererBadInput : public ::testing::TestWithParam<RendererCase> {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test_support::ScratchDir();
    fs::create_directories(*dir_ / "tmp");
    server_ = new Service(
        {"renderer", "--memory-budget-mb", std::to_string(kMemoryBudgetMb), "--grace-seconds", "1"},
        *dir_ / "renderer.log", *dir_ / "tmp");
    StartAndOpen();
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }

  // (Re)starts the renderer and opens the two long-lived edits at step 0.
  static bool StartAndOpen() {
    stub_.reset();
    if (!server_->Restart()) return false;
    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(256 << 20);
    args.SetMaxReceiveMessageSize(256 << 20);
    stub_ = v1::Renderer::NewStub(
        grpc::CreateCustomChannel(server_->address(), grpc::InsecureChannelCredentials(), args));
    for (const char* id : {kVictim, kOther}) {
      v1::OpenResponse opened;
      const grpc::Status st = CallOpen(OpenOf(id, true), &opened);
      if (!st.ok()) {
        ADD_FAILURE() << "Open " << id << ": " << st.error_message();
        return false;
      }
    }
    grpc::ClientContext context;
    v1::CheckpointRequest request;
    request.set_edit_id(kOther);
    v1::CheckpointResponse checkpoint;
    const grpc::Status st = stub_->Checkpoint(&context, request, &checkpoint);
    OtherCheckpoint() = checkpoint.checkpoint();
    return st.ok();
  }

  static std::unique_ptr<grpc::ClientContext> Context() {
    auto context = std::make_unique<grpc::ClientContext>();
    context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    return context;
  }
  static grpc::Status CallOpen(const v1::OpenRequest& r, v1::OpenResponse* out) {
    return stub_->Open(Context().get(), r, out);
  }
  static grpc::Status CallRender(const v1::RenderRequest& r, v1::RenderResponse* out) {
    return stub_->Render(Context().get(), r, out);
  }
  static grpc::Status CallApply(const v1::ApplyRequest& r) {
    v1::ApplyResponse out;
    return stub_->Apply(Context().get(), r, &out);
  }
  static grpc::Status CallClose(const std::string& id) {
    v1::CloseRequest r;
    r.set_edit_id(id);
    v1::CloseResponse out;
    return stub_->Close(Context().get(), r, &out);
  }
  // The step the edit is at (its checkpoint's), or -1.
  static int StepOf(const std::string& id) {
    v1::CheckpointRequest r;
    r.set_edit_id(id);
    v1::CheckpointResponse out;
    return stub_->Checkpoint(Context().get(), r, &out).ok() ? out.step() : -1;
  }
  // A good Render and Apply of `id` at its current step; "" or what failed.
  static std::string GoodStep(const std::string& id) {
    const int step = StepOf(id);
    v1::RenderResponse rendered;
    grpc::Status st = CallRender(RenderOf(id, step), &rendered);
    if (st.ok()) st = CallApply(ApplyOf(id, step, rendered));
    if (st.ok()) return StepOf(id) == step + 1 ? "" : "the good Apply did not advance the step";
    return absl::StrCat(CodeName(st.error_code()), ": ", st.error_message());
  }

  static test_support::ScratchDir* dir_;
  static Service* server_;
  static std::unique_ptr<v1::Renderer::Stub> stub_;
};

test_support::ScratchDir* RendererBadInput::dir_ = nullptr;
Service* RendererBadInput::server_ = nullptr;
std::unique_ptr<v1::Renderer::Stub> RendererBadInput::stub_;

TEST_P(RendererBadInput, RefusedAndOtherEditsUnaffected) {
  const RendererCase& c = GetParam();
  if (!server_->Serving()) ASSERT_TRUE(StartAndOpen());  // an earlier case took it down
  const std::string new_id = absl::StrCat("open-", absl::AsciiStrToLower(c.name));
  Want want = c.want;
  want.forbidden.push_back(*dir_ / "tmp");  // the renderer's temp folder is a host path
  grpc::Status status;
  int victim_step = StepOf(kVictim);
  std::string opened_id;  // the edit a refused Open must not have left open
  switch (c.call) {
    case Call::kOpen: {
      v1::OpenRequest request = OpenOf(new_id);
      c.open(request);
      opened_id = request.edit_id();
      v1::OpenResponse response;
      status = CallOpen(request, &response);
      break;
    }
    case Call::kRender: {
      v1::RenderRequest request = RenderOf(kVictim, victim_step);
      c.render(request);
      v1::RenderResponse response;
      status = CallRender(request, &response);
      break;
    }
    case Call::kApply: {
      v1::RenderResponse rendered;
      ASSERT_TRUE(CallRender(RenderOf(kVictim, victim_step), &rendered).ok());
      v1::ApplyRequest request = ApplyOf(kVictim, victim_step, rendered);
      c.apply(request);
      status = CallApply(request);
      // The victim applied nothing: the good Apply of that Render still takes the step.
      const grpc::Status good = CallApply(ApplyOf(kVictim, victim_step, rendered));
      EXPECT_TRUE(good.ok() || !server_->Serving())
          << "BADINPUT " << c.name << ": the good Apply for step " << victim_step
          << " after it: " << CodeName(good.error_code()) << ": " << good.error_message();
      break;
    }
    case Call::kRaw:
      status = RawUnaryCall(server_->address(), c.method, c.raw(), std::chrono::seconds(60));
      break;
  }
  const std::string message = c.want.code == 0 && status.ok() ? "ok" : status.error_message();
  EXPECT_EQ(Verdict(c.name, want, Codes::kGrpc, int(status.error_code()), message), "");

  ASSERT_TRUE(server_->Serving()) << "BADINPUT " << c.name << ": the renderer died\n"
                                  << server_->LogTail();
  if (c.call == Call::kOpen && opened_id != kOther && opened_id != kVictim) {
    const grpc::Status closed = CallClose(opened_id);
    if (status.ok())
      EXPECT_TRUE(closed.ok()) << closed.error_message();
    else
      EXPECT_EQ(closed.error_code(), S::NOT_FOUND)
          << "BADINPUT " << c.name << ": a refused Open left edit \"" << opened_id << "\" open";
  }
  EXPECT_EQ(SnapshotDiff({}, Snapshot(*dir_ / "tmp")), "")
      << "BADINPUT " << c.name << ": left in the renderer's temp folder";
  if (c.call != Call::kApply)
    EXPECT_EQ(GoodStep(kVictim), "") << "BADINPUT " << c.name << ": the victim";
  EXPECT_EQ(GoodStep(kOther), "") << "BADINPUT " << c.name << ": the other edit";
  v1::OpenResponse good_open;
  const grpc::Status open = CallOpen(OpenOf("good-open"), &good_open);
  EXPECT_TRUE(open.ok()) << "BADINPUT " << c.name
                         << ": a good Open after it: " << open.error_message();
  if (open.ok()) EXPECT_TRUE(CallClose("good-open").ok());
}

INSTANTIATE_TEST_SUITE_P(Renderer, RendererBadInput, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<RendererCase>& info) {
                           return info.param.name;
                         });

}  // namespace
}  // namespace pb::bad_input
