// The real `paintbrush renderer` process: the listening line, /metrics and promtool, and a
// SIGTERM drain that idle clients do not hold up.
#include <gtest/gtest.h>
#include <signal.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "renderer/remote_renderer.h"
#include "tests/renderer_service/renderer_test_util.h"
#include "tests/support/child_process.h"
#include "tests/support/health_check.h"
#include "tests/support/loopback.h"
#include "tests/support/prometheus_text.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

constexpr absl::Duration kStartup = absl::Seconds(30);  // loads LibTorch's libraries

class RendererProcessTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(std::filesystem::exists(PB_BINARY_DIR "/paintbrush"))
        << "build the paintbrush target first: these tests run " PB_BINARY_DIR "/paintbrush";
  }

  std::unique_ptr<test_support::ChildProcess> Start(const std::vector<std::string>& flags) {
    auto process = std::make_unique<test_support::ChildProcess>(test::LoopbackRendererArgs(flags));
    EXPECT_TRUE(process->AwaitListening(kStartup)) << process->listening_line();
    EXPECT_EQ(test_support::AwaitHealth(process->address(), "", "SERVING", kStartup), "SERVING");
    return process;
  }
};

TEST_F(RendererProcessTest, PrintsBothAddressesAndServesMetricsThatPromtoolAccepts) {
  auto renderer = Start({"--metrics-port", "0", "--memory-budget-mb", "512"});
  ASSERT_GT(renderer->port(), 0) << renderer->listening_line();
  ASSERT_GT(renderer->metrics_port(), 0) << renderer->listening_line();
  EXPECT_EQ(renderer->listening_line(),
            "renderer listening on 127.0.0.1:" + std::to_string(renderer->port()) +
                " metrics 127.0.0.1:" + std::to_string(renderer->metrics_port()));

  absl::StatusOr<std::unique_ptr<RemoteRenderer>> remote = RemoteRenderer::Connect(
      renderer->address(), test::SpecFor("a", test::TinyConfig()), RendererClientOptions());
  ASSERT_TRUE(remote.ok()) << remote.status();
  std::string text = test_support::HttpGet(renderer->metrics_port(), "/metrics");
  const absl::Time deadline = absl::Now() + absl::Seconds(10);
  while (test_support::MetricValue(text, "paintbrush_renderer_requests_total",
                                   {{"method", "Open"}, {"code", "OK"}}) < 1 &&
         absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(10));
    text = test_support::HttpGet(renderer->metrics_port(), "/metrics");
  }
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_renderer_requests_total",
                                      {{"method", "Open"}, {"code", "OK"}}),
            1);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_renderer_edits"), 1);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_renderer_memory_budget_bytes"), 512 << 20);
  EXPECT_GT(test_support::MetricValue(text, "process_resident_memory_bytes"), 0);

  test_support::ScratchDir dir;
  const std::string path = dir.Write("renderer_process_metrics.txt", text);
  int status = -1;
  const std::string output = test_support::RunCommand("promtool check metrics < " + path, &status);
  EXPECT_EQ(status, 0) << output << "\n" << text;
}

TEST_F(RendererProcessTest, MetricsPortMinusOneServesNone) {
  auto renderer = Start({"--metrics-port", "-1"});
  EXPECT_EQ(renderer->listening_line(), "renderer listening on 127.0.0.1:" +
                                            std::to_string(renderer->port()) + " metrics none");
  EXPECT_EQ(renderer->metrics_port(), 0);
}

TEST_F(RendererProcessTest, SigtermExitsPromptlyWithIdleClientsConnected) {
  // A grace far longer than the test may take: only calls in flight may use it.
  auto renderer = Start({"--metrics-port", "-1", "--grace-seconds", "600"});
  absl::StatusOr<std::unique_ptr<RemoteRenderer>> remote = RemoteRenderer::Connect(
      renderer->address(), test::SpecFor("a", test::TinyConfig()), RendererClientOptions());
  ASSERT_TRUE(remote.ok()) << remote.status();
  test::IdleHttp2Peer peer(renderer->port());
  ASSERT_TRUE(peer.connected());
  ASSERT_EQ(test_support::CheckHealth(renderer->address(), ""), "SERVING");

  renderer->Signal(SIGTERM);
  EXPECT_EQ(renderer->AwaitExit(absl::Seconds(30)), test_support::ProcessEnd::Exited(0));
}

}  // namespace
}  // namespace pb
