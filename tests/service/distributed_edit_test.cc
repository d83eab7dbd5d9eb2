// One edit run in-process and against remote scorer processes (two replicas per stage) gives
// the same output files, also when a replica is SIGKILLed mid-edit: scoring is a pure function
// of the request, so the client's retry on the other replica returns the same residual.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_join.h"
#include "tests/service/service_test_util.h"
#include "tests/support/child_process.h"
#include "tests/support/prometheus_text.h"
#include "tests/support/replica_failover.h"
#include "tests/support/run_command.h"

extern char** environ;

namespace pb::test {
namespace {

namespace fs = std::filesystem;

const char* kOutputs[] = {"localization.exr", "localization.png", "texture.png",
                          "background.png",   "result.glb",       "progress.png"};

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class DistributedEdit : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("pb_distributed_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    std::ofstream(dir_ / "tiny.json")
        << R"({"steps": 10, "views": 2, "checkpoint_every": 5, "snapshots": 2,
      "export": {"resolution": 64}, "mesh": "builtin:creature?seed=4",
      "guidance": {"stage_resolutions": [16, 32]},
      "fields": {"localization": {"width": 16, "fourier_features": 16},
                 "texture": {"width": 16, "fourier_features": 16},
                 "background": {"width": 16, "fourier_features": 16}}})";
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::vector<std::string> EditArgs(const std::string& out) const {
    return {PB_BINARY_DIR "/paintbrush",
            "edit",
            "--preset",
            "fast",
            "--config",
            (dir_ / "tiny.json").string(),
            "--out",
            (dir_ / out).string(),
            "--quiet",
            "--threads",
            "1"};
  }

  // Starts `argv`; returns the pid.
  static pid_t Spawn(const std::vector<std::string>& argv) {
    std::vector<char*> cargv;
    for (const std::string& a : argv) cargv.push_back(const_cast<char*>(a.c_str()));
    cargv.push_back(nullptr);
    pid_t pid = -1;
    EXPECT_EQ(posix_spawn(&pid, cargv[0], nullptr, nullptr, cargv.data(), environ), 0);
    return pid;
  }
  static int WaitExit(pid_t pid) {
    int status = 0;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

  void ExpectSameOutputs(const std::string& a, const std::string& b) {
    for (const char* name : kOutputs) {
      const std::string fa = Slurp(dir_ / a / name), fb = Slurp(dir_ / b / name);
      ASSERT_FALSE(fa.empty()) << a << "/" << name;
      EXPECT_TRUE(fa == fb) << name << " differs between " << a << " and " << b;
    }
  }

  fs::path dir_;
};

TEST_F(DistributedEdit, RemoteScorersGiveTheLocalResultAndSurviveAReplicaKill) {
  std::vector<std::unique_ptr<test_support::ChildProcess>> s1, s2;
  for (int r = 0; r < 2; ++r) {
    s1.push_back(std::make_unique<test_support::ChildProcess>(
        LoopbackScorerArgs({"--stage", "1", "--backend", "mock", "--resolution", "16"})));
    s2.push_back(std::make_unique<test_support::ChildProcess>(LoopbackScorerArgs(
        {"--stage", "2", "--backend", "mock", "--resolution", "32", "--lower-resolution", "16"})));
  }
  for (auto* pool : {&s1, &s2})
    for (auto& p : *pool) ASSERT_TRUE(p->AwaitListening(absl::Seconds(60)));
  const std::string addrs1 = s1[0]->address() + "," + s1[1]->address();
  const std::string addrs2 = s2[0]->address() + "," + s2[1]->address();

  std::vector<std::string> local = EditArgs("local");
  local.insert(local.end(), {"--scorer", "mock"});
  ASSERT_EQ(WaitExit(Spawn(local)), 0);

  std::vector<std::string> remote = EditArgs("remote");
  remote.insert(remote.end(), {"--scorer", "grpc", "--stage1", addrs1, "--stage2", addrs2});
  ASSERT_EQ(WaitExit(Spawn(remote)), 0);
  ExpectSameOutputs("local", "remote");

  // Kill one replica of each stage once the edit has checkpointed half way. The edit is held
  // (SIGSTOP) around the kill, calls to the victims still open, so that what the survivors
  // answer after it can be told from what they answered before.
  test_support::ChildProcess* const victims[] = {s1[0].get(), s2[1].get()};
  test_support::ChildProcess* const survivors[] = {s1[1].get(), s2[0].get()};
  const auto served = [](const test_support::ChildProcess* scorer, int stage) {
    return test_support::ScorerCallsServed(scorer->metrics_port(), stage);
  };
  double before_edit[2];
  for (int s = 0; s < 2; ++s) before_edit[s] = served(victims[s], s + 1);
  std::vector<std::string> faulty = EditArgs("faulty");
  faulty.insert(faulty.end(), {"--scorer", "grpc", "--stage1", addrs1, "--stage2", addrs2});
  const pid_t edit = Spawn(faulty);
  absl::Cleanup resume = [edit] { kill(edit, SIGCONT); };
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (!fs::exists(dir_ / "faulty" / "checkpoint" / "state.json") &&
         std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_EQ(kill(edit, SIGSTOP), 0);
  ASSERT_FALSE(fs::exists(dir_ / "faulty" / "edit.json")) << "the edit ended before the fault";
  double at_kill[2];
  for (int s = 0; s < 2; ++s)
    at_kill[s] = test_support::KillScorerReplica(*victims[s], *survivors[s], s + 1, before_edit[s]);
  std::move(resume).Invoke();
  ASSERT_EQ(WaitExit(edit), 0);
  ExpectSameOutputs("local", "faulty");
  // The rest of the edit, retries of the calls the victims held included, was served by the
  // other replica of each stage.
  for (int s = 0; s < 2; ++s)
    EXPECT_GT(served(survivors[s], s + 1), at_kill[s])
        << "stage " << s + 1 << ": the surviving replica served nothing after the kill";
}

TEST_F(DistributedEdit, UnreachableOrWrongStageScorersAreClearErrors) {
  test_support::ChildProcess stage2(LoopbackScorerArgs(
      {"--stage", "2", "--backend", "mock", "--resolution", "32", "--lower-resolution", "16"}));
  ASSERT_TRUE(stage2.AwaitListening(absl::Seconds(60)));
  std::vector<std::string> wrong = EditArgs("wrong");
  wrong.insert(wrong.end(),
               {"--scorer", "grpc", "--stage1", stage2.address(), "--stage2", stage2.address()});
  int status = -1;
  const std::string r = test_support::RunCommand(absl::StrJoin(wrong, " "), &status);
  EXPECT_NE(status, 0);
  EXPECT_NE(r.find("serves stage 2"), std::string::npos) << r;

  std::vector<std::string> missing = EditArgs("missing");
  missing.insert(missing.end(), {"--scorer", "grpc", "--stage1", stage2.address()});
  const std::string m = test_support::RunCommand(absl::StrJoin(missing, " "), &status);
  EXPECT_EQ(status, 2);
  EXPECT_NE(m.find("stage_addresses"), std::string::npos) << m;
}

}  // namespace
}  // namespace pb::test
