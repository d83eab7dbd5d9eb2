#include "scorer/dynamic_batcher.h"

#include <memory>
#include <stdexcept>
#include <thread>

#include "absl/synchronization/notification.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/service/service_test_util.h"

namespace pb {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::UnorderedElementsAre;

constexpr absl::Duration kWait = absl::Seconds(10);  // generous; only a hang would reach it
constexpr int kResolution = 16;

// The answer to one submitted request.
struct Outcome {
  absl::Notification done;
  BatchResult result;
  DynamicBatcher::Done Callback() {
    return [this](BatchResult r) {
      result = std::move(r);
      done.Notify();
    };
  }
  bool Wait() { return done.WaitForNotificationWithTimeout(kWait); }
};

ScoreRequest Request(const std::string& prompt, int views = 1, uint64_t seed = 1) {
  return test::MakeRequest(1, views, kResolution, 0, prompt, seed);
}

class DynamicBatcherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    stage_ = std::make_unique<test::InstrumentedStage>(
        test::MakeMockStage("gaussian", 1, kResolution, 0));
    reference_ = test::MakeMockStage("gaussian", 1, kResolution, 0);
  }

  // Submits a request that reaches the stage and parks at the closed gate, so that the
  // following submits queue up behind it.
  void OccupyStage(DynamicBatcher& batcher, Outcome& outcome) {
    stage_->CloseGate();
    batcher.Submit(Request("occupant"), absl::InfiniteFuture(), outcome.Callback());
    ASSERT_TRUE(stage_->WaitEntered(kWait));
  }

  std::unique_ptr<test::InstrumentedStage> stage_;
  std::unique_ptr<CascadeStage> reference_;
  std::vector<int> batches_;
};

TEST_F(DynamicBatcherTest, MergesQueuedRequestsIntoOnePassWithUnchangedResults) {
  DynamicBatcher batcher(stage_.get(), {8, absl::ZeroDuration(), 16},
                         [this](int views) { batches_.push_back(views); });
  Outcome occupant, a, b, c;
  OccupyStage(batcher, occupant);
  const ScoreRequest ra = Request("a gold cow", 1, 11), rb = Request("a red cow", 2, 22),
                     rc = Request("a blue cow", 1, 33);
  batcher.Submit(ra, absl::InfiniteFuture(), a.Callback());
  batcher.Submit(rb, absl::InfiniteFuture(), b.Callback());
  batcher.Submit(rc, absl::InfiniteFuture(), c.Callback());
  stage_->Open();
  for (Outcome* o : {&occupant, &a, &b, &c}) ASSERT_TRUE(o->Wait());

  EXPECT_EQ(stage_->score_many_calls(), 2);
  EXPECT_THAT(batches_, ElementsAre(1, 4));
  EXPECT_EQ(occupant.result.batch_size, 1);
  for (auto [outcome, request] : {std::pair{&a, &ra}, {&b, &rb}, {&c, &rc}}) {
    ASSERT_TRUE(outcome->result.residuals.ok()) << outcome->result.residuals.status();
    EXPECT_EQ(outcome->result.batch_size, 4);
    absl::StatusOr<ImageBatch> alone = reference_->Score(*request);
    ASSERT_TRUE(alone.ok());
    EXPECT_EQ(outcome->result.residuals->data, alone->data);  // bitwise
  }
}

TEST_F(DynamicBatcherTest, BatchesNeverExceedMaxBatchViewsAndKeepFifoOrder) {
  DynamicBatcher batcher(stage_.get(), {4, absl::ZeroDuration(), 16},
                         [this](int views) { batches_.push_back(views); });
  Outcome occupant, a, b, c;
  OccupyStage(batcher, occupant);
  batcher.Submit(Request("a", 2), absl::InfiniteFuture(), a.Callback());
  batcher.Submit(Request("b", 2), absl::InfiniteFuture(), b.Callback());
  batcher.Submit(Request("c", 1), absl::InfiniteFuture(), c.Callback());
  stage_->Open();
  for (Outcome* o : {&occupant, &a, &b, &c}) ASSERT_TRUE(o->Wait());
  EXPECT_THAT(batches_, ElementsAre(1, 4, 1));
  EXPECT_THAT(stage_->computed_prompts(), ElementsAre("occupant", "a", "b", "c"));
}

