// The distributed trainer as separate processes on loopback: scorer replicas per stage,
// renderers, a coordinator. An edit run through them gives the files of the same edit run in one
// process, also when a scorer replica, the renderer or the coordinator is SIGKILLed mid-edit;
// many edits run at once, Cancel stops one, bad specs are refused at Submit.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <condition_variable>
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "tests/distributed/cluster_util.h"
#include "tests/support/loopback.h"
#include "tests/support/prometheus_text.h"
#include "tests/support/raw_call.h"
#include "tests/support/replica_failover.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb::test {
namespace {

namespace fs = std::filesystem;
namespace v1 = paintbrush::v1;
using test_support::RunCommand;
using test_support::ScratchDir;

constexpr int kSteps = 60, kCheckpointEvery = 10;

std::string Binary() { return PB_BINARY_DIR "/paintbrush"; }

// The reference: the same edit in one process (`paintbrush edit`), made once.
class Distributed : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    reference_ = new ScratchDir();
    reference_->Write("tiny.json", TinyEditConfig(kSteps, kCheckpointEvery));
    int status = -1;
    const std::string out = RunCommand(absl::StrCat(Binary(), " edit --preset fast --config ", *reference_ / "tiny.json",
                                                    " --threads 1 --quiet --out ", *reference_ / "local"),
                                       &status);
    ASSERT_EQ(status, 0) << out;
  }
  static void TearDownTestSuite() {
    delete reference_;
    reference_ = nullptr;
  }

  static std::map<std::string, std::string> Reference() { return ResultFiles(*reference_ / "local"); }

  // Submits the reference edit through the gRPC API; returns its id.
  static std::string Submit(v1::EditService::Stub& stub, const std::string& config_json, const std::string& id = "") {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::SubmitRequest request;
    request.set_edit_id(id);
    request.mutable_spec()->set_config_json(config_json);
    v1::SubmitResponse response;
    const grpc::Status st = stub.Submit(&context, request, &response);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return response.status().edit_id();
  }

  // The reference config as `paintbrush submit` sends it (preset fast + file + --threads 1).
  std::string ReferenceConfigJson() {
    int status = -1;
    const std::string json = RunCommand(absl::StrCat(Binary(), " edit --preset fast --config ",
                                                     *reference_ / "tiny.json", " --threads 1 --print-config"),
                                        &status);
    EXPECT_EQ(status, 0) << json;
    return json;
  }

  void ExpectReferenceResult(const std::string& dir) {
    const auto want = Reference(), got = ResultFiles(dir);
    ASSERT_EQ(want.size(), 7u);
    for (const auto& [name, bytes] : want) {
      auto it = got.find(name);
      ASSERT_NE(it, got.end()) << name << " missing in " << dir;
      EXPECT_TRUE(it->second == bytes) << name << " differs from the in-process run";
    }
  }

  std::string EditDir(const Cluster& c, const std::string& id) { return c.data_dir() + "/edits/" + id; }

  static ScratchDir* reference_;
  ScratchDir dir_;
};

ScratchDir* Distributed::reference_ = nullptr;

TEST_F(Distributed, SubmitWaitWritesTheFilesOfTheInProcessEdit) {
  Cluster cluster(dir_.path(), {});
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string coordinator = cluster.coordinator().address();
  int status = -1;
  const std::string out =
      RunCommand(absl::StrCat(Binary(), " submit --coordinator ", coordinator, " --preset fast --config ",
                              *reference_ / "tiny.json", " --threads 1 --edit-id first --wait --quiet --out ",
                              dir_ / "remote"),
                 &status);
  ASSERT_EQ(status, 0) << out << cluster.coordinator().Log();
  EXPECT_NE(out.find("first succeeded: 60/60 steps"), std::string::npos) << out;
  ExpectReferenceResult(dir_ / "remote");

  // The other clients see it too: the listing, and watch / Get of an ended edit.
  const std::string list = RunCommand(absl::StrCat(Binary(), " edits --coordinator ", coordinator), &status);
  EXPECT_EQ(status, 0);
  EXPECT_NE(list.find("first"), std::string::npos) << list;
  EXPECT_NE(list.find("succeeded"), std::string::npos) << list;
  RunCommand(absl::StrCat(Binary(), " watch first --quiet --coordinator ", coordinator, " --out ", dir_ / "watched"),
             &status);
  EXPECT_EQ(status, 0);
  ExpectReferenceResult(dir_ / "watched");
  RunCommand(absl::StrCat(Binary(), " watch nosuch --quiet --coordinator ", coordinator), &status);
  EXPECT_EQ(status, 2);
}

