#include "tests/distributed/cluster_util.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace pb::test {
namespace {

namespace fs = std::filesystem;
namespace v1 = paintbrush::v1;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

std::string TinyEditConfig(int steps, int checkpoint_every) {
  return absl::StrCat(
      R"({"steps": )", steps, R"(, "views": 2, "checkpoint_every": )", checkpoint_every,
      R"(, "snapshots": 2, "export": {"resolution": 64}, "mesh": "builtin:creature?seed=4",
      "guidance": {"stage_resolutions": [16, 32]},
      "fields": {"localization": {"width": 16, "fourier_features": 16},
                 "texture": {"width": 16, "fourier_features": 16},
                 "background": {"width": 16, "fourier_features": 16}}})");
}

Cluster::Cluster(const std::string& dir, const Options& options) : dir_(dir), options_(options) {
  for (int r = 0; r < options.replicas_per_stage; ++r) {
    stage1_.push_back(std::make_unique<test_support::ChildProcess>(
        std::vector<std::string>{"scorer", "--host", "127.0.0.1", "--stage", "1", "--resolution",
                                 "16"},
        absl::StrCat(dir, "/stage1-", r, ".log"), options.prefix));
    stage2_.push_back(std::make_unique<test_support::ChildProcess>(
        std::vector<std::string>{"scorer", "--host", "127.0.0.1", "--stage", "2", "--resolution",
                                 "32", "--lower-resolution", "16"},
        absl::StrCat(dir, "/stage2-", r, ".log"), options.prefix));
  }
  for (int r = 0; r < options.renderers; ++r)
  {
    std::vector<std::string> args{"renderer", "--host", "127.0.0.1", "--grace-seconds", "1"};
    args.insert(args.end(), options.renderer_flags.begin(), options.renderer_flags.end());
    renderers_.push_back(
        std::make_unique<test_support::ChildProcess>(args, absl::StrCat(dir, "/renderer-", r, ".log"), options.prefix));
  }
  for (auto* group : {&stage1_, &stage2_, &renderers_})
    for (auto& p : *group)
      if (!p->AwaitListening(absl::Seconds(60))) {
        ADD_FAILURE() << "a service did not start:\n" << p->Log();
        return;
      }
  ok_ = true;
}

std::string Cluster::Addresses(
    const std::vector<std::unique_ptr<test_support::ChildProcess>>& ps) const {
  std::vector<std::string> a;
  for (const auto& p : ps) a.push_back(p->address());
  return absl::StrJoin(a, ",");
}

bool Cluster::StartCoordinator() {
  std::vector<std::string> s1;
  for (const auto& p : stage1_) s1.push_back(p->address());
  s1.insert(s1.end(), extra_stage1_.begin(), extra_stage1_.end());
  std::vector<std::string> args{"coordinator",
                                "--host",
                                "127.0.0.1",
                                "--data",
                                data_dir(),
                                "--renderers",
                                Addresses(renderers_),
                                "--stage1",
                                absl::StrJoin(s1, ","),
                                "--stage2",
                                Addresses(stage2_),
                                "--grace-seconds",
                                "1"};
  args.insert(args.end(), options_.coordinator_flags.begin(), options_.coordinator_flags.end());
  coordinator_.reset();  // SIGKILL of the previous one, if any
  coordinator_ = std::make_unique<test_support::ChildProcess>(
      args, absl::StrCat(dir_, "/coordinator-", coordinator_starts_++, ".log"), options_.prefix);
  if (!coordinator_->AwaitListening(absl::Seconds(60))) {
    ADD_FAILURE() << "the coordinator did not start:\n" << coordinator_->Log();
    return false;
  }
  grpc::ChannelArguments channel_args;
  channel_args.SetMaxReceiveMessageSize(256 << 20);
  stub_ = v1::EditService::NewStub(grpc::CreateCustomChannel(
      coordinator_->address(), grpc::InsecureChannelCredentials(), channel_args));
  return true;
}

v1::EditService::Stub& Cluster::client() { return *stub_; }

v1::EditStatus GetStatus(v1::EditService::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::GetRequest request;
  request.set_edit_id(id);
  v1::GetResponse response;
  if (!stub.Get(&context, request, &response).ok()) return v1::EditStatus();
  return response.status();
}

bool IsTerminal(const v1::EditStatus& s) {
  return s.state() == v1::SUCCEEDED || s.state() == v1::FAILED || s.state() == v1::CANCELLED;
}

std::map<std::string, std::string> ResultFiles(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const char* name : {"localization.exr", "localization.png", "texture.png", "background.png",
                           "result.glb", "progress.png"}) {
    if (fs::exists(fs::path(dir) / name)) files[name] = Slurp(fs::path(dir) / name);
  }
  if (fs::exists(fs::path(dir) / "edit.json")) {
    nlohmann::json edit = nlohmann::json::parse(Slurp(fs::path(dir) / "edit.json"), nullptr, false);
    if (edit.is_object()) edit.erase("timings_seconds");
    files["edit.json"] = edit.dump(2);
  }
  return files;
}

}  // namespace pb::test
