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

std::string TinyEditConfig(int steps, int checkpoint_every, int stages) {
  std::vector<std::string> resolutions, lambdas;
  for (int s = 0; s < stages; ++s) {
    resolutions.push_back(absl::StrCat(16 << s));
    lambdas.push_back(s == 0 ? "[1, 1]" : "[0, 0.8]");
  }
  // Two stages keep the preset's lambdas, so the config equals what older tests submitted.
  const std::string ramps = stages == 2 ? "" : absl::StrCat(R"(, "lambdas": [)", absl::StrJoin(lambdas, ", "), "]");
  return absl::StrCat(
      R"({"steps": )", steps, R"(, "views": 2, "checkpoint_every": )", checkpoint_every,
      R"(, "snapshots": 2, "export": {"resolution": 64}, "mesh": "builtin:creature?seed=4",
      "guidance": {"stage_resolutions": [)", absl::StrJoin(resolutions, ", "), "]", ramps, R"(},
      "fields": {"localization": {"width": 16, "fourier_features": 16},
                 "texture": {"width": 16, "fourier_features": 16},
                 "background": {"width": 16, "fourier_features": 16}}})");
}

Cluster::Cluster(const std::string& dir, const Options& options) : dir_(dir), options_(options) {
  stages_.resize(size_t(options.stages));
  for (int s = 1; s <= options.stages; ++s)
    for (int r = 0; r < options.replicas_per_stage; ++r) {
      std::vector<std::string> args{"scorer", "--host", "127.0.0.1", "--stage", absl::StrCat(s), "--resolution",
                                    absl::StrCat(16 << (s - 1))};
      if (s > 1) args.insert(args.end(), {"--lower-resolution", absl::StrCat(16 << (s - 2))});
      stages_[size_t(s - 1)].push_back(std::make_unique<test_support::ChildProcess>(
          args, absl::StrCat(dir, "/stage", s, "-", r, ".log"), options.prefix));
    }
  for (int r = 0; r < options.renderers; ++r)
  {
    std::vector<std::string> args{"renderer", "--host", "127.0.0.1", "--grace-seconds", "1"};
    args.insert(args.end(), options.renderer_flags.begin(), options.renderer_flags.end());
    renderers_.push_back(
        std::make_unique<test_support::ChildProcess>(args, absl::StrCat(dir, "/renderer-", r, ".log"), options.prefix));
  }
  std::vector<std::vector<std::unique_ptr<test_support::ChildProcess>>*> groups{&renderers_};
  for (auto& stage : stages_) groups.push_back(&stage);
  for (auto* group : groups)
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
  std::vector<std::string> args{"coordinator", "--host", "127.0.0.1", "--data", data_dir(),
                                "--renderers", Addresses(renderers_), "--grace-seconds", "1"};
  for (size_t s = 0; s < stages_.size(); ++s) {
    std::vector<std::string> addresses;
    for (const auto& p : stages_[s]) addresses.push_back(p->address());
    if (s == 0) addresses.insert(addresses.end(), extra_stage1_.begin(), extra_stage1_.end());
    args.insert(args.end(), {absl::StrCat("--stage", s + 1), absl::StrJoin(addresses, ",")});
  }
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