// Any number of cascade stages: a coordinator given --stage1..--stage3 runs a three-stage edit
// over three scorer pools, with the files of the same edit in one process.
TEST_F(Distributed, ThreeStageCascadeEqualsTheInProcessEdit) {
  dir_.Write("three.json", TinyEditConfig(12, 6, 3));
  int status = -1;
  const std::string flags = absl::StrCat(" --preset fast --config ", dir_ / "three.json", " --threads 1");
  std::string out = RunCommand(absl::StrCat(Binary(), " edit", flags, " --quiet --out ", dir_ / "local"), &status);
  ASSERT_EQ(status, 0) << out;
  const std::string json = RunCommand(absl::StrCat(Binary(), " edit", flags, " --print-config"), &status);
  ASSERT_EQ(status, 0) << json;
  ASSERT_EQ(nlohmann::json::parse(json)["guidance"]["stage_resolutions"].size(), 3u);

  Cluster::Options options;
  options.stages = 3;
  options.replicas_per_stage = 1;
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  EXPECT_NE(cluster.coordinator().Log().find("stage 3: "), std::string::npos) << cluster.coordinator().Log();
  const std::string id = Submit(cluster.client(), json, "three");
  const v1::EditStatus done = AwaitStatus(cluster.client(), id, IsTerminal, absl::Minutes(5));
  ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.error() << cluster.coordinator().Log();
  for (int s = 1; s <= 3; ++s)
    EXPECT_GT(test_support::ScorerCallsServed(cluster.stage(s)[0]->metrics_port(), s), 0) << "stage " << s;
  const auto want = ResultFiles(dir_ / "local"), got = ResultFiles(EditDir(cluster, id));
  ASSERT_FALSE(want.empty());
  for (const auto& [name, bytes] : want) {
    const auto it = got.find(name);
    ASSERT_NE(it, got.end()) << name;
    EXPECT_TRUE(it->second == bytes) << name << " differs from the in-process run";
  }

  // A gap in the stage flags is refused before anything starts, naming the missing flag.
  out = RunCommand(absl::StrCat(Binary(), " coordinator --data ", dir_ / "gap", " --renderers 127.0.0.1:1 --stage1 ",
                                cluster.stage(1)[0]->address(), " --stage3 ", cluster.stage(3)[0]->address(), " 2>&1"),
                   &status);
  EXPECT_EQ(status, 2) << out;
  EXPECT_NE(out.find("--stage3 without --stage2"), std::string::npos) << out;
}

// The hash-grid encoding through the services: its keys and the chunk size reach the renderers
// in the config, and the files equal the in-process edit's.
TEST_F(Distributed, HashGridEditEqualsTheInProcessEdit) {
  nlohmann::json config = nlohmann::json::parse(TinyEditConfig(12, 6));
  for (const char* field : {"localization", "texture", "background"})
    config["fields"][field].update({{"encoding", "hashgrid"},
                                    {"hashgrid", {{"levels", 6}, {"log2_table_size", 12}, {"finest_resolution", 128},
                                                  {"width", 16}}}});
  config["render"]["chunk_points"] = 512;
  const std::string file = dir_.Write("hash.json", config.dump());
  int status = -1;
  std::string out = RunCommand(absl::StrCat(Binary(), " edit --preset fast --config ", file,
                                            " --threads 1 --quiet --out ", dir_ / "local"),
                               &status);
  ASSERT_EQ(status, 0) << out;
  Cluster cluster(dir_.path(), {});
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  out = RunCommand(absl::StrCat(Binary(), " submit --coordinator ", cluster.coordinator().address(),
                                " --preset fast --config ", file, " --threads 1 --wait --quiet --out ", dir_ / "remote"),
                   &status);
  ASSERT_EQ(status, 0) << out << cluster.coordinator().Log();
  const auto local = ResultFiles(dir_ / "local"), remote = ResultFiles(dir_ / "remote");
  ASSERT_EQ(local.size(), 7u);
  for (const auto& [name, bytes] : local) {
    auto it = remote.find(name);
    ASSERT_NE(it, remote.end()) << name;
    EXPECT_TRUE(it->second == bytes) << name << " differs from the in-process run";
  }
}

TEST_F(Distributed, WatchStreamsEveryStepUntilTheEditEnds) {
  Cluster cluster(dir_.path(), {});
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string id = Submit(cluster.client(), ReferenceConfigJson());
  grpc::ClientContext context;
  v1::WatchRequest request;
  request.set_edit_id(id);
  auto reader = cluster.client().Watch(&context, request);
  v1::EditStatus s;
  int last_step = -1, messages = 0;
  bool saw_eta = false;
  while (reader->Read(&s)) {
    ++messages;
    EXPECT_GE(s.step(), last_step);
    last_step = s.step();
    EXPECT_EQ(s.total_steps(), kSteps);
    if (s.state() == v1::RUNNING && s.step() > 0) {
      EXPECT_EQ(s.losses_size(), 2);
      saw_eta = saw_eta || s.eta_seconds() >= 0;
    }
  }
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_EQ(s.state(), v1::SUCCEEDED);
  EXPECT_EQ(last_step, kSteps);
  EXPECT_GT(messages, 10);
  EXPECT_TRUE(saw_eta);
  ExpectReferenceResult(EditDir(cluster, id));
}

