#include "common/metrics_endpoint.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <prometheus/gauge.h>
#include <prometheus/registry.h>
#include <sys/resource.h>

#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "tests/support/loopback.h"
#include "tests/support/prometheus_text.h"

namespace pb {
namespace {

using ::testing::HasSubstr;
using ::testing::MatchesRegex;

std::shared_ptr<prometheus::Registry> RegistryWithAnswer() {
  auto registry = std::make_shared<prometheus::Registry>();
  prometheus::BuildGauge()
      .Name("pb_test_answer")
      .Help("A gauge of the test.")
      .Register(*registry)
      .Add({{"kind", "test"}})
      .Set(42);
  return registry;
}

// One test: stopping an endpoint takes civetweb ~2 s.
TEST(MetricsEndpointTest, ServesTheRegistryAndProcessMetricsUntilStopped) {
  const std::shared_ptr<prometheus::Registry> registry = RegistryWithAnswer();
  MetricsEndpoint endpoint;
  const absl::StatusOr<int> port = endpoint.Expose("127.0.0.1:0", registry);
  ASSERT_TRUE(port.ok()) << port.status();
  ASSERT_GT(*port, 0);

  const std::string text = test_support::HttpGet(*port, "/metrics");
  EXPECT_EQ(test_support::MetricValue(text, "pb_test_answer", {{"kind", "test"}}), 42) << text;
  for (const char* family : {"# TYPE process_cpu_seconds_total counter\n",
                             "# TYPE process_resident_memory_bytes gauge\n",
                             "# TYPE process_start_time_seconds gauge\n"}) {
    EXPECT_THAT(text, HasSubstr(family));
  }

  const absl::StatusOr<int> again = endpoint.Expose("127.0.0.1:0", registry);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  // A second endpoint on the bound port: refused, naming the address.
  MetricsEndpoint taken;
  const std::string address = absl::StrCat("127.0.0.1:", *port);
  const absl::StatusOr<int> clash = taken.Expose(address, registry);
  EXPECT_EQ(clash.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(clash.status().message(), HasSubstr(address));

  endpoint.Stop();
  EXPECT_EQ(test_support::HttpGet(*port, "/metrics"), "");
  endpoint.Stop();  // twice is harmless
}

TEST(MetricsEndpointTest, NoRegistryIsAnError) {
  MetricsEndpoint endpoint;
  EXPECT_EQ(endpoint.Expose("127.0.0.1:0", nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(MetricsEndpointTest, ProcessMetricsDescribeThisProcess) {
  const std::string text = MetricsText(*RegistryWithAnswer());
  EXPECT_EQ(test_support::MetricValue(text, "pb_test_answer"), 42);
  const double resident = test_support::MetricValue(text, "process_resident_memory_bytes");
  EXPECT_GT(resident, 1 << 20);
  EXPECT_GE(test_support::MetricValue(text, "process_virtual_memory_bytes"), resident);
  EXPECT_GE(test_support::MetricValue(text, "process_cpu_seconds_total"), 0);
  // stdin, stdout, stderr and the /proc/self/fd listing itself at least.
  const double open_fds = test_support::MetricValue(text, "process_open_fds");
  EXPECT_GE(open_fds, 3);
  rlimit limit{};
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &limit), 0);
  if (limit.rlim_cur != RLIM_INFINITY) {
    EXPECT_EQ(test_support::MetricValue(text, "process_max_fds"), double(limit.rlim_cur));
    EXPECT_LE(open_fds, double(limit.rlim_cur));
  }
  const double now = absl::ToDoubleSeconds(absl::Now() - absl::UnixEpoch());
  const double started = test_support::MetricValue(text, "process_start_time_seconds");
  EXPECT_LE(started, now + 1);
  EXPECT_GT(started, now - 3600);
}

TEST(MetricsEndpointTest, BuildInfoIsOneWithTheVersionAndSha) {
  prometheus::Registry registry;
  RegisterBuildInfo(registry);
  const std::string text = MetricsText(registry);
  EXPECT_THAT(text, HasSubstr("# TYPE paintbrush_build_info gauge\n"));
  EXPECT_EQ(test_support::MetricValue(text, "paintbrush_build_info"), 1);
  const size_t at = text.find("git_sha=\"");
  ASSERT_NE(at, std::string::npos) << text;
  const std::string sha = text.substr(at + 9, text.find('"', at + 9) - at - 9);
  // The short sha of the configured checkout, or "unknown" outside git.
  EXPECT_THAT(sha, MatchesRegex("[0-9a-f]{12}|unknown"));
}

}  // namespace
}  // namespace pb
