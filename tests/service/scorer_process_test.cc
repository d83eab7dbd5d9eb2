// The real `paintbrush scorer` process: graceful drain on SIGTERM, an independent Python
// client, and promtool on its /metrics.
#include <signal.h>

#include <cstdio>
#include <fstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "scorer/scorer_client.h"
#include "tests/service/service_test_util.h"
#include "tests/support/child_process.h"
#include "tests/support/health_check.h"
#include "tests/support/loopback.h"
#include "tests/support/prometheus_text.h"
#include "tests/support/run_command.h"

namespace pb {
namespace {

using ::testing::Contains;
using ::testing::HasSubstr;

constexpr absl::Duration kStartup = absl::Seconds(30);  // loads LibTorch's libraries
constexpr char kPrompt[] = "a gray cow with gold chain necklace";
constexpr int kResolution = 32;

std::unique_ptr<CascadeStage> Reference() {
  return test::MakeMockStage("gaussian", 1, kResolution, 0);
}

std::unique_ptr<test_support::ChildProcess> StartScorer(std::vector<std::string> extra = {}) {
  std::vector<std::string> flags = {"--backend", "gaussian", "--resolution",
                                    std::to_string(kResolution)};
  flags.insert(flags.end(), extra.begin(), extra.end());
  auto process = std::make_unique<test_support::ChildProcess>(test::LoopbackScorerArgs(flags));
  EXPECT_TRUE(process->AwaitListening(kStartup)) << process->listening_line();
  EXPECT_EQ(test_support::AwaitHealth(process->address(), "", "SERVING", kStartup), "SERVING");
  return process;
}

TEST(ScorerProcessTest, SigtermDrainsTheCallInFlightAndExitsZero) {
  // The queue delay (the longest allowed) holds the lone request in the server until the drain
  // flushes it; the notice only has to let the pushed NOT_SERVING out before the listener closes.
  auto scorer = StartScorer(
      {"--max-queue-delay-ms", "60000", "--drain-notice-ms", "1000", "--grace-seconds", "30"});
  ClientOptions options;
  options.connect_timeout = kStartup;
  absl::StatusOr<std::unique_ptr<CascadeStage>> client = ConnectScorer(scorer->address(), options);
  ASSERT_TRUE(client.ok()) << client.status();
  const ScoreRequest request = test::MakeRequest(1, 1, kResolution, 0, kPrompt);
  absl::StatusOr<ImageBatch> in_flight;
  std::thread call([&] { in_flight = (*client)->Score(request); });

  // The call must be held in the server's queue before the signal.
  EXPECT_EQ(test_support::AwaitMetric(
                scorer->metrics_port(), "paintbrush_scorer_pending_requests", {},
                [](double n) { return n >= 1; }, kStartup),
            1)
      << "the call never reached the scorer";
  // Watched, not polled: the notice is short, and a poll may fall between its ends.
  test_support::HealthWatch health(scorer->address(), "");
  EXPECT_TRUE(health.AwaitSeen("SERVING", kStartup));
  scorer->Signal(SIGTERM);
  EXPECT_TRUE(health.AwaitSeen("NOT_SERVING", kStartup));
  call.join();
  ASSERT_TRUE(in_flight.ok()) << in_flight.status();
  EXPECT_EQ(in_flight->data, Reference()->Score(request)->data);
  EXPECT_EQ(scorer->AwaitExit(kStartup), test_support::ProcessEnd::Exited(0));
  // SERVING, then NOT_SERVING from the signal on, until the stream closed with the server.
  const std::vector<std::string> seen = health.seen();
  ASSERT_GE(seen.size(), 3u) << ::testing::PrintToString(seen);
  EXPECT_EQ(seen[0], "SERVING");
  EXPECT_THAT(std::vector<std::string>(seen.begin() + 1, seen.end() - 1),
              ::testing::Each("NOT_SERVING"))
      << ::testing::PrintToString(seen);
  EXPECT_THAT(seen.back(), HasSubstr("ended: "));
}

TEST(ScorerProcessTest, UnknownBackendFailsTheLoadAndExitsOne) {
  test_support::ChildProcess scorer(test::LoopbackScorerArgs({"--backend", "no-such-backend"}));
  ASSERT_TRUE(scorer.AwaitListening(kStartup));
  EXPECT_EQ(scorer.AwaitExit(absl::Seconds(15)), test_support::ProcessEnd::Exited(1));
}

TEST(ScorerProcessTest, PythonGrpcClientSeesInfoScoreHealthAndReflection) {
  auto scorer = StartScorer();
  int status = -1;
  const std::string output = test_support::RunCommand(
      absl::StrCat("/usr/bin/python3 " PB_SOURCE_DIR "/tests/service/python_client.py --target ",
                   scorer->address(), " --proto-root " PB_SOURCE_DIR "/proto --views 2 --prompt '",
                   kPrompt, "'"),
      &status);
  ASSERT_EQ(status, 0) << output;
  const nlohmann::json out = nlohmann::json::parse(output, nullptr, false);
  ASSERT_FALSE(out.is_discarded()) << output;

  EXPECT_EQ(out["health"][""], "SERVING");
  EXPECT_EQ(out["health"]["paintbrush.v1.Scorer"], "SERVING");
  EXPECT_EQ(out["health"]["no.such.Service"], "NOT_FOUND");
  const std::vector<std::string> services = out["services"];
  EXPECT_THAT(services, Contains("paintbrush.v1.Scorer"));
  EXPECT_THAT(services, Contains("grpc.health.v1.Health"));

  std::unique_ptr<CascadeStage> reference = Reference();
  const StageInfo& info = reference->info();
  EXPECT_EQ(out["info"]["stage"], 1);
  EXPECT_EQ(out["info"]["resolution"], kResolution);
  EXPECT_EQ(out["info"]["schedule"], "cosine");
  EXPECT_EQ(out["info"]["num_alphas_cumprod"], info.schedule.num_timesteps());
  EXPECT_EQ(out["info"]["alphas_cumprod_500"].get<double>(), info.schedule.alphas_cumprod[500]);
  EXPECT_EQ(out["info"]["model_id"], info.model_id);
  EXPECT_EQ(out["info"]["max_batch"], info.max_batch);
  EXPECT_EQ(out["info"]["max_queue_delay_us"], 2000);

  // The same request built in C++ and scored in this process.
  absl::StatusOr<ImageBatch> local =
      reference->Score(test::MakeRequest(1, 2, kResolution, 0, kPrompt));
  ASSERT_TRUE(local.ok());
  EXPECT_EQ(out["score"]["shape"], (std::vector<int>{2, 3, kResolution, kResolution}));
  EXPECT_EQ(out["score"]["dtype"], "FLOAT32");
  EXPECT_EQ(out["score"]["batch_size"], 2);
  const std::vector<double> head = out["score"]["head"];
  ASSERT_EQ(head.size(), 16u);
  for (size_t i = 0; i < head.size(); ++i) EXPECT_EQ(head[i], double(local->data[i])) << i;
  double sum = 0;
  for (float v : local->data) sum += v;
  EXPECT_NEAR(out["score"]["sum"].get<double>(), sum, 1e-9 * std::abs(sum) + 1e-9);

  EXPECT_EQ(out["score_float16"]["dtype"], "FLOAT16");
  EXPECT_EQ(out["score_float16"]["bytes"], local->data.size() * 2);
  EXPECT_EQ(out["score_float16"]["matches_numpy_rounding"], true);

  EXPECT_EQ(out["nan_request"]["code"], "INVALID_ARGUMENT");
  EXPECT_THAT(out["nan_request"]["details"].get<std::string>(),
              HasSubstr("images: pixel [b=0,c=1,y=2,x=3]"));
  EXPECT_EQ(out["after_bad_request_equal"], true);
}

TEST(ScorerProcessTest, PromtoolAcceptsTheScrapedMetrics) {
  auto scorer = StartScorer();
  ClientOptions options;
  options.connect_timeout = kStartup;
  absl::StatusOr<std::unique_ptr<CascadeStage>> client = ConnectScorer(scorer->address(), options);
  ASSERT_TRUE(client.ok()) << client.status();
  ScoreRequest request = test::MakeRequest(1, 2, kResolution, 0, kPrompt);
  ASSERT_TRUE((*client)->Score(request).ok());
  request.t[0] = -1;
  EXPECT_FALSE((*client)->Score(request).ok());

  const std::string text = test_support::HttpGet(scorer->metrics_port(), "/metrics");
  ASSERT_FALSE(text.empty());
  const std::string path = ::testing::TempDir() + "/scorer_metrics.txt";
  std::ofstream(path) << text;
  int status = -1;
  const std::string check =
      test_support::RunCommand("/usr/bin/promtool check metrics < " + path, &status);
  EXPECT_EQ(status, 0) << check << "\n" << text;
  std::remove(path.c_str());

  for (const auto& [name, type] : std::vector<std::pair<std::string, std::string>>{
           {"paintbrush_scorer_requests_total", "counter"},
           {"paintbrush_scorer_request_duration_seconds", "histogram"},
           {"paintbrush_scorer_queue_duration_seconds", "histogram"},
           {"paintbrush_scorer_compute_duration_seconds", "histogram"},
           {"paintbrush_scorer_batch_size", "histogram"},
           {"paintbrush_scorer_pending_requests", "gauge"},
           {"paintbrush_build_info", "gauge"},
           {"process_cpu_seconds_total", "counter"},
           {"process_resident_memory_bytes", "gauge"},
           {"process_open_fds", "gauge"}}) {
    EXPECT_THAT(text, HasSubstr(absl::StrCat("# TYPE ", name, " ", type, "\n")));
  }
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_scorer_requests_total",
                                      {{"code", "OK"}, {"stage", "1"}}),
            1);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_scorer_requests_total",
                                      {{"code", "INVALID_ARGUMENT"}, {"stage", "1"}}),
            1);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_scorer_batch_size_sum", {}), 2);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_build_info", {{"version", "0.1.0"}}), 1);
  // The process_* families describe the scorer, not this test: it has run and holds its sockets.
  EXPECT_GT(test_support::MetricValue(text, "process_resident_memory_bytes"), 1 << 20);
  EXPECT_GT(test_support::MetricValue(text, "process_open_fds"), 2);
}

}  // namespace
}  // namespace pb
