#include "scorer/scorer_server.h"

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <mutex>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "common/grpc_server.h"
#include "common/tensor_codec.h"
#include "paintbrush/v1/scorer.grpc.pb.h"
#include "scorer/score_request_codec.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

// Lets clients re-resolve DNS (and find replicas added by scale-up) every few minutes.
constexpr int kMaxConnectionAgeMs = 5 * 60 * 1000;
// Clients ping every 30 s (scorer_client.cc); allow that without GOAWAY "too_many_pings".
constexpr int kMinClientPingIntervalMs = 10 * 1000;
// See ScoreReactor::OnCancel.
constexpr absl::Duration kDeadlineSlack = absl::Milliseconds(50);

constexpr char kLoading[] = "scorer is loading its model; not serving yet";
constexpr char kDraining[] = "scorer is draining for shutdown; use another replica";

// What the handlers need once the backend is loaded; published by `ready`.
struct ServingState {
  std::atomic<bool> ready{false};
  std::atomic<bool> draining{false};
  CascadeStage* stage = nullptr;
  DynamicBatcher* batcher = nullptr;
  StageInfo info;  // the backend's, with the batcher's max_batch
  ScorerMetrics* metrics = nullptr;
  int max_message_bytes = 0;

  // Score calls not yet done (answer sent); the drain waits for them, not for idle
  // connections.
  absl::Mutex mutex;
  int in_flight ABSL_GUARDED_BY(mutex) = 0;
  bool Idle() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) { return in_flight == 0; }
  void AddInFlight(int delta) {
    absl::MutexLock lock(&mutex);
    in_flight += delta;
  }
};

// Why a call cannot be served now, if it cannot.
absl::Status Availability(const ServingState& state) {
  // Draining first: the count of calls in flight is raised before this is checked.
  if (state.draining.load()) return absl::UnavailableError(kDraining);
  if (!state.ready.load(std::memory_order_acquire)) return absl::UnavailableError(kLoading);
  return absl::OkStatus();
}

// One Score call: validated on arrival, answered from the batcher (or by a refusal) exactly
// once; cancellation while queued takes it out of the queue.
class ScoreReactor final : public grpc::ServerUnaryReactor {
 public:
  explicit ScoreReactor(ServingState* state) : state_(state), arrival_(absl::Now()) {
    state_->AddInFlight(1);
    state_->metrics->AddPending(1);
  }

  // The request arrives as bytes so that bytes which are no ScoreRequest get INVALID_ARGUMENT
  // with a reason (gRPC's own decode answers UNIMPLEMENTED, with none).
  void Begin(grpc::CallbackServerContext* context, const grpc::ByteBuffer* bytes, grpc::ByteBuffer* out) {
    out_ = out;
    if (absl::Status available = Availability(*state_); !available.ok()) return Reply(available);
    grpc::ByteBuffer copy(*bytes);  // Deserialize consumes its buffer; the copy shares the slices
    const size_t size = copy.Length();
    if (!grpc::SerializationTraits<v1::ScoreRequest>::Deserialize(&copy, &message_).ok()) {
      return Reply(absl::InvalidArgumentError(absl::StrCat(
          "request: ", size, " bytes that are not a paintbrush.v1.ScoreRequest (malformed protobuf, "
          "or a string field that is not UTF-8)")));
    }
    const v1::ScoreRequest* message = &message_;
    v1::ScoreResponse* response = &response_;
    absl::StatusOr<ScoreRequest> request = DecodeScoreRequest(*message);
    if (!request.ok()) return Reply(request.status());
    if (absl::Status valid = ValidateScoreRequest(state_->info, *request); !valid.ok()) {
      return Reply(valid);
    }
    const v1::DType dtype = message->response_dtype() == v1::DTYPE_UNSPECIFIED
                                ? v1::FLOAT32
                                : message->response_dtype();
    if (dtype != v1::FLOAT32 && dtype != v1::FLOAT16) {
      return Reply(absl::InvalidArgumentError(absl::StrCat(
          "response_dtype: expected FLOAT32 or FLOAT16, got ", int(message->response_dtype()))));
    }
    deadline_ = absl::FromChrono(context->deadline());
    const int views = request->images.batch;
    ticket_ = state_->batcher->Submit(std::move(*request), deadline_,
                                      [this, response, dtype, views](BatchResult result) {
                                        Answer(std::move(result), dtype, views, response);
                                      });
  }

