// Bad Submit requests to a real coordinator (with a scorer per stage and a renderer, all
// processes on loopback; uploads over 1 MiB refused). Each case damages a good SubmitRequest or
// sends raw bytes. A refused Submit must answer its code and words, name no host path, and add
// nothing to the data folder: no edit folder, no output folder, no job. After each case a good
// Submit succeeds on the same coordinator, and an edit submitted before the first case runs to
// the end untouched.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "paintbrush/v1/coordinator.grpc.pb.h"
#include "tests/bad_input/bad_input_util.h"
#include "tests/distributed/cluster_util.h"
#include "tests/support/health_check.h"
#include "tests/support/scratch_dir.h"

namespace pb::bad_input {
namespace {

namespace fs = std::filesystem;
namespace v1 = paintbrush::v1;
using S = grpc::StatusCode;

constexpr char kOther[] = "other";  // the edit that runs through the whole suite
constexpr int kOtherSteps = 100;
constexpr int kMaxMeshBytes = 1 << 20;  // --max-mesh-mb 1

struct SubmitCase {
  std::string name;
  std::function<void(v1::SubmitRequest&)> damage;  // applied to a good request
  std::function<std::string()> raw;                // when set: these bytes are the request
  Want want;
};

void PrintTo(const SubmitCase& c, std::ostream* os) { *os << c.name; }

SubmitCase Damaged(const std::string& name, std::function<void(v1::SubmitRequest&)> damage, S code,
                   std::vector<std::string> words, std::vector<std::string> forbidden = {}) {
  return {name, std::move(damage), nullptr, {code, std::move(words), std::move(forbidden)}};
}

SubmitCase Raw(const std::string& name, std::function<std::string()> bytes,
               std::vector<std::string> words) {
  return {name, nullptr, std::move(bytes), {S::INVALID_ARGUMENT, std::move(words)}};
}

// A 1-step tiny edit of the builtin creature, id `id`.
v1::SubmitRequest GoodRequest(const std::string& id) {
  v1::SubmitRequest r;
  r.set_edit_id(id);
  r.mutable_spec()->set_config_json(test::TinyEditConfig(1, 0));
  return r;
}

// The tiny config with `key_json` (e.g. `"views": 17`) merged in.
std::string ConfigWith(const std::string& key_json) {
  return MergeJson(test::TinyEditConfig(1, 0), key_json);
}

std::function<void(v1::SubmitRequest&)> Id(const std::string& id) {
  return [id](v1::SubmitRequest& r) { r.set_edit_id(id); };
}
std::function<void(v1::SubmitRequest&)> OutputName(const std::string& name) {
  return [name](v1::SubmitRequest& r) { r.set_output_name(name); };
}
std::function<void(v1::SubmitRequest&)> Mesh(const std::string& name,
                                             std::function<std::string()> bytes) {
  return [name, bytes](v1::SubmitRequest& r) {
    r.mutable_spec()->set_mesh_name(name);
    r.mutable_spec()->set_mesh(bytes());
  };
}
std::function<void(v1::SubmitRequest&)> Config(std::function<std::string()> json) {
  return [json](v1::SubmitRequest& r) { r.mutable_spec()->set_config_json(json()); };
}
std::function<void(v1::SubmitRequest&)> ConfigKey(const std::string& key_json) {
  return Config([key_json] { return ConfigWith(key_json); });
}
std::function<std::string()> Bytes(const std::string& bytes) {
  return [bytes] { return bytes; };
}

const std::vector<std::string> kId = {"edit_id"}, kOutputName = {"output_name"};

std::vector<SubmitCase> Cases() {
  const auto obj = Bytes(TriangleObj());
  return {
      Damaged("Good", [](v1::SubmitRequest&) {}, S::OK, {}),
      Damaged("GoodObjUpload", Mesh("tri.obj", obj), S::OK, {}),
      // --- Edit ids. ---
      Damaged("EditIdUppercase", Id("UPPER"), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdLeadingDash", Id("-lead"), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdSpace", Id("has space"), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdParent", Id("../up"), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdSlash", Id("a/b"), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdTooLong", Id(std::string(64, 'a')), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdNotAscii", Id("caf\xc3\xa9"), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdNewline", Id("a\nb"), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdNul", Id(std::string("a\0b", 3)), S::INVALID_ARGUMENT, kId),
      Damaged("EditIdTakenByAnotherSpec",
              [](v1::SubmitRequest& r) {
                r.set_edit_id(kOther);
                r.mutable_spec()->set_config_json(ConfigWith(R"("seed": 99)"));
              },
              S::ALREADY_EXISTS, {"other"}),
      // --- Output names. ---
      Damaged("OutputNameParent", OutputName("../escape"), S::INVALID_ARGUMENT, kOutputName),
      Damaged("OutputNameDeepParent", OutputName("a/../../../escape"), S::INVALID_ARGUMENT,
              kOutputName),
      Damaged("OutputNameAbsolute", OutputName("/tmp/escape"), S::INVALID_ARGUMENT, kOutputName),
      Damaged("OutputNameDot", OutputName("./x"), S::INVALID_ARGUMENT, kOutputName),
      Damaged("OutputNameTrailingSlash", OutputName("out/"), S::INVALID_ARGUMENT, kOutputName),
      Damaged("OutputNameTooLong", OutputName(std::string(201, 'o')), S::INVALID_ARGUMENT,
              kOutputName),
      Damaged("OutputNameBackslash", OutputName("a\\..\\b"), S::INVALID_ARGUMENT, kOutputName),
      Damaged("OutputNameSpace", OutputName("my result"), S::INVALID_ARGUMENT, kOutputName),
      // --- Mesh names and sizes. ---
      Damaged("MeshNameExe", Mesh("mesh.exe", obj), S::INVALID_ARGUMENT, {"mesh_name", "mesh.exe"}),
      Damaged("MeshNameNoExtension", Mesh("mesh", obj), S::INVALID_ARGUMENT, {"mesh_name"}),
      Damaged("MeshNameEmpty", Mesh("", obj), S::INVALID_ARGUMENT, {"mesh_name"}),
      Damaged("MeshNameDoubleExtension", Mesh("mesh.obj.sh", obj), S::INVALID_ARGUMENT,
              {"mesh_name", "mesh.obj.sh"}),
      Damaged(
          "MeshOverLimit",
          Mesh("big.obj", [] { return TriangleObj(Repeat("# padding padding padding\n", 60000)); }),
          S::RESOURCE_EXHAUSTED, {"spec.mesh", "1048576|1 MiB|1 MB"}),
      Damaged("MessageOverServerMaximum",
              Mesh("huge.obj", [] { return TriangleObj(std::string(size_t(70) << 20, '#')); }),
              S::RESOURCE_EXHAUSTED, {"larger|max|size|bytes"}),
      // --- Mesh contents: named as the client named the file, no host path. ---
      Damaged("MeshEmptyObj", Mesh("m.obj", Bytes("# nothing\n")), S::INVALID_ARGUMENT, {"m.obj"}),
      Damaged("MeshObjGarbage",
              Mesh("m.obj", Bytes(std::string("\x7f"
                                              "ELF\x02\x01 v f\xff\n",
                                              12))),
              S::INVALID_ARGUMENT, {"m.obj"}),
      Damaged("MeshObjIndexInt64Min",
              Mesh("m.obj", Bytes(TriangleObj("f 1 2 -9223372036854775808\n"))),
              S::INVALID_ARGUMENT, {"m.obj", "line 5|:5", "-9223372036854775808"}),
      Damaged("MeshObjNanCoordinate",
              Mesh("m.obj", Bytes("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")), S::INVALID_ARGUMENT,
              {"m.obj", "line 2|:2"}),
      Damaged("MeshGlbTruncated",
              Mesh("m.glb",
                   [] {
                     const std::string glb = TriangleGlb();
                     return glb.substr(0, glb.size() / 2);
                   }),
              S::INVALID_ARGUMENT, {"m.glb"}),
      Damaged(
          "MeshGltfBufferParentUri",
          Mesh("m.gltf", [] { return GltfWithBufferUri("../../../../../../../../etc/hostname"); }),
          S::INVALID_ARGUMENT, {"../../../../../../../../etc/hostname"}),
      Damaged("MeshGltfBufferDataFolderUri",
              Mesh("m.gltf", [] { return GltfWithBufferUri("../../jobs.sqlite"); }),
              S::INVALID_ARGUMENT, {"../../jobs.sqlite"}),
      Damaged("MeshGltfBufferAbsoluteUri",
              Mesh("m.gltf", [] { return GltfWithBufferUri("/etc/hostname"); }),
              S::INVALID_ARGUMENT, {"/etc/hostname"}),
      Damaged("MeshGltfBufferFileUri",
              Mesh("m.gltf", [] { return GltfWithBufferUri("file:///etc/hostname"); }),
              S::INVALID_ARGUMENT, {"file:///etc/hostname"}),
      Damaged("MeshGltfBufferSelfUri",
              Mesh("m.gltf", [] { return GltfWithBufferUri("mesh.gltf"); }), S::INVALID_ARGUMENT,
              {"mesh.gltf"}),
      Damaged("MeshGltfImageParentUri",
              Mesh("m.gltf", [] { return GltfWithImageUri("../../../../etc/passwd"); }),
              S::INVALID_ARGUMENT, {"../../../../etc/passwd"}),
      Damaged("MeshGltfImageFileUri",
              Mesh("m.gltf", [] { return GltfWithImageUri("file:///etc/passwd"); }),
              S::INVALID_ARGUMENT, {"file:///etc/passwd"}),
      Damaged("MeshGltfHugeDataUri",
              Mesh("m.gltf",
                   [] {
                     return GltfWithBufferUri("data:application/octet-stream;base64," +
                                              Repeat("A", 900000));
                   }),
              S::INVALID_ARGUMENT, {"m.gltf"}, {Repeat("A", 64)}),
      Damaged("MeshGltfUnknownRequiredExtension",
              Mesh("m.gltf", [] { return GltfRequiring("EXT_paintbrush_made_up"); }),
              S::INVALID_ARGUMENT, {"EXT_paintbrush_made_up"}),
      Damaged("MeshGltfRequiresDraco",
              Mesh("m.gltf", [] { return GltfRequiring("KHR_draco_mesh_compression"); }),
              S::INVALID_ARGUMENT, {"KHR_draco_mesh_compression"}),
      // --- The config. ---
      Damaged("ConfigNotJson", Config([] { return std::string("{\"steps\": "); }),
              S::INVALID_ARGUMENT, {"spec.config_json"}),
      Damaged("ConfigUnknownKey", ConfigKey(R"("bogus": 1)"), S::INVALID_ARGUMENT, {"bogus"}),
      Damaged("ConfigStepsOverLimit", ConfigKey(R"("steps": 20001)"), S::INVALID_ARGUMENT,
              {"steps", "20000"}),
      Damaged("ConfigViewsOverLimit", ConfigKey(R"("views": 17)"), S::INVALID_ARGUMENT,
              {"views", "16"}),
      Damaged("ConfigWidthHuge", ConfigKey(R"("fields": {"texture": {"width": 100000}})"),
              S::INVALID_ARGUMENT, {"fields.texture.width", "100000"}),
      Damaged("ConfigThreadsNegative", ConfigKey(R"("render": {"threads": -4})"),
              S::INVALID_ARGUMENT, {"render.threads", "-4"}),
      Damaged("ConfigTRangeOver", ConfigKey(R"("guidance": {"t_range": [0, 1000]})"),
              S::INVALID_ARGUMENT, {"guidance.t_range"}),
      Damaged("ConfigStagesOtherThanThePools",
              ConfigKey(R"("guidance": {"stage_resolutions": [16, 64]})"), S::INVALID_ARGUMENT,
              {"stage_resolutions"}),
      Damaged("ConfigMeshHostPath", ConfigKey(R"("mesh": "/etc/hostname")"), S::INVALID_ARGUMENT,
              {"mesh"}),
      Damaged("ConfigMeshUnknownBuiltin", ConfigKey(R"("mesh": "builtin:nope")"),
              S::INVALID_ARGUMENT, {"builtin:nope"}),
      Damaged("ConfigPromptTooLong",
              ConfigKey(absl::StrCat(R"("style": ")", std::string(600, 'x'), "\"")),
              S::INVALID_ARGUMENT, {"style", "512"}, {std::string(100, 'x')}),
      Damaged("ConfigYamlAliasCycle", Config([] { return std::string("steps: &a [*a]\n"); }),
              S::INVALID_ARGUMENT, {"spec.config_json", "alias|anchor|recurs|cycl"}),
      Damaged("ConfigYamlAliasBomb", Config([] { return AliasBomb("steps", 9, 10); }),
              S::INVALID_ARGUMENT, {"spec.config_json", "alias|expan|nodes|too large|too many"}),
      Damaged("ConfigYamlDuplicateKey", Config([] {
                return std::string("guidance: {stage_resolutions: [16, 32]}\nsteps: 1\nsteps: 2\n");
              }),
              S::INVALID_ARGUMENT, {"steps", "duplicate"}),
      Damaged("ConfigDeepJson", Config([] {
                return absl::StrCat(R"({"steps": )", Nested("[", "1", "]", 100000), "}");
              }),
              S::INVALID_ARGUMENT, {"steps"}),
      Damaged("ConfigHuge", Config([] {
                std::string json = test::TinyEditConfig(1, 0);
                return json.insert(1, std::string(size_t(32) << 20, ' '));
              }),
              S::INVALID_ARGUMENT, {"spec.config_json", "bytes|large|size|limit"}),
      // --- Bytes that are no SubmitRequest. ---
      Raw("RawGarbage", [] { return std::string(40, '\xff'); },
          {"parse|decode|malformed|deserial|SubmitRequest"}),
      Raw("RawConfigNotUtf8",
          [] {
            v1::SubmitRequest r = GoodRequest("raw-utf8");
            r.mutable_spec()->set_config_json(ConfigWith(R"("style": "bZue")"));
            std::string bytes = r.SerializeAsString();
            return bytes.replace(bytes.find("bZue"), 4, "b\xff\xfeu");
          },
          {"parse|decode|malformed|deserial|SubmitRequest|UTF-8"}),
  };
}

// Names in the data folder, its edits/ and outputs/, and the cluster folder around it: a refused
// Submit adds or removes none of them (files inside the edits that run may change).
std::set<std::string> Entries(const std::string& cluster_dir) {
  std::set<std::string> names;
  for (const std::string& dir : {cluster_dir, cluster_dir + "/data", cluster_dir + "/data/edits",
                                 cluster_dir + "/data/outputs"}) {
    std::error_code ec;
    for (auto it = fs::directory_iterator(dir, ec); !ec && it != fs::directory_iterator();
         it.increment(ec)) {
      const std::string name = it->path().string();
      // The job store's own transient files come and go with every write of the running edits.
      if (name.find("jobs.sqlite-") == std::string::npos) names.insert(name);
    }
  }
  return names;
}

std::string Difference(const std::set<std::string>& before, const std::set<std::string>& after) {
  std::vector<std::string> lines;
  for (const std::string& n : after)
    if (before.count(n) == 0) lines.push_back("written: " + n);
  for (const std::string& n : before)
    if (after.count(n) == 0) lines.push_back("removed: " + n);
  return absl::StrJoin(lines, "\n");
}

std::string EditId(const std::string& prefix, const std::string& case_name) {
  return absl::AsciiStrToLower(absl::StrCat(prefix, case_name)).substr(0, 60);
}

class SubmitBadInput : public ::testing::TestWithParam<SubmitCase> {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test_support::ScratchDir();
    test::Cluster::Options options;
    options.replicas_per_stage = 1;
    options.coordinator_flags = {"--max-mesh-mb", std::to_string(kMaxMeshBytes >> 20)};
    options.prefix = CappedPrefix(int64_t(4) << 30);
    cluster_ = new test::Cluster(dir_->path(), options);
    if (!cluster_->ok() || !cluster_->StartCoordinator()) return;
    v1::SubmitRequest other = GoodRequest(kOther);
    other.mutable_spec()->set_config_json(test::TinyEditConfig(kOtherSteps, 25));
    v1::SubmitResponse response;
    const grpc::Status st = Submit(other, &response);
    if (!st.ok()) ADD_FAILURE() << "Submit of the other edit: " << st.error_message();
  }

