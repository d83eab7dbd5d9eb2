// Graceful drain of the renderer service: health goes NOT_SERVING, new calls are refused, the
// call in flight finishes, and connections that stay open do not hold Shutdown up.
#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "renderer/camera.h"
#include "renderer/remote_renderer.h"
#include "renderer/renderer_server.h"
#include "tests/renderer_service/renderer_test_util.h"
#include "tests/support/health_check.h"
#include "tests/support/prometheus_text.h"

namespace pb {
namespace {

// Far longer than any test here may take: a Shutdown that waited for it would be caught.
constexpr absl::Duration kLongGrace = absl::Seconds(120);
constexpr absl::Duration kPrompt = absl::Seconds(20);
constexpr int kSlowViews = 32;

class RendererDrainTest : public ::testing::Test {
 protected:
  void SetUp() override {
    RendererServerOptions options;
    options.decode_model_spec = DecodeModelSpec;
    options.drain_grace = kLongGrace;
    absl::StatusOr<int> port = server_.Start("127.0.0.1:0", options);
    ASSERT_TRUE(port.ok()) << port.status();
    port_ = *port;
    target_ = absl::StrCat("127.0.0.1:", port_);
  }

  std::unique_ptr<RemoteRenderer> Open(const std::string& id, const EditConfig& config) {
    absl::StatusOr<std::unique_ptr<RemoteRenderer>> remote =
        RemoteRenderer::Connect(target_, test::SpecFor(id, config), RendererClientOptions());
    EXPECT_TRUE(remote.ok()) << remote.status();
    return remote.ok() ? *std::move(remote) : nullptr;
  }

  // Polls the metrics until exactly `calls` Renderer calls have arrived and not yet been
  // answered (a call is counted until just after its answer has left).
  bool AwaitInFlight(int calls) {
    const absl::Time deadline = absl::Now() + kPrompt;
    while (test_support::MetricValue(server_.metrics().Text(),
                                     "paintbrush_renderer_in_flight_requests") != calls) {
      if (absl::Now() > deadline) return false;
      absl::SleepFor(absl::Microseconds(500));
    }
    return true;
  }

  // Shutdown on a thread of its own; `stopped_` is notified when it returns.
  void StartShutdown() {
    stopper_ = std::thread([this] {
      server_.Shutdown();
      stopped_.Notify();
    });
  }

  void TearDown() override {
    if (stopper_.joinable()) stopper_.join();
  }

  RendererServer server_;
  int port_ = 0;
  std::string target_;
  std::thread stopper_;
  absl::Notification stopped_;
};

TEST_F(RendererDrainTest, IdleConnectionsDoNotHoldShutdownUp) {
  // A gRPC client that made a call and stays connected, and a peer that ignores GOAWAY.
  std::unique_ptr<RemoteRenderer> remote = Open("a", test::TinyConfig());
  ASSERT_NE(remote, nullptr);
  test::IdleHttp2Peer peer(port_);
  ASSERT_TRUE(peer.connected());
  // A round trip after the peer connected, so the server holds both connections.
  ASSERT_EQ(test_support::CheckHealth(target_, ""), "SERVING");

  StartShutdown();
  EXPECT_TRUE(stopped_.WaitForNotificationWithTimeout(kPrompt))
      << "Shutdown is waiting for idle connections to close";
  const absl::StatusOr<BranchImages> after = remote->Render(TurntableCameras(1));
  EXPECT_EQ(after.status().code(), absl::StatusCode::kUnavailable) << after.status();
}

TEST_F(RendererDrainTest, CallsThatArrivedFinishAndLaterOnesAreRefused) {
  // Many views at 128^2: a Render long enough to shut down, probe and call during it.
  EditConfig slow_config = test::TinyConfig();
  slow_config.stage_resolutions = {32, 128};
  const std::vector<Camera> cameras = TurntableCameras(kSlowViews);
  std::unique_ptr<RemoteRenderer> slow = Open("slow", slow_config);
  std::unique_ptr<RemoteRenderer> other = Open("other", test::TinyConfig());
  ASSERT_NE(slow, nullptr);
  ASSERT_NE(other, nullptr);

  // The Render runs; the Checkpoint behind it waits for the edit. Both arrived before the drain.
  ASSERT_TRUE(AwaitInFlight(0));
  absl::StatusOr<BranchImages> rendered;
  absl::StatusOr<std::string> checkpoint;
  std::thread render([&] { rendered = slow->Render(cameras); });
  absl::Cleanup join_render = [&] { render.join(); };
  ASSERT_TRUE(AwaitInFlight(1));
  std::thread save([&] { checkpoint = slow->SaveCheckpoint(); });
  absl::Cleanup join_save = [&] { save.join(); };
  ASSERT_TRUE(AwaitInFlight(2));
  const absl::Time drain_start = absl::Now();
  StartShutdown();

  EXPECT_EQ(test_support::AwaitHealth(target_, "", "NOT_SERVING", kPrompt), "NOT_SERVING");
  const absl::StatusOr<std::string> refused = other->SaveCheckpoint();
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kUnavailable) << refused.status();
  EXPECT_NE(refused.status().message().find("Checkpoint of edit \"other\": renderer is draining"),
            std::string::npos)
      << refused.status() << " (" << absl::Now() - drain_start << " into the drain)";

  std::move(join_render).Invoke();
  std::move(join_save).Invoke();
  ASSERT_TRUE(rendered.ok()) << rendered.status();
  ASSERT_EQ(rendered->images[kTextureBranch].size(), 2u);
  EXPECT_EQ(rendered->images[kTextureBranch][1].batch, kSlowViews);
  EXPECT_EQ(rendered->images[kTextureBranch][1].height, 128);
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  EXPECT_FALSE(checkpoint->empty());
  EXPECT_TRUE(stopped_.WaitForNotificationWithTimeout(kPrompt))
      << "Shutdown did not end once the calls in flight had";
}

}  // namespace
}  // namespace pb