  void OnCancel() override {
    // gRPC cancels the server side of a call when its deadline passes, too. A client whose own
    // deadline fired sends a cancellation that can beat the server's timer (the server's
    // deadline starts when the call arrives), so a cancellation that close to the deadline
    // counts as the deadline.
    const DynamicBatcher::Ticket ticket = ticket_.load();
    if (ticket == 0) return;
    state_->batcher->Cancel(
        ticket, absl::Now() + kDeadlineSlack >= deadline_
                    ? absl::DeadlineExceededError("deadline passed while queued; not computed")
                    : absl::CancelledError("client cancelled the call while queued; not computed"));
  }

  // Only now has the answer left: the drain must not close the server before this.
  void OnDone() override {
    state_->AddInFlight(-1);
    delete this;
  }

 private:
  void Answer(BatchResult result, v1::DType dtype, int views, v1::ScoreResponse* response) {
    if (result.batch_size > 0) {
      state_->metrics->RecordQueueAndCompute(result.queue_time, result.compute_time);
    }
    if (!result.residuals.ok()) return Reply(result.residuals.status());
    const ImageBatch& residuals = *result.residuals;
    const int resolution = state_->info.resolution;
    if (residuals.batch != views || residuals.channels != 3 || residuals.height != resolution ||
        residuals.width != resolution) {
      return Reply(absl::InternalError(
          absl::StrCat("residuals: backend ", state_->info.model_id, " returned [", residuals.batch,
                       ",", residuals.channels, ",", residuals.height, ",", residuals.width,
                       "], expected [", views, ",3,", resolution, ",", resolution, "]")));
    }
    if (absl::Status encoded =
            EncodeTensor(residuals, dtype, "residuals", response->mutable_residuals());
        !encoded.ok()) {
      return Reply(encoded);
    }
    response->set_model_id(state_->info.model_id);
    response->set_batch_size(result.batch_size);
    Reply(absl::OkStatus());
  }

  void Reply(absl::Status status) {
    if (status.ok()) {
      bool own = false;
      const grpc::Status serialized = grpc::SerializationTraits<v1::ScoreResponse>::Serialize(response_, out_, &own);
      if (!serialized.ok()) status = absl::InternalError(absl::StrCat("response: ", serialized.error_message()));
    }
    state_->metrics->RecordRequest(status.code(), absl::Now() - arrival_);
    state_->metrics->AddPending(-1);
    Finish(ToGrpcStatus(status));
  }

  ServingState* const state_;
  v1::ScoreRequest message_;
  v1::ScoreResponse response_;
  grpc::ByteBuffer* out_ = nullptr;
  const absl::Time arrival_;
  absl::Time deadline_ = absl::InfiniteFuture();
  std::atomic<DynamicBatcher::Ticket> ticket_{0};
};

class ScorerService final : public v1::Scorer::WithRawCallbackMethod_Score<v1::Scorer::CallbackService> {
 public:
  explicit ScorerService(ServingState* state) : state_(state) {}

  grpc::ServerUnaryReactor* Score(grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
                                  grpc::ByteBuffer* response) override {
    auto* reactor = new ScoreReactor(state_);
    reactor->Begin(context, request, response);
    return reactor;
  }

  grpc::ServerUnaryReactor* Info(grpc::CallbackServerContext* context, const v1::InfoRequest*,
                                 v1::InfoResponse* response) override {
    grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
    if (absl::Status available = Availability(*state_); !available.ok()) {
      reactor->Finish(ToGrpcStatus(available));
      return reactor;
    }
    const StageInfo& info = state_->info;
    response->set_stage(info.stage);
    response->set_resolution(info.resolution);
    response->set_lower_resolution(info.lower_resolution);
    response->set_schedule(info.schedule.name);
    response->mutable_alphas_cumprod()->Assign(info.schedule.alphas_cumprod.begin(),
                                               info.schedule.alphas_cumprod.end());
    response->set_model_id(info.model_id);
    response->set_max_batch(info.max_batch);
    response->mutable_vocabulary()->Assign(info.vocabulary.begin(), info.vocabulary.end());
    response->set_max_prompt_words(info.max_prompt_words);
    response->set_max_queue_delay_us(
        absl::ToInt64Microseconds(state_->batcher->options().max_queue_delay));
    response->set_max_message_bytes(state_->max_message_bytes);
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }

