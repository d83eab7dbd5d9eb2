#include "tests/service/service_test_util.h"

#include "absl/time/clock.h"
#include "gtest/gtest.h"

namespace pb::test {
namespace {

void FillPattern(ImageBatch& images) {
  const size_t plane = size_t(images.height) * images.width;
  for (size_t i = 0; i < images.data.size(); ++i) {
    const size_t x = i % images.width, y = i / images.width % images.height;
    const size_t c = i / plane % images.channels, b = i / images.image_size();
    images.data[i] = float((7 * x + 3 * y + 11 * c + 5 * b) % 64) / 64.f;
  }
}

}  // namespace

ScoreRequest MakeRequest(int stage, int batch, int resolution, int lower_resolution,
                         const std::string& prompt, uint64_t seed_base) {
  ScoreRequest request;
  request.stage = stage;
  request.images = ImageBatch(batch, 3, resolution, resolution);
  FillPattern(request.images);
  if (stage > 1) {
    request.lower_images = ImageBatch(batch, 3, lower_resolution, lower_resolution);
    FillPattern(request.lower_images);
  }
  request.prompt = prompt;
  for (int b = 0; b < batch; ++b) {
    request.t.push_back(400 + 13 * b);
    if (stage > 1) request.s.push_back(250 + 9 * b);
    request.noise_seeds.push_back(seed_base + b);
  }
  return request;
}

std::unique_ptr<CascadeStage> MakeMockStage(const std::string& type, int stage, int resolution,
                                            int lower_resolution, int max_batch) {
  StageConfig config;
  config.type = type;
  config.stage = stage;
  config.resolution = resolution;
  config.lower_resolution = lower_resolution;
  config.params["max_batch"] = std::to_string(max_batch);
  absl::StatusOr<std::unique_ptr<CascadeStage>> made = CreateStage(config);
  EXPECT_TRUE(made.ok()) << made.status();
  return made.ok() ? std::move(*made) : nullptr;
}

absl::StatusOr<ImageBatch> InstrumentedStage::Score(const ScoreRequest& request) {
  return inner_->Score(request);
}

std::vector<absl::StatusOr<ImageBatch>> InstrumentedStage::ScoreMany(
    const std::vector<const ScoreRequest*>& requests) {
  ++calls_;
  std::shared_ptr<absl::Notification> gate, entered;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    gate = gate_;
    entered = entered_;
  }
  if (gate != nullptr && !gate->HasBeenNotified()) {
    if (!entered->HasBeenNotified()) entered->Notify();
    gate->WaitForNotification();
  }
  if (delay_ > absl::ZeroDuration()) absl::SleepFor(delay_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const ScoreRequest* r : requests) prompts_.push_back(r->prompt);
  }
  return inner_->ScoreMany(requests);
}

void InstrumentedStage::CloseGate() {
  std::lock_guard<std::mutex> lock(mutex_);
  gate_ = std::make_shared<absl::Notification>();
  entered_ = std::make_shared<absl::Notification>();
}

void InstrumentedStage::Open() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (gate_ != nullptr && !gate_->HasBeenNotified()) gate_->Notify();
}

bool InstrumentedStage::WaitEntered(absl::Duration timeout) {
  std::shared_ptr<absl::Notification> entered;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    entered = entered_;
  }
  return entered != nullptr && entered->WaitForNotificationWithTimeout(timeout);
}

std::vector<std::string> InstrumentedStage::computed_prompts() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return prompts_;
}

std::vector<std::string> LoopbackScorerArgs(const std::vector<std::string>& flags) {
  std::vector<std::string> args = {"scorer", "--host",         "127.0.0.1", "--port",
                                   "0",      "--metrics-port", "0"};
  args.insert(args.end(), flags.begin(), flags.end());
  return args;
}

}  // namespace pb::test