TEST_F(Distributed, EditSurvivesScorerReplicaKills) {
  Cluster cluster(dir_.path(), {});
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string id = Submit(cluster.client(), ReferenceConfigJson());
  const v1::EditStatus mid = AwaitStatus(cluster.client(), id, [](const v1::EditStatus& s) {
    return s.step() >= 15 || IsTerminal(s);
  }, absl::Seconds(120));
  ASSERT_FALSE(IsTerminal(mid)) << "the edit ended before the fault";
  // The coordinator is held (SIGSTOP) around the kill, its calls to the victims still open, so
  // that what the survivors answer after it can be told from what they answered before.
  test_support::ChildProcess* const victims[] = {cluster.stage(1)[0].get(),
                                                 cluster.stage(2)[1].get()};
  test_support::ChildProcess* const survivors[] = {cluster.stage(1)[1].get(),
                                                   cluster.stage(2)[0].get()};
  cluster.coordinator().Signal(SIGSTOP);
  double at_kill[2];
  for (int s = 0; s < 2; ++s)
    at_kill[s] = test_support::KillScorerReplica(*victims[s], *survivors[s], s + 1, 0);
  cluster.coordinator().Signal(SIGCONT);
  const v1::EditStatus end = AwaitStatus(cluster.client(), id, IsTerminal, absl::Seconds(180));
  ASSERT_EQ(end.state(), v1::SUCCEEDED) << end.error() << cluster.coordinator().Log();
  ExpectReferenceResult(EditDir(cluster, id));
  // The rest of the edit, retries of the calls the victims held included, was served by the
  // other replica of each stage.
  for (int s = 0; s < 2; ++s)
    EXPECT_GT(test_support::ScorerCallsServed(survivors[s]->metrics_port(), s + 1), at_kill[s])
        << "stage " << s + 1 << ": the surviving replica served nothing after the kill";
}

TEST_F(Distributed, EditMovesToAnotherRendererWhenItsRendererIsKilled) {
  Cluster::Options options;
  options.renderers = 2;
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string id = Submit(cluster.client(), ReferenceConfigJson());
  const v1::EditStatus mid = AwaitStatus(cluster.client(), id, [](const v1::EditStatus& s) {
    return s.step() >= 15 || IsTerminal(s);
  }, absl::Seconds(120));
  ASSERT_FALSE(IsTerminal(mid)) << "the edit ended before the fault";
  int victim = -1;
  for (int r = 0; r < 2; ++r)
    if (cluster.renderers()[r]->address() == mid.renderer()) victim = r;
  ASSERT_GE(victim, 0) << "edit runs on " << mid.renderer();
  test_support::ChildProcess& survivor = *cluster.renderers()[1 - victim];
  // The renderers' own counts, not only the coordinator's word: the edit had not been opened on
  // the other renderer before the kill, and was opened and rendered there after it.
  const auto calls = [&survivor](const char* method) {
    return std::max(0.0, test_support::ScrapeMetric(survivor.metrics_port(),
                                                    "paintbrush_renderer_requests_total",
                                                    {{"method", method}, {"code", "OK"}}));
  };
  EXPECT_EQ(calls("Open"), 0);
  EXPECT_GT(test_support::ScrapeMetric(cluster.renderers()[victim]->metrics_port(),
                                       "paintbrush_renderer_requests_total",
                                       {{"method", "Render"}, {"code", "OK"}}),
            0);
  const double renders_before = calls("Render");
  cluster.renderers()[victim]->Signal(SIGKILL);
  EXPECT_EQ(cluster.renderers()[victim]->AwaitExit(absl::Seconds(60)),
            test_support::ProcessEnd::Killed(SIGKILL));
  const v1::EditStatus end = AwaitStatus(cluster.client(), id, IsTerminal, absl::Seconds(180));
  ASSERT_EQ(end.state(), v1::SUCCEEDED) << end.error() << cluster.coordinator().Log();
  EXPECT_EQ(end.renderer(), survivor.address());
  EXPECT_GE(end.attempts(), 2);
  EXPECT_GE(calls("Open"), 1);
  EXPECT_GT(calls("Render"), renders_before);
  ExpectReferenceResult(EditDir(cluster, id));
}

