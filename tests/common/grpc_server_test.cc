// The server skeleton's /metrics endpoint: served from Start to the end of Wait, nothing left
// serving when Start fails, refused without a registry.
#include "common/grpc_server.h"

#include <gmock/gmock.h>
#include <grpcpp/impl/service_type.h>
#include <gtest/gtest.h>
#include <prometheus/gauge.h>
#include <prometheus/registry.h>

#include <atomic>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "tests/support/health_check.h"
#include "tests/support/loopback.h"
#include "tests/support/prometheus_text.h"

namespace pb {
namespace {

constexpr char kServiceName[] = "paintbrush.test.Nothing";

GrpcServerSpec SpecWithMetrics() {
  GrpcServerSpec spec;
  spec.service_name = kServiceName;
  spec.max_message_bytes = 1 << 20;
  spec.metrics_address = "127.0.0.1:0";
  spec.metrics = std::make_shared<prometheus::Registry>();
  prometheus::BuildGauge().Name("pb_test_answer").Help("A gauge of the test.").Register(*spec.metrics).Add({}).Set(42);
  return spec;
}

TEST(GrpcServerTest, ServesMetricsBesideTheServiceUntilWaitReturns) {
  GrpcServer server;
  ASSERT_TRUE(server.Configure(SpecWithMetrics()).ok());
  grpc::Service nothing;  // health and reflection only
  const absl::StatusOr<int> port = server.Start("127.0.0.1:0", &nothing);
  ASSERT_TRUE(port.ok()) << port.status();
  EXPECT_EQ(test_support::CheckHealth(absl::StrCat("127.0.0.1:", *port), kServiceName), "SERVING");
  const int metrics_port = server.metrics_port();
  ASSERT_GT(metrics_port, 0);
  EXPECT_EQ(test_support::MetricValue(test_support::HttpGet(metrics_port, "/metrics"), "pb_test_answer"), 42);
  server.Close();
  server.Wait();
  EXPECT_EQ(test_support::HttpGet(metrics_port, "/metrics"), "") << "the endpoint stops with the server";
}

TEST(GrpcServerTest, AFailedStartLeavesNoEndpointBehind) {
  GrpcServer server;
  ASSERT_TRUE(server.Configure(SpecWithMetrics()).ok());
  grpc::Service nothing;
  const absl::StatusOr<int> bad = server.Start("not-an-address:-1", &nothing);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), ::testing::HasSubstr("cannot listen on not-an-address:-1"));
  EXPECT_EQ(server.metrics_port(), 0);
  // The endpoint was stopped, so a second Start exposes it again (an endpoint serves once).
  const absl::StatusOr<int> port = server.Start("127.0.0.1:0", &nothing);
  ASSERT_TRUE(port.ok()) << port.status();
  EXPECT_GT(server.metrics_port(), 0);
  server.Close();
  server.Wait();
}

// on_call_end sees the service's own calls only: a health probe (which stays open for a Watch)
// is not one of them.
TEST(GrpcServerTest, HealthCallsAreNotReportedAsTheServicesCalls) {
  GrpcServerSpec spec = SpecWithMetrics();
  std::atomic<int> ended{0};
  spec.on_call_end = [&ended](const std::string&, absl::StatusCode, absl::Duration) { ++ended; };
  GrpcServer server;
  ASSERT_TRUE(server.Configure(spec).ok());
  grpc::Service nothing;
  const absl::StatusOr<int> port = server.Start("127.0.0.1:0", &nothing);
  ASSERT_TRUE(port.ok()) << port.status();
  EXPECT_EQ(test_support::CheckHealth(absl::StrCat("127.0.0.1:", *port), kServiceName), "SERVING");
  server.Close();
  server.Wait();
  EXPECT_EQ(ended.load(), 0);
}

TEST(GrpcServerTest, AMetricsAddressNeedsARegistry) {
  GrpcServerSpec spec = SpecWithMetrics();
  spec.metrics = nullptr;
  GrpcServer server;
  const absl::Status st = server.Configure(spec);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), ::testing::HasSubstr("metrics_address"));
}

}  // namespace
}  // namespace pb