  static void TearDownTestSuite() {
    // Every bad request left the edit that ran beside them alone.
    if (cluster_ != nullptr && Serving()) {
      const v1::EditStatus s =
          test::AwaitStatus(cluster_->client(), kOther, test::IsTerminal, absl::Seconds(180));
      if (s.state() != v1::SUCCEEDED)
        ADD_FAILURE() << "BADINPUT the other edit: " << v1::EditState_Name(s.state()) << " at step "
                      << s.step() << ": " << s.error();
    }
    delete cluster_;
    delete dir_;
  }

  static bool Serving() {
    return test_support::CheckHealth(cluster_->coordinator().address(), "") == "SERVING";
  }
  static grpc::Status Submit(const v1::SubmitRequest& r, v1::SubmitResponse* out) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    return cluster_->client().Submit(&context, r, out);
  }
  static grpc::Status Cancel(const std::string& id) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::CancelRequest r;
    r.set_edit_id(id);
    v1::CancelResponse out;
    return cluster_->client().Cancel(&context, r, &out);
  }
  static int EditCount() {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::ListRequest r;
    r.set_page_size(1000);
    v1::ListResponse out;
    return cluster_->client().List(&context, r, &out).ok() ? out.edits_size() : -1;
  }

  static test_support::ScratchDir* dir_;
  static test::Cluster* cluster_;
};