TEST_F(Distributed, KilledCoordinatorResumesItsEditsOnRestart) {
  // A fixed port, so the restarted coordinator is where the waiting client left it; held by
  // the test throughout, so nothing else takes it between the kill and the restart.
  const test_support::ReservedPort port;
  ASSERT_GT(port.port(), 0);
  Cluster::Options options;
  options.coordinator_flags = {"--port", std::to_string(port.port())};
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string running = "running";
  // The user's side: `paintbrush submit --wait --out`, which must ride out the restart.
  int submit_status = -1;
  std::string submit_output;
  std::thread submit([&] {
    submit_output = RunCommand(
        absl::StrCat(Binary(), " submit --coordinator ", cluster.coordinator().address(), " --preset fast --config ",
                     *reference_ / "tiny.json", " --threads 1 --edit-id ", running, " --wait --quiet --out ",
                     dir_ / "waited"),
        &submit_status);
  });
  // Past its second checkpoint, so the restart resumes rather than starts over.
  const v1::EditStatus mid = AwaitStatus(cluster.client(), running, [](const v1::EditStatus& s) {
    return s.step() >= 2 * kCheckpointEvery + 3 || IsTerminal(s);
  }, absl::Seconds(120));
  EXPECT_FALSE(IsTerminal(mid)) << "the edit ended before the fault";
  cluster.coordinator().Signal(SIGKILL);
  EXPECT_EQ(cluster.coordinator().AwaitExit(absl::Seconds(30)),
            test_support::ProcessEnd::Killed(SIGKILL));
  const bool restarted = cluster.StartCoordinator();
  submit.join();
  ASSERT_TRUE(restarted);
  EXPECT_NE(cluster.coordinator().Log().find("resuming 1 unfinished edits"), std::string::npos)
      << cluster.coordinator().Log();
  const v1::EditStatus end = AwaitStatus(cluster.client(), running, IsTerminal, absl::Seconds(180));
  ASSERT_EQ(end.state(), v1::SUCCEEDED) << end.error() << cluster.coordinator().Log();
  EXPECT_EQ(end.attempts(), 2);
  ExpectReferenceResult(EditDir(cluster, running));
  EXPECT_EQ(submit_status, 0) << submit_output;
  ExpectReferenceResult(dir_ / "waited");
}

// A host cut off by the network (not a dead process: no RST, calls just hang) must cost
// deadlines and retries on the other replica, not the edit. The stage-1 replica lives in its own
// network namespace behind a veth pair whose link goes down mid-edit and comes back.
TEST_F(Distributed, EditSurvivesANetworkCutToOneScorerHost) {
  const std::string tag = std::to_string(getpid() % 100000);
  const std::string ns = "pbns" + tag, host_if = "pbh" + tag, ns_if = "pbn" + tag;
  const std::string subnet = absl::StrCat("10.213.", getpid() % 250, ".");
  int status = -1;
  const std::string setup = RunCommand(
      absl::StrCat("ip netns add ", ns, " && ip link add ", host_if, " type veth peer name ", ns_if, " && ip link set ",
                   ns_if, " netns ", ns, " && ip addr add ", subnet, "1/30 dev ", host_if, " && ip link set ", host_if,
                   " up && ip netns exec ", ns, " ip addr add ", subnet, "2/30 dev ", ns_if, " && ip netns exec ", ns,
                   " ip link set ", ns_if, " up && ip netns exec ", ns, " ip link set lo up"),
      &status);
  struct Cleanup {
    std::string ns, host_if;
    ~Cleanup() {
      int ignored;
      RunCommand("ip link del " + host_if + " 2>/dev/null; ip netns del " + ns + " 2>/dev/null", &ignored);
    }
  } cleanup{ns, host_if};
  if (status != 0) GTEST_SKIP() << "needs root and iproute2 network namespaces: " << setup;

  test_support::ChildProcess remote({"scorer", "--host", subnet + "2", "--stage", "1", "--resolution", "16"},
                        dir_ / "stage1-netns.log", {"ip", "netns", "exec", ns});
  ASSERT_TRUE(remote.AwaitListening(absl::Seconds(60))) << remote.Log();
  Cluster::Options options;
  options.replicas_per_stage = 1;
  // Short attempt deadlines: a call stuck on the cut link is retried on the loopback replica.
  options.coordinator_flags = {"--score-timeout-ms", "1500", "--score-attempts", "8", "--keepalive-seconds", "10"};
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  cluster.AddStage1Address(remote.address());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string id = Submit(cluster.client(), ReferenceConfigJson());
  const v1::EditStatus mid = AwaitStatus(cluster.client(), id, [](const v1::EditStatus& s) {
    return s.step() >= 15 || IsTerminal(s);
  }, absl::Seconds(120));
  ASSERT_FALSE(IsTerminal(mid)) << "the edit ended before the fault";
  const int metrics = cluster.coordinator().metrics_port();
  const std::map<std::string, std::string> stage1 = {{"stage", "1"}};
  const double retries_before = std::max(
      0.0,
      test_support::ScrapeMetric(metrics, "paintbrush_coordinator_stage_retries_total", stage1));
  const int loopback = cluster.stage(1)[0]->metrics_port();
  const double loopback_before = test_support::ScorerCallsServed(loopback, 1);
  RunCommand("ip link set " + host_if + " down", &status);
  ASSERT_EQ(status, 0);
  // While the link is down: a call stuck on it runs into its deadline and is retried, and the
  // edit then goes on (each step that picks the cut replica waits out one deadline).
  const double retried = test_support::AwaitMetric(
      metrics, "paintbrush_coordinator_stage_retries_total", stage1,
      [&](double n) { return n > retries_before; }, absl::Seconds(120));
  const int at_retry = GetStatus(cluster.client(), id).step();
  const v1::EditStatus during = AwaitStatus(
      cluster.client(), id,
      [&](const v1::EditStatus& s) { return s.step() >= at_retry + 2 || IsTerminal(s); },
      absl::Seconds(120));
  const double loopback_during = test_support::ScorerCallsServed(loopback, 1);
  RunCommand("ip link set " + host_if + " up", &status);
  ASSERT_EQ(status, 0);
  EXPECT_GT(retried, retries_before) << "no stage-1 call was retried while the link was down";
  EXPECT_GE(during.step(), at_retry + 2) << "the edit stalled while the link was down";
  EXPECT_GT(loopback_during, loopback_before)
      << "the loopback replica served nothing during the cut";
  const v1::EditStatus end = AwaitStatus(cluster.client(), id, IsTerminal, absl::Seconds(300));
  ASSERT_EQ(end.state(), v1::SUCCEEDED) << end.error() << cluster.coordinator().Log();
  ExpectReferenceResult(EditDir(cluster, id));
  // The cut cost retries on stage 1, and they were counted.
  EXPECT_GT(
      test_support::ScrapeMetric(metrics, "paintbrush_coordinator_stage_retries_total", stage1), 0);
}

