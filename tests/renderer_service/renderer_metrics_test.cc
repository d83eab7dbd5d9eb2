// The renderer's Prometheus metrics, scraped over HTTP from an in-process server: counters and
// gauges follow the calls, and promtool accepts the exposition.
#include "renderer/renderer_metrics.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "renderer/camera.h"
#include "renderer/remote_renderer.h"
#include "renderer/renderer_server.h"
#include "tests/renderer_service/renderer_test_util.h"
#include "tests/support/loopback.h"
#include "tests/support/prometheus_text.h"
#include "tests/support/run_command.h"
#include "tests/support/scratch_dir.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

constexpr int64_t kBudget = int64_t(3) << 30;

// Calls are recorded once their answer has left, which can be just after the client has it:
// polls the scrape until the sample reaches `want`; returns the last value read.
double AwaitMetric(int port, const std::string& name,
                   const std::map<std::string, std::string>& labels, double want) {
  return test_support::AwaitMetric(
      port, name, labels, [want](double got) { return got == want; }, absl::Seconds(30));
}

double Requests(int port, const char* method, const char* code, double want) {
  return AwaitMetric(port, "paintbrush_renderer_requests_total",
                     {{"method", method}, {"code", code}}, want);
}

class RendererMetricsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    RendererServerOptions options;
    options.decode_model_spec = DecodeModelSpec;
    options.memory_budget_bytes = kBudget;
    options.drain_grace = absl::Milliseconds(200);
    options.metrics_address = "127.0.0.1:0";
    absl::StatusOr<int> port = server_.Start("127.0.0.1:0", options);
    ASSERT_TRUE(port.ok()) << port.status();
    target_ = absl::StrCat("127.0.0.1:", *port);
    metrics_port_ = server_.metrics_port();
    ASSERT_GT(metrics_port_, 0);
  }

  absl::StatusOr<std::unique_ptr<RemoteRenderer>> Open(const std::string& id) {
    return RemoteRenderer::Connect(target_, test::SpecFor(id, test::TinyConfig()),
                                RendererClientOptions());
  }

  RendererServer server_;
  std::string target_;
  int metrics_port_ = 0;
};