TEST_F(DynamicBatcherTest, FullBatchGoesOutWithoutWaitingForTheDelay) {
  DynamicBatcher batcher(stage_.get(), {3, absl::Hours(1), 16},
                         [this](int views) { batches_.push_back(views); });
  Outcome a, b, c;
  batcher.Submit(Request("a"), absl::InfiniteFuture(), a.Callback());
  batcher.Submit(Request("b"), absl::InfiniteFuture(), b.Callback());
  // Two of three views: nothing may go out before the hour is up (a batcher that did not
  // wait would have computed "a" alone by the time "c" lands, and the sizes below would show it).
  EXPECT_FALSE(a.done.HasBeenNotified());
  batcher.Submit(Request("c"), absl::InfiniteFuture(), c.Callback());
  for (Outcome* o : {&a, &b, &c}) ASSERT_TRUE(o->Wait());
  EXPECT_THAT(batches_, ElementsAre(3));
  EXPECT_EQ(stage_->score_many_calls(), 1);
  for (Outcome* o : {&a, &b, &c}) {
    ASSERT_TRUE(o->result.residuals.ok()) << o->result.residuals.status();
    EXPECT_EQ(o->result.batch_size, 3);
  }
  // Served together, so the first one queued waited for the others.
  EXPECT_GE(a.result.queue_time, b.result.queue_time);
  EXPECT_GE(b.result.queue_time, c.result.queue_time);
}

TEST_F(DynamicBatcherTest, LoneRequestGoesOutAfterTheDelay) {
  constexpr absl::Duration kDelay = absl::Milliseconds(50);
  DynamicBatcher batcher(stage_.get(), {64, kDelay, 16},
                         [this](int views) { batches_.push_back(views); });
  Outcome a;
  batcher.Submit(Request("a"), absl::InfiniteFuture(), a.Callback());
  ASSERT_TRUE(a.Wait());
  ASSERT_TRUE(a.result.residuals.ok());
  EXPECT_EQ(a.result.batch_size, 1);
  EXPECT_THAT(batches_, ElementsAre(1));
  // It waited out the window for company (a lower bound: a loaded machine only adds to it).
  EXPECT_GE(a.result.queue_time, kDelay);
}

TEST_F(DynamicBatcherTest, DrainStopsWaitingForCompany) {
  DynamicBatcher batcher(stage_.get(), {64, absl::Hours(1), 16},
                         [this](int views) { batches_.push_back(views); });
  Outcome a, b;
  batcher.Submit(Request("a"), absl::InfiniteFuture(), a.Callback());
  batcher.Submit(Request("b"), absl::InfiniteFuture(), b.Callback());
  EXPECT_FALSE(a.done.HasBeenNotified());  // an hour's window, 2 of 64 views
  batcher.Drain();
  ASSERT_TRUE(a.Wait());
  ASSERT_TRUE(b.Wait());
  EXPECT_TRUE(a.result.residuals.ok());
  // Both waited in the window and went out together when the drain began.
  EXPECT_THAT(batches_, ElementsAre(2));
  EXPECT_EQ(a.result.batch_size, 2);
  EXPECT_EQ(b.result.batch_size, 2);
}