TEST_F(Distributed, EightEditsAtOnceAndCancellingOneLeavesTheOthers) {
  Cluster::Options options;
  options.renderers = 2;
  options.coordinator_flags = {"--max-running", "8"};
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string config = ReferenceConfigJson();
  std::vector<std::string> ids;
  for (int i = 0; i < 8; ++i) {
    // Same edit, other seeds (edit 0 is the reference itself).
    std::string c = config;
    const size_t at = c.find("\"seed\": 0");
    ASSERT_NE(at, std::string::npos);
    c.replace(at, 9, absl::StrCat("\"seed\": ", i));
    ids.push_back(Submit(cluster.client(), c, absl::StrCat("many-", i)));
  }
  const v1::EditStatus mid = AwaitStatus(cluster.client(), ids[3], [](const v1::EditStatus& s) {
    return s.step() >= 5 || IsTerminal(s);
  }, absl::Seconds(120));
  ASSERT_FALSE(IsTerminal(mid));
  {
    grpc::ClientContext context;
    v1::CancelRequest request;
    request.set_edit_id(ids[3]);
    v1::CancelResponse response;
    ASSERT_TRUE(cluster.client().Cancel(&context, request, &response).ok());
  }
  for (int i = 0; i < 8; ++i) {
    const v1::EditStatus end = AwaitStatus(cluster.client(), ids[i], IsTerminal, absl::Seconds(300));
    if (i == 3) {
      EXPECT_EQ(end.state(), v1::CANCELLED);
      EXPECT_LT(end.step(), kSteps);
      EXPECT_FALSE(fs::exists(EditDir(cluster, ids[i]) + "/edit.json"));
    } else {
      EXPECT_EQ(end.state(), v1::SUCCEEDED) << ids[i] << ": " << end.error();
      EXPECT_EQ(end.step(), kSteps);
      EXPECT_TRUE(fs::exists(EditDir(cluster, ids[i]) + "/result.glb"));
    }
  }
  ExpectReferenceResult(EditDir(cluster, ids[0]));
  // Different seeds, different results: the edits did not share state.
  EXPECT_NE(ResultFiles(EditDir(cluster, ids[1]))["texture.png"], ResultFiles(EditDir(cluster, ids[0]))["texture.png"]);

  // List pages through all of them, newest first, and filters by state.
  std::vector<std::string> listed;
  v1::ListRequest request;
  request.set_page_size(3);
  while (true) {
    grpc::ClientContext context;
    v1::ListResponse response;
    ASSERT_TRUE(cluster.client().List(&context, request, &response).ok());
    for (const auto& e : response.edits()) listed.push_back(e.edit_id());
    if (response.next_page_token().empty()) break;
    request.set_page_token(response.next_page_token());
  }
  EXPECT_EQ(listed, std::vector<std::string>(ids.rbegin(), ids.rend()));
  grpc::ClientContext context;
  v1::ListRequest cancelled;
  cancelled.set_state(v1::CANCELLED);
  v1::ListResponse response;
  ASSERT_TRUE(cluster.client().List(&context, cancelled, &response).ok());
  ASSERT_EQ(response.edits_size(), 1);
  EXPECT_EQ(response.edits(0).edit_id(), ids[3]);
}