// One test: every server with an endpoint takes civetweb ~2 s to stop.
TEST_F(RendererMetricsTest, TheScrapeFollowsTheCallsAndPassesPromtool) {
  const std::string before = test_support::HttpGet(metrics_port_, "/metrics");
  ASSERT_FALSE(before.empty());
  EXPECT_EQ(test_support::MetricValue(before, "paintbrush_renderer_memory_budget_bytes"),
            double(kBudget));
  EXPECT_EQ(test_support::MetricValue(before, "paintbrush_renderer_edits"), 0);
  EXPECT_EQ(test_support::MetricValue(before, "paintbrush_renderer_memory_charged_bytes"), 0);
  EXPECT_EQ(test_support::MetricValue(before, "paintbrush_renderer_requests_total",
                                      {{"method", "Export"}, {"code", "INTERNAL"}}),
            0)
      << "every method and code has a series from the start";

  auto a = Open("a");
  auto b = Open("b");
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_FALSE(Open("a").ok());
  absl::StatusOr<BranchImages> images = (*a)->Render(TurntableCameras(2));
  ASSERT_TRUE(images.ok()) << images.status();
  ASSERT_TRUE((*a)->Apply(*images).ok());
  ASSERT_TRUE((*b)->Close().ok());
  EXPECT_EQ((*b)->Render(TurntableCameras(1)).status().code(), absl::StatusCode::kNotFound);

  EXPECT_EQ(Requests(metrics_port_, "Open", "OK", 2), 2);
  EXPECT_EQ(Requests(metrics_port_, "Open", "ALREADY_EXISTS", 1), 1);
  EXPECT_EQ(Requests(metrics_port_, "Render", "OK", 1), 1);
  EXPECT_EQ(Requests(metrics_port_, "Render", "NOT_FOUND", 1), 1);
  EXPECT_EQ(Requests(metrics_port_, "Apply", "OK", 1), 1);
  EXPECT_EQ(Requests(metrics_port_, "Close", "OK", 1), 1);
  EXPECT_EQ(Requests(metrics_port_, "Checkpoint", "OK", 0), 0);
  EXPECT_EQ(AwaitMetric(metrics_port_, "paintbrush_renderer_in_flight_requests", {}, 0), 0);

  const std::string text = test_support::HttpGet(metrics_port_, "/metrics");
  const std::map<std::string, std::string> open{{"method", "Open"}};
  EXPECT_EQ(
      test_support::MetricValue(text, "paintbrush_renderer_request_duration_seconds_count", open),
      3);
  EXPECT_GT(
      test_support::MetricValue(text, "paintbrush_renderer_request_duration_seconds_sum", open), 0);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_renderer_request_duration_seconds_bucket",
                                      {{"method", "Open"}, {"le", "+Inf"}}),
            3);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_renderer_edits"), server_.num_edits());
  EXPECT_EQ(server_.num_edits(), 1);
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_renderer_memory_charged_bytes"),
            double(server_.memory_bytes()));
  EXPECT_GT(server_.memory_bytes(), 0);

  test_support::ScratchDir dir;
  const std::string path = dir.Write("renderer_metrics.txt", text);
  int status = -1;
  const std::string output = test_support::RunCommand("promtool check metrics < " + path, &status);
  EXPECT_EQ(status, 0) << output << "\n" << text;

  for (const auto& [name, type] : std::vector<std::pair<std::string, std::string>>{
           {"paintbrush_renderer_requests_total", "counter"},
           {"paintbrush_renderer_request_duration_seconds", "histogram"},
           {"paintbrush_renderer_in_flight_requests", "gauge"},
           {"paintbrush_renderer_edits", "gauge"},
           {"paintbrush_renderer_memory_budget_bytes", "gauge"},
           {"paintbrush_renderer_memory_charged_bytes", "gauge"},
           {"paintbrush_build_info", "gauge"},
           {"process_cpu_seconds_total", "counter"},
           {"process_resident_memory_bytes", "gauge"},
           {"process_virtual_memory_bytes", "gauge"},
           {"process_open_fds", "gauge"},
           {"process_start_time_seconds", "gauge"}}) {
    EXPECT_THAT(text, HasSubstr(absl::StrCat("# TYPE ", name, " ", type, "\n")));
  }
  EXPECT_THAT(text, HasSubstr("paintbrush_build_info{"));
  // The process_* families describe this test process: it has loaded LibTorch, run, and
  // started within the hour.
  EXPECT_GT(test_support::MetricValue(text, "process_resident_memory_bytes"), 1 << 20);
  EXPECT_GE(test_support::MetricValue(text, "process_virtual_memory_bytes"),
            test_support::MetricValue(text, "process_resident_memory_bytes"));
  EXPECT_GT(test_support::MetricValue(text, "process_cpu_seconds_total"), 0);
  EXPECT_GT(test_support::MetricValue(text, "process_open_fds"), 2);
  const double started = test_support::MetricValue(text, "process_start_time_seconds");
  EXPECT_LE(started, absl::ToDoubleSeconds(absl::Now() - absl::UnixEpoch()) + 1);
  EXPECT_GT(started, absl::ToDoubleSeconds(absl::Now() - absl::UnixEpoch()) - 3600);
}

TEST(RendererMetricsNamesTest, MethodNamesRoundTripAndOtherServicesAreNotMethods) {
  for (int i = 0; i < kNumRendererMethods; ++i) {
    const RendererMethod method = RendererMethod(i);
    RendererMethod parsed = RendererMethod::kClose;
    ASSERT_TRUE(ParseRendererMethod(
        absl::StrCat("/paintbrush.v1.Renderer/", RendererMethodName(method)), &parsed))
        << RendererMethodName(method);
    EXPECT_EQ(parsed, method);
  }
  RendererMethod unused;
  for (const char* path : {"/paintbrush.v1.Renderer/Nope", "/paintbrush.v1.Scorer/Score",
                           "/grpc.health.v1.Health/Check", "Render", ""}) {
    EXPECT_FALSE(ParseRendererMethod(path, &unused)) << path;
  }
}

TEST(RendererMetricsEndpointTest, NoneWithoutAnAddressButTheValuesAreKept) {
  RendererServer server;
  RendererServerOptions options;
  options.decode_model_spec = DecodeModelSpec;
  options.memory_budget_bytes = kBudget;
  ASSERT_TRUE(server.Start("127.0.0.1:0", options).ok());
  EXPECT_EQ(server.metrics_port(), 0);
  EXPECT_EQ(
      test_support::MetricValue(server.metrics().Text(), "paintbrush_renderer_memory_budget_bytes"),
      double(kBudget));
}

}  // namespace
}  // namespace pb