test_support::ScratchDir* SubmitBadInput::dir_ = nullptr;
test::Cluster* SubmitBadInput::cluster_ = nullptr;

TEST_P(SubmitBadInput, RefusedNothingWrittenOthersUnaffected) {
  const SubmitCase& c = GetParam();
  ASSERT_TRUE(cluster_ != nullptr && cluster_->ok()) << "the cluster did not start";
  if (!Serving()) ASSERT_TRUE(cluster_->StartCoordinator());  // an earlier case took it down
  v1::SubmitRequest request = GoodRequest(EditId("c-", c.name));
  if (c.damage) c.damage(request);
  const std::set<std::string> before = Entries(dir_->path());
  const int count_before = EditCount();

  grpc::Status status;
  v1::SubmitResponse response;
  if (c.raw) {
    status = RawUnaryCall(cluster_->coordinator().address(), "/paintbrush.v1.EditService/Submit",
                          c.raw(), std::chrono::seconds(60));
  } else {
    status = Submit(request, &response);
  }
  Want want = c.want;
  want.forbidden.push_back(dir_->path());  // no host path of the coordinator's
  const std::string message = c.want.code == 0 && status.ok() ? "ok" : status.error_message();
  EXPECT_EQ(Verdict(c.name, want, Codes::kGrpc, int(status.error_code()), message), "");

  ASSERT_TRUE(Serving()) << "BADINPUT " << c.name << ": the coordinator died\n"
                         << cluster_->coordinator().Log().substr(0, 3000);
  if (status.ok()) {
    EXPECT_TRUE(Cancel(response.status().edit_id()).ok());  // keeps the machine free
  } else {
    EXPECT_EQ(Difference(before, Entries(dir_->path())), "")
        << "BADINPUT " << c.name << ": a refused Submit wrote into the data folder";
    EXPECT_EQ(EditCount(), count_before)
        << "BADINPUT " << c.name << ": a refused Submit made a job";
  }

  v1::SubmitResponse good;
  const grpc::Status after = Submit(GoodRequest(EditId("g-", c.name)), &good);
  EXPECT_TRUE(after.ok()) << "BADINPUT " << c.name
                          << ": a good Submit after it: " << CodeName(after.error_code()) << ": "
                          << after.error_message();
  if (after.ok()) EXPECT_TRUE(Cancel(good.status().edit_id()).ok());
}

INSTANTIATE_TEST_SUITE_P(Submit, SubmitBadInput, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<SubmitCase>& info) {
                           return info.param.name;
                         });

}  // namespace
}  // namespace pb::bad_input