// A Watch of one edit read to its end on a thread of its own (deadline 120 s, so a stream
// that never ends fails the test rather than hanging it).
class Watcher {
 public:
  Watcher(v1::EditService::Stub& stub, const std::string& id) {
    context_.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    thread_ = std::thread([this, &stub, id] {
      v1::WatchRequest request;
      request.set_edit_id(id);
      auto reader = stub.Watch(&context_, request);
      for (v1::EditStatus s; reader->Read(&s);) {
        std::lock_guard<std::mutex> lock(mutex_);
        seen_.push_back(s);
        changed_.notify_all();
      }
      const grpc::Status status = reader->Finish();
      std::lock_guard<std::mutex> lock(mutex_);
      status_ = status;
      ended_ = true;
      changed_.notify_all();
    });
  }
  ~Watcher() {
    context_.TryCancel();
    thread_.join();
  }
  // Waits for the first message; false after `timeout`.
  bool AwaitFirst(absl::Duration timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, absl::ToChronoSeconds(timeout), [&] { return !seen_.empty(); });
  }
  // Waits for the stream's end; false after `timeout`.
  bool AwaitEnd(absl::Duration timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, absl::ToChronoSeconds(timeout), [&] { return ended_; });
  }
  std::vector<v1::EditStatus> seen() {
    std::lock_guard<std::mutex> lock(mutex_);
    return seen_;
  }
  grpc::Status status() {
    std::lock_guard<std::mutex> lock(mutex_);
    return status_;
  }

 private:
  grpc::ClientContext context_;
  std::thread thread_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::vector<v1::EditStatus> seen_;
  grpc::Status status_;
  bool ended_ = false;
};

// Cancel while clients are in Watch: each stream ends by itself, its last message the edit's
// final view (CANCELLED), for an edit that was running and for one still queued behind it.
TEST_F(Distributed, CancelEndsTheWatchesOfTheEditWithTheCancelledView) {
  Cluster::Options options;
  options.replicas_per_stage = 1;
  options.coordinator_flags = {"--max-running", "1"};
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  constexpr int kLong = 1000;  // far more steps than the test waits for
  Submit(cluster.client(), TinyEditConfig(kLong, 0), "running");
  Submit(cluster.client(), TinyEditConfig(kLong, 0), "queued");
  const v1::EditStatus mid = AwaitStatus(
      cluster.client(), "running",
      [](const v1::EditStatus& s) { return s.step() >= 2 || IsTerminal(s); }, absl::Seconds(120));
  ASSERT_EQ(mid.state(), v1::RUNNING);
  Watcher running(cluster.client(), "running"), queued(cluster.client(), "queued");
  ASSERT_TRUE(running.AwaitFirst(absl::Seconds(60)));
  ASSERT_TRUE(queued.AwaitFirst(absl::Seconds(60)));
  EXPECT_EQ(running.seen().front().state(), v1::RUNNING);
  EXPECT_EQ(queued.seen().front().state(), v1::QUEUED);

  for (const char* id : {"queued", "running"}) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::CancelRequest request;
    request.set_edit_id(id);
    v1::CancelResponse response;
    const grpc::Status cancelled = cluster.client().Cancel(&context, request, &response);
    ASSERT_TRUE(cancelled.ok()) << id << ": " << cancelled.error_message();
  }
  for (Watcher* watcher : {&queued, &running}) {
    ASSERT_TRUE(watcher->AwaitEnd(absl::Seconds(110))) << "a Watch did not end after Cancel";
    EXPECT_TRUE(watcher->status().ok()) << watcher->status().error_message();
    const std::vector<v1::EditStatus> seen = watcher->seen();
    EXPECT_EQ(seen.back().state(), v1::CANCELLED) << seen.back().edit_id();
    EXPECT_LT(seen.back().step(), kLong);
    for (size_t i = 0; i + 1 < seen.size(); ++i)
      EXPECT_FALSE(IsTerminal(seen[i]))
          << seen.back().edit_id() << ": an end before the last message";
  }
  EXPECT_EQ(queued.seen().back().step(), 0);
  EXPECT_GE(running.seen().back().step(), mid.step());
  // Get agrees with the streams' last word.
  EXPECT_EQ(GetStatus(cluster.client(), "running").state(), v1::CANCELLED);
  EXPECT_EQ(GetStatus(cluster.client(), "queued").state(), v1::CANCELLED);
}