TEST_F(DynamicBatcherTest, ExpiredRequestIsAnsweredWithoutCompute) {
  DynamicBatcher batcher(stage_.get(), {8, absl::ZeroDuration(), 16});
  Outcome occupant, late, fine;
  OccupyStage(batcher, occupant);
  batcher.Submit(Request("late"), absl::Now() - absl::Milliseconds(1), late.Callback());
  batcher.Submit(Request("fine"), absl::InfiniteFuture(), fine.Callback());
  stage_->Open();
  for (Outcome* o : {&occupant, &late, &fine}) ASSERT_TRUE(o->Wait());
  EXPECT_EQ(late.result.residuals.status().code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(late.result.batch_size, 0);
  EXPECT_TRUE(fine.result.residuals.ok());
  EXPECT_THAT(stage_->computed_prompts(), ElementsAre("occupant", "fine"));
}

TEST_F(DynamicBatcherTest, CancelledQueuedRequestIsNotComputed) {
  DynamicBatcher batcher(stage_.get(), {8, absl::ZeroDuration(), 16});
  Outcome occupant, gone, kept;
  OccupyStage(batcher, occupant);
  const DynamicBatcher::Ticket ticket =
      batcher.Submit(Request("gone"), absl::InfiniteFuture(), gone.Callback());
  batcher.Submit(Request("kept"), absl::InfiniteFuture(), kept.Callback());
  batcher.Cancel(ticket, absl::CancelledError("client went away"));
  ASSERT_TRUE(gone.Wait());  // answered at once, while the stage is still busy
  EXPECT_EQ(gone.result.residuals.status().code(), absl::StatusCode::kCancelled);
  batcher.Cancel(ticket, absl::CancelledError("twice"));  // already answered: no second call
  stage_->Open();
  ASSERT_TRUE(occupant.Wait());
  ASSERT_TRUE(kept.Wait());
  EXPECT_THAT(stage_->computed_prompts(), ElementsAre("occupant", "kept"));
}

TEST_F(DynamicBatcherTest, RefusesWhenTheQueueIsFullOrTheRequestTooLarge) {
  DynamicBatcher batcher(stage_.get(), {2, absl::ZeroDuration(), 2});
  Outcome occupant, a, b, c, big;
  OccupyStage(batcher, occupant);
  batcher.Submit(Request("a"), absl::InfiniteFuture(), a.Callback());
  batcher.Submit(Request("b"), absl::InfiniteFuture(), b.Callback());
  EXPECT_EQ(batcher.Submit(Request("c"), absl::InfiniteFuture(), c.Callback()), 0u);
  ASSERT_TRUE(c.Wait());
  EXPECT_EQ(c.result.residuals.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(c.result.residuals.status().message()), HasSubstr("max_queue 2"));
  batcher.Submit(Request("big", 3), absl::InfiniteFuture(), big.Callback());
  ASSERT_TRUE(big.Wait());
  EXPECT_EQ(big.result.residuals.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(big.result.residuals.status().message()),
              HasSubstr("images: batch 3 exceeds the scorer's max_batch 2"));
  stage_->Open();
  ASSERT_TRUE(a.Wait());
  ASSERT_TRUE(b.Wait());
  EXPECT_TRUE(a.result.residuals.ok());
}

TEST_F(DynamicBatcherTest, ShutdownFinishesQueuedWorkThenRefuses) {
  DynamicBatcher batcher(stage_.get(), {8, absl::ZeroDuration(), 16});
  Outcome occupant, queued, after;
  OccupyStage(batcher, occupant);
  batcher.Submit(Request("queued"), absl::InfiniteFuture(), queued.Callback());
  std::thread stopper([&] { batcher.Shutdown(); });
  stage_->Open();
  stopper.join();
  ASSERT_TRUE(queued.Wait());
  EXPECT_TRUE(queued.result.residuals.ok());
  batcher.Submit(Request("after"), absl::InfiniteFuture(), after.Callback());
  ASSERT_TRUE(after.Wait());
  EXPECT_EQ(after.result.residuals.status().code(), absl::StatusCode::kUnavailable);
}

class ThrowingStage : public CascadeStage {
 public:
  const StageInfo& info() const override { return info_; }
  absl::StatusOr<ImageBatch> Score(const ScoreRequest&) override {
    throw std::runtime_error("out of memory");
  }

 private:
  StageInfo info_;
};

TEST(DynamicBatcherErrorsTest, BackendExceptionBecomesInternal) {
  ThrowingStage stage;
  DynamicBatcher batcher(&stage, {8, absl::ZeroDuration(), 16});
  Outcome a;
  batcher.Submit(Request("a"), absl::InfiniteFuture(), a.Callback());
  ASSERT_TRUE(a.Wait());
  EXPECT_EQ(a.result.residuals.status().code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(a.result.residuals.status().message()), HasSubstr("out of memory"));
}

TEST(DynamicBatcherErrorsTest, ValidatesOptions) {
  EXPECT_THAT(std::string(ValidateBatcherOptions({0, absl::ZeroDuration(), 1}).message()),
              HasSubstr("max_batch"));
  EXPECT_THAT(std::string(ValidateBatcherOptions({1, absl::ZeroDuration(), 0}).message()),
              HasSubstr("max_queue"));
  EXPECT_THAT(std::string(ValidateBatcherOptions({1, -absl::Seconds(1), 1}).message()),
              HasSubstr("max_queue_delay"));
  EXPECT_TRUE(ValidateBatcherOptions({1, absl::ZeroDuration(), 1}).ok());
}

}  // namespace
}  // namespace pb