 private:
  ServingState* const state_;
};

// One view at mid-schedule: enough to run every code path of a forward pass once.
ScoreRequest WarmUpRequest(const StageInfo& info) {
  ScoreRequest request;
  request.stage = info.stage;
  request.images = ImageBatch(1, 3, info.resolution, info.resolution, 0.5f);
  request.t = {info.schedule.num_timesteps() / 2};
  request.prompt = "warm-up";
  request.noise_seeds = {0};
  if (info.stage > 1) {
    request.lower_images = ImageBatch(1, 3, info.lower_resolution, info.lower_resolution, 0.5f);
    request.s = {info.schedule.num_timesteps() / 2};
  }
  return request;
}

}  // namespace

struct ScorerServer::Impl {
  StageLoader loader;
  ScorerServerOptions options;
  ServingState state;
  std::unique_ptr<ScorerMetrics> metrics;
  std::unique_ptr<ScorerService> service;
  GrpcServer grpc;

  std::thread load_thread;
  absl::Notification loaded;
  absl::Status load_status;  // written before `loaded` is notified

  std::mutex mutex;  // guards `stage`, `batcher` and `shutting_down` against the load thread
  std::unique_ptr<CascadeStage> stage;
  std::unique_ptr<DynamicBatcher> batcher;
  bool shutting_down = false;

  std::atomic<bool> shutdown_started{false};
  absl::Notification stopped;

  void Load();
  absl::Status LoadAndWarmUp();
};

absl::Status ScorerServer::Impl::LoadAndWarmUp() {
  ASSIGN_OR_RETURN(std::unique_ptr<CascadeStage> loaded_stage, loader());
  if (loaded_stage == nullptr) return absl::InternalError("backend: the loader returned no stage");
  StageInfo info = loaded_stage->info();
  if (info.stage != options.stage) {
    return absl::InvalidArgumentError(absl::StrCat("stage: the backend serves stage ", info.stage,
                                                   ", the server was started for stage ",
                                                   options.stage));
  }
  BatcherOptions batching = options.batching;
  if (batching.max_batch == 0) batching.max_batch = info.max_batch;
  if (batching.max_batch > info.max_batch) {
    return absl::InvalidArgumentError(absl::StrCat(
        "max_batch: ", batching.max_batch, " exceeds the backend's max_batch ", info.max_batch));
  }
  RETURN_IF_ERROR(ValidateBatcherOptions(batching));
  info.max_batch = batching.max_batch;
  if (absl::StatusOr<ImageBatch> warm = loaded_stage->Score(WarmUpRequest(info)); !warm.ok()) {
    return absl::Status(warm.status().code(),
                        absl::StrCat("warm-up Score failed: ", warm.status().message()));
  }
  std::lock_guard<std::mutex> lock(mutex);
  if (shutting_down) return absl::CancelledError("shut down while loading");
  stage = std::move(loaded_stage);
  ScorerMetrics* metrics_ptr = metrics.get();
  batcher = std::make_unique<DynamicBatcher>(
      stage.get(), batching, [metrics_ptr](int views) { metrics_ptr->RecordBatch(views); });
  state.stage = stage.get();
  state.batcher = batcher.get();
  state.info = std::move(info);
  state.ready.store(true, std::memory_order_release);
  // After a Shutdown has begun the health service ignores this (it stays NOT_SERVING).
  grpc.SetServing(true);
  return absl::OkStatus();
}

void ScorerServer::Impl::Load() {
  // Backends may throw while loading (LibTorch); the status is the module boundary.
  try {
    load_status = LoadAndWarmUp();
  } catch (const std::exception& e) {
    load_status = absl::InternalError(absl::StrCat("backend: loading threw: ", e.what()));
  }
  loaded.Notify();
}