// An independent client (Python grpcio, messages generated from the .proto files at run time)
// submits an uploaded mesh, watches, fetches the files and lists the edits.
TEST_F(Distributed, PythonGrpcClientDrivesTheEditService) {
  Cluster::Options options;
  options.replicas_per_stage = 1;
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string config = dir_.Write("tiny.json", TinyEditConfig(12, 4));
  int status = -1;
  const std::string out =
      RunCommand(absl::StrCat("/usr/bin/python3 " PB_SOURCE_DIR "/tests/distributed/python_edit_client.py --target ",
                              cluster.coordinator().address(), " --proto-root " PB_SOURCE_DIR "/proto --config ", config),
                 &status);
  ASSERT_EQ(status, 0) << out;
  const nlohmann::json seen = nlohmann::json::parse(out.substr(out.find('{')), nullptr, false);
  ASSERT_TRUE(seen.is_object()) << out;
  EXPECT_EQ(seen["submitted"], "from-python");
  EXPECT_EQ(seen["state"], "SUCCEEDED");
  EXPECT_EQ(seen["watch_last_state"], "SUCCEEDED");
  const std::vector<int> steps = seen["watch_steps"];
  ASSERT_FALSE(steps.empty());
  EXPECT_TRUE(std::is_sorted(steps.begin(), steps.end()));
  EXPECT_EQ(steps.back(), 12);
  EXPECT_EQ(seen["glb_magic"], "glTF");
  for (const char* name : {"localization.exr", "texture.png", "result.glb", "edit.json"})
    EXPECT_GT(seen["files"].value(name, 0), 0) << name;
  EXPECT_EQ(seen["files"]["result.glb"].get<int64_t>(),
            int64_t(fs::file_size(EditDir(cluster, "from-python") + "/result.glb")));
  EXPECT_EQ(seen["listed"], nlohmann::json::array({"from-python"}));
  EXPECT_EQ(seen["missing"], "NOT_FOUND");
  EXPECT_EQ(seen["bad_submit"], "INVALID_ARGUMENT");
  EXPECT_NE(seen["bad_submit_message"].get<std::string>().find("stepz"), std::string::npos);
}

// A long-running coordinator keeps only the newest ended edits in memory; older ones are
// answered from the job store, and Watch of one ends at once with its final state.
TEST_F(Distributed, EndedEditsBeyondTheKeptViewsAreAnsweredFromTheStore) {
  Cluster::Options options;
  options.replicas_per_stage = 1;
  options.coordinator_flags = {"--keep-ended-views", "1", "--max-running", "1"};
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string config = TinyEditConfig(3, 0);
  for (const char* id : {"old-1", "old-2", "old-3", "old-4"}) {
    Submit(cluster.client(), config, id);
    ASSERT_EQ(AwaitStatus(cluster.client(), id, IsTerminal, absl::Seconds(120)).state(), v1::SUCCEEDED);
  }
  const v1::EditStatus first = GetStatus(cluster.client(), "old-1");
  EXPECT_EQ(first.state(), v1::SUCCEEDED);
  EXPECT_EQ(first.step(), 3);
  EXPECT_EQ(first.total_steps(), 3);
  EXPECT_EQ(first.prompt(), "a 3d render of a gray creature with blue tail");
  // The step rate lives only in memory: the newest ended edit still has it, the evicted one not.
  EXPECT_EQ(first.steps_per_second(), 0);
  EXPECT_GT(GetStatus(cluster.client(), "old-4").steps_per_second(), 0);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::WatchRequest request;
  request.set_edit_id("old-1");
  auto reader = cluster.client().Watch(&context, request);
  v1::EditStatus s;
  int messages = 0;
  while (reader->Read(&s)) ++messages;
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_EQ(messages, 1);
  EXPECT_EQ(s.state(), v1::SUCCEEDED);
  // Its files are still served, and resubmitting it is still recognised.
  grpc::ClientContext get_context;
  v1::GetRequest get;
  get.set_edit_id("old-1");
  get.set_include_files(true);
  v1::GetResponse got;
  ASSERT_TRUE(cluster.client().Get(&get_context, get, &got).ok());
  EXPECT_EQ(got.files_size(), 7);
  EXPECT_EQ(Submit(cluster.client(), config, "old-1"), "old-1");
}

TEST_F(Distributed, BadSpecsAreRefusedAtSubmitAndLeaveNothing) {
  Cluster::Options options;
  options.replicas_per_stage = 1;
  options.coordinator_flags = {"--max-steps", "1000"};
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string good = ReferenceConfigJson();
  auto submit = [&](const std::string& config, const std::string& mesh, const std::string& mesh_name,
                    const std::string& id, const std::string& output_name = "") {
    grpc::ClientContext context;
    v1::SubmitRequest request;
    request.set_edit_id(id);
    request.set_output_name(output_name);
    request.mutable_spec()->set_config_json(config);
    request.mutable_spec()->set_mesh(mesh);
    request.mutable_spec()->set_mesh_name(mesh_name);
    v1::SubmitResponse response;
    return cluster.client().Submit(&context, request, &response);
  };
  struct Case {
    std::string config, mesh, mesh_name, id, output_name, want;
  };
  const std::string tiny = TinyEditConfig(10, 5);
  const std::vector<Case> cases = {
      {R"({"stepz": 3})", "", "", "", "", "stepz"},
      {R"({"steps": "many"})", "", "", "", "", "steps"},
      {"{not json", "", "", "", "", "spec.config_json"},
      {R"({"steps": 5000, "guidance": {"stage_resolutions": [16, 32]}})", "", "", "", "", "limit of 1000"},
      {tiny, "v 0 0 0\nv 1 0 0\nf 1 2 7\n", "bad.obj", "", "", "bad.obj"},
      {tiny, "glTF garbage", "thing.glb", "", "", "thing.glb"},
      // An upload reads nothing but itself (the message names no path of the coordinator's).
      {tiny, R"({"asset":{"version":"2.0"},"buffers":[{"byteLength":5,"uri":"../../../etc/hostname"}]})",
       "evil.gltf", "", "", "spec.mesh: evil.gltf: buffers[0].uri \"../../../etc/hostname\": an uploaded mesh must be self-contained"},
      {tiny, "v 0 0 0\n", "mesh.stl", "", "", "mesh_name"},
      {R"({"steps": 10, "mesh": "/etc/passwd", "guidance": {"stage_resolutions": [16, 32]}})", "", "", "", "", "/etc/passwd"},
      {R"({"steps": 10})", "", "", "", "", "stage_resolutions[0] = 64"},
      {tiny, "", "", "Bad_Id", "", "edit_id"},
      {tiny, "", "", "", "../../escape", "output_name"},
      {tiny, "", "", "", "/abs/path", "output_name"},
  };
  for (const Case& c : cases) {
    const grpc::Status st = submit(c.config, c.mesh, c.mesh_name, c.id, c.output_name);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.want << ": " << st.error_message();
    EXPECT_NE(st.error_message().find(c.want), std::string::npos) << st.error_message();
  }
  // Bytes that are no SubmitRequest: INVALID_ARGUMENT naming the method, not a bare INTERNAL.
  const grpc::Status garbage = test_support::RawUnaryCall(
      grpc::CreateChannel(cluster.coordinator().address(), grpc::InsecureChannelCredentials()),
      "/paintbrush.v1.EditService/Submit", "\x0a\xff\xff\xff\xff\x0f garbage");
  EXPECT_EQ(garbage.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << garbage.error_message();
  EXPECT_NE(garbage.error_message().find("/paintbrush.v1.EditService/Submit"), std::string::npos);
  // Nothing was kept of them.
  EXPECT_TRUE(fs::is_empty(cluster.data_dir() + "/edits"));

  // A retried Submit returns the same edit; another spec under that id is refused.
  ASSERT_TRUE(submit(tiny, "", "", "same").ok());
  ASSERT_TRUE(submit(tiny, "", "", "same").ok());
  EXPECT_EQ(submit(TinyEditConfig(11, 5), "", "", "same").error_code(), grpc::StatusCode::ALREADY_EXISTS);
  // An uploaded mesh is accepted and the results also land in the named output folder.
  const std::string cube = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
                           "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\n"
                           "f 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
  ASSERT_TRUE(submit(tiny, cube, "cube.obj", "upload", "team/cube-1").ok());
  const v1::EditStatus end = AwaitStatus(cluster.client(), "upload", IsTerminal, absl::Seconds(120));
  EXPECT_EQ(end.state(), v1::SUCCEEDED) << end.error();
  EXPECT_TRUE(fs::exists(cluster.data_dir() + "/outputs/team/cube-1/result.glb"));
  EXPECT_EQ(AwaitStatus(cluster.client(), "same", IsTerminal, absl::Seconds(120)).state(), v1::SUCCEEDED);
}

// A renderer that can never hold the edit (over its whole memory budget) refuses it for good:
// the coordinator fails the edit on its first attempt instead of retrying it, and keeps serving.
TEST_F(Distributed, AnEditOverEveryRenderersBudgetFailsOnceNotRetried) {
  Cluster::Options options;
  options.replicas_per_stage = 1;
  options.renderer_flags = {"--memory-budget-mb", "1"};
  Cluster cluster(dir_.path(), options);
  ASSERT_TRUE(cluster.ok());
  ASSERT_TRUE(cluster.StartCoordinator());
  const std::string id = Submit(cluster.client(), ReferenceConfigJson());
  const v1::EditStatus end = AwaitStatus(cluster.client(), id, IsTerminal, absl::Seconds(60));
  EXPECT_EQ(end.state(), v1::FAILED) << end.error();
  EXPECT_EQ(end.attempts(), 1) << end.error();
  EXPECT_NE(end.error().find("whole memory budget"), std::string::npos) << end.error();
  // The coordinator still answers, and the renderer holds nothing.
  EXPECT_EQ(GetStatus(cluster.client(), id).state(), v1::FAILED);
}

}  // namespace
}  // namespace pb::test