ScorerServer::ScorerServer(StageLoader loader) : impl_(std::make_unique<Impl>()) {
  impl_->loader = std::move(loader);
}

ScorerServer::ScorerServer(std::unique_ptr<CascadeStage> stage)
    : ScorerServer([shared = std::make_shared<std::unique_ptr<CascadeStage>>(
                        std::move(stage))]() -> absl::StatusOr<std::unique_ptr<CascadeStage>> {
        return std::move(*shared);
      }) {}

ScorerServer::~ScorerServer() { Shutdown(); }

absl::StatusOr<int> ScorerServer::Start(const std::string& address,
                                        const ScorerServerOptions& options) {
  if (impl_->metrics != nullptr) return absl::FailedPreconditionError("Start: already started");
  GrpcServerSpec spec;
  spec.service_name = v1::Scorer::service_full_name();
  spec.max_message_bytes = options.max_message_bytes;
  spec.tls = options.tls;
  spec.channel_args = {
      {GRPC_ARG_MAX_CONNECTION_AGE_MS, kMaxConnectionAgeMs},
      {GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS, int(absl::ToInt64Milliseconds(options.drain_grace))},
      {GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, kMinClientPingIntervalMs}};
  spec.rewrite_undecodable = false;  // Score decodes its own bytes
  spec.serving_at_start = false;     // SERVING once loaded and warmed up
  auto metrics = std::make_unique<ScorerMetrics>(options.stage);
  spec.metrics_address = options.metrics_address;
  spec.metrics = metrics->registry();
  RETURN_IF_ERROR(impl_->grpc.Configure(std::move(spec)));
  impl_->options = options;
  impl_->metrics = std::move(metrics);
  impl_->state.metrics = impl_->metrics.get();
  impl_->state.max_message_bytes = options.max_message_bytes;

  impl_->service = std::make_unique<ScorerService>(&impl_->state);
  ASSIGN_OR_RETURN(const int port, impl_->grpc.Start(address, impl_->service.get()));
  impl_->load_thread = std::thread([impl = impl_.get()] { impl->Load(); });
  return port;
}

absl::Status ScorerServer::WaitUntilReady() {
  if (!impl_->grpc.started()) return absl::FailedPreconditionError("WaitUntilReady: not started");
  impl_->loaded.WaitForNotification();
  return impl_->load_status;
}

// gRPC's own Server::Shutdown(deadline) also waits for clients to close their idle
// connections (up to the deadline), so the drain refuses new calls and waits for the calls in
// flight itself, then closes the server at once.
void ScorerServer::Shutdown() {
  if (impl_->shutdown_started.exchange(true)) return Wait();
  if (impl_->grpc.started()) {
    ServingState& state = impl_->state;
    impl_->grpc.StopHealth();
    if (state.ready.load() && impl_->options.drain_notice > absl::ZeroDuration()) {
      absl::SleepFor(impl_->options.drain_notice);
    }
    state.draining.store(true);
    {
      std::lock_guard<std::mutex> lock(impl_->mutex);
      impl_->shutting_down = true;
      if (impl_->batcher != nullptr) impl_->batcher->Drain();  // stop waiting for company
    }
    {
      absl::MutexLock lock(&state.mutex);
      state.mutex.AwaitWithTimeout(absl::Condition(&state, &ServingState::Idle),
                                   impl_->options.drain_grace);
    }
    // Cancels what is still running after the grace period.
    impl_->grpc.Close();
    if (impl_->load_thread.joinable()) impl_->load_thread.join();
    if (impl_->batcher != nullptr) impl_->batcher->Shutdown();
    impl_->grpc.Wait();
  }
  impl_->stopped.Notify();
}

void ScorerServer::Wait() { impl_->stopped.WaitForNotification(); }

int ScorerServer::metrics_port() const { return impl_->grpc.metrics_port(); }

const ScorerMetrics& ScorerServer::metrics() const { return *impl_->metrics; }

}  // namespace pb
