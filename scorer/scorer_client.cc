#include "scorer/scorer_client.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/blocking_counter.h"
#include "common/tensor_codec.h"
#include "paintbrush/v1/scorer.grpc.pb.h"
#include "scorer/score_request_codec.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

// Pings keep long forward passes' connections alive through NATs and proxies, and find dead
// ones; the server allows one every 10 s (scorer_server.cc).
constexpr int kKeepaliveTimeoutMs = 10 * 1000;
constexpr absl::Duration kMaxConnectBackoff = absl::Seconds(1);

// Score is a pure function of its request, so UNAVAILABLE (a replica loading, draining or
// gone) is safe to retry. waitForReady queues calls while no replica is connected instead of
// failing them at once.
constexpr char kMethodConfig[] =
    R"("methodConfig":[{"name":[{"service":"paintbrush.v1.Scorer"}],"waitForReady":true,)"
    R"("retryPolicy":{"maxAttempts":3,"initialBackoff":"0.1s","maxBackoff":"1s",)"
    R"("backoffMultiplier":2,"retryableStatusCodes":["UNAVAILABLE"]}}])";
// A dns: name resolves to every ready replica (a headless Service); spread calls over them
// and skip those whose health is not SERVING (gRFC A17, round_robin only).
constexpr char kBalancingConfig[] =
    R"("loadBalancingConfig":[{"round_robin":{}}],)"
    R"("healthCheckConfig":{"serviceName":"paintbrush.v1.Scorer"},)";

absl::Status FromGrpcStatus(const grpc::Status& status, const std::string& target) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(absl::StatusCode(int(status.error_code())),
                      absl::StrCat("scorer ", target, ": ", status.error_message()));
}

// Calls wait for a connection (waitForReady), so one that never came ends in a bare "Deadline
// Exceeded"; say what usually keeps it from coming.
std::string NoConnectionHint(grpc::Channel& channel, const ClientOptions& options) {
  if (channel.GetState(/*try_to_connect=*/false) != GRPC_CHANNEL_TRANSIENT_FAILURE) return "";
  return options.tls.enabled()
             ? " (no connection: the scorer is down or unreachable, or the TLS handshake failed; "
               "check --tls-ca and the client certificate)"
             : " (no connection: the scorer is down or unreachable, or it serves TLS to this "
               "plaintext client)";
}

absl::StatusOr<StageInfo> InfoFromMessage(const v1::InfoResponse& message,
                                          const std::string& target) {
  StageInfo info;
  info.stage = message.stage();
  info.resolution = message.resolution();
  info.lower_resolution = message.lower_resolution();
  info.schedule.name = message.schedule();
  info.schedule.alphas_cumprod.assign(message.alphas_cumprod().begin(),
                                      message.alphas_cumprod().end());
  info.model_id = message.model_id();
  info.max_batch = message.max_batch();
  info.vocabulary.assign(message.vocabulary().begin(), message.vocabulary().end());
  info.max_prompt_words = message.max_prompt_words();
  const bool abar_ok =
      std::all_of(info.schedule.alphas_cumprod.begin(), info.schedule.alphas_cumprod.end(),
                  [](double a) { return a > 0.0 && a <= 1.0; });
  if (info.stage < 1 || info.resolution < 1 || info.max_batch < 1 ||
      info.schedule.alphas_cumprod.empty() || !abar_ok) {
    return absl::FailedPreconditionError(
        absl::StrCat("scorer ", target, ": Info is not a usable stage description (stage ",
                     info.stage, ", resolution ", info.resolution, ", max_batch ", info.max_batch,
                     ", ", info.schedule.alphas_cumprod.size(),
                     " alphas_cumprod values in (0,1]: ", abar_ok ? "yes" : "no", ")"));
  }
  return info;
}

class RemoteStage final : public CascadeStage {
 public:
  RemoteStage(std::string target, ClientOptions options, std::shared_ptr<grpc::Channel> channel,
              StageInfo info, int64_t server_max_message_bytes)
      : target_(std::move(target)),
        options_(options),
        channel_(std::move(channel)),
        stub_(v1::Scorer::NewStub(channel_)),
        info_(std::move(info)),
        send_limit_(std::min<int64_t>(options.max_message_bytes, server_max_message_bytes)) {}

  const StageInfo& info() const override { return info_; }
  bool ComputesHere() const override { return false; }

  absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) override {
    v1::ScoreRequest message;
    RETURN_IF_ERROR(Encode(request, &message));
    v1::ScoreResponse response;
    RETURN_IF_ERROR(CallWithRetries(message, &response, absl::OkStatus(), 0));
    return Decode(request, response);
  }

  // All requests are in flight at once, so the server's batcher can merge them.
  std::vector<absl::StatusOr<ImageBatch>> ScoreMany(
      const std::vector<const ScoreRequest*>& requests) override {
    struct Call {
      grpc::ClientContext context;
      v1::ScoreRequest message;
      v1::ScoreResponse response;
      absl::Status status;
    };
    std::vector<Call> calls(requests.size());
    int launched = 0;
    for (size_t i = 0; i < requests.size(); ++i) {
      calls[i].status = Encode(*requests[i], &calls[i].message);
      if (calls[i].status.ok()) ++launched;
    }
    absl::BlockingCounter pending(launched);
    const auto deadline = absl::ToChronoTime(absl::Now() + options_.timeout);
    for (Call& call : calls) {
      if (!call.status.ok()) continue;
      call.context.set_deadline(deadline);
      stub_->async()->Score(&call.context, &call.message, &call.response,
                            [this, &call, &pending](grpc::Status status) {
                              call.status = FromGrpcStatus(status, target_);
                              pending.DecrementCount();
                            });
    }
    pending.Wait();
    std::vector<absl::StatusOr<ImageBatch>> results;
    results.reserve(requests.size());
    for (size_t i = 0; i < requests.size(); ++i) {
      // The first attempts went out together; the few that failed retry one by one.
      if (Retryable(calls[i].status))
        calls[i].status = CallWithRetries(calls[i].message, &calls[i].response, calls[i].status, 1);
      if (!calls[i].status.ok()) {
        results.push_back(calls[i].status);
      } else {
        results.push_back(Decode(*requests[i], calls[i].response));
      }
    }
    return results;
  }

 private:
  static bool Retryable(const absl::Status& status) {
    return absl::IsUnavailable(status) || absl::IsDeadlineExceeded(status);
  }

  // Attempts `done`.. of one call; `last` is the status of attempt done - 1 (if any).
  absl::Status CallWithRetries(const v1::ScoreRequest& message, v1::ScoreResponse* response,
                               absl::Status last, int done) {
    for (int attempt = done; attempt < std::max(1, options_.attempts); ++attempt) {
      if (attempt > 0 && options_.on_retry) options_.on_retry(last);
      grpc::ClientContext context;
      context.set_deadline(absl::ToChronoTime(absl::Now() + options_.timeout));
      last = FromGrpcStatus(stub_->Score(&context, message, response), target_);
      if (!Retryable(last)) return last;
    }
    return absl::Status(last.code(), absl::StrCat(last.message(), " (after ",
                                                  std::max(1, options_.attempts), " attempts)"));
  }

  absl::Status Encode(const ScoreRequest& request, v1::ScoreRequest* message) const {
    RETURN_IF_ERROR(
        EncodeScoreRequest(request, options_.float16_images ? v1::FLOAT16 : v1::FLOAT32, message));
    message->set_response_dtype(options_.float16_residuals ? v1::FLOAT16 : v1::FLOAT32);
    // Fail here, with the reason, rather than with the transport's bare RESOURCE_EXHAUSTED.
    const size_t bytes = message->ByteSizeLong();
    if (int64_t(bytes) > send_limit_) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "scorer ", target_, ": request of ", request.images.batch, " views is ", bytes,
          " bytes, over the max_message_bytes ", send_limit_, "; send fewer views per call"));
    }
    return absl::OkStatus();
  }

  absl::StatusOr<ImageBatch> Decode(const ScoreRequest& request,
                                    const v1::ScoreResponse& response) const {
    absl::StatusOr<ImageBatch> residuals = DecodeTensor(response.residuals(), "residuals");
    if (!residuals.ok()) {
      return absl::InternalError(
          absl::StrCat("scorer ", target_, ": bad response: ", residuals.status().message()));
    }
    if (residuals->batch != request.images.batch || residuals->channels != 3 ||
        residuals->height != info_.resolution || residuals->width != info_.resolution) {
      return absl::InternalError(absl::StrCat(
          "scorer ", target_, ": residuals are [", residuals->batch, ",", residuals->channels, ",",
          residuals->height, ",", residuals->width, "], expected [", request.images.batch, ",3,",
          info_.resolution, ",", info_.resolution, "]"));
    }
    return residuals;
  }

  const std::string target_;
  const ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Scorer::Stub> stub_;
  const StageInfo info_;
  const int64_t send_limit_;
};

}  // namespace

std::string ScorerTarget(const std::string& addresses) {
  if (addresses.find(":///") != std::string::npos || absl::StartsWith(addresses, "ipv4:") ||
      absl::StartsWith(addresses, "ipv6:") || absl::StartsWith(addresses, "unix:"))
    return addresses;
  return addresses.find(',') == std::string::npos ? addresses : absl::StrCat("ipv4:", addresses);
}

absl::StatusOr<std::unique_ptr<CascadeStage>> ConnectScorer(const std::string& target,
                                                            const ClientOptions& options) {
  if (options.max_message_bytes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_message_bytes: expected > 0, got ", options.max_message_bytes));
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_message_bytes);
  args.SetMaxSendMessageSize(options.max_message_bytes);
  // gRPC stops retrying a call once it has sent more than this (256 KiB by default), and one
  // 256^2 render alone is 768 KiB.
  args.SetInt(GRPC_ARG_PER_RPC_RETRY_BUFFER_SIZE, options.max_message_bytes);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, int(absl::ToInt64Milliseconds(options.keepalive_time)));
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, kKeepaliveTimeoutMs);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);  // a forward pass may take minutes
  // Several replicas (a dns: name, or an ipv4:/ipv6: address list): balance and health-check.
  const bool balanced = absl::StartsWith(target, "dns:") || absl::StartsWith(target, "ipv4:") ||
                        absl::StartsWith(target, "ipv6:");
  args.SetServiceConfigJSON(
      absl::StrCat("{", balanced ? kBalancingConfig : "", kMethodConfig, "}"));
  ASSIGN_OR_RETURN(std::shared_ptr<grpc::Channel> channel,
                   MakeChannel(target, options.tls, std::move(args)));
  std::unique_ptr<v1::Scorer::Stub> stub = v1::Scorer::NewStub(channel);

  const absl::Time deadline = absl::Now() + options.connect_timeout;
  absl::Duration backoff = absl::Milliseconds(50);
  v1::InfoResponse info;
  while (true) {
    grpc::ClientContext context;
    context.set_deadline(absl::ToChronoTime(deadline));
    const grpc::Status status = stub->Info(&context, v1::InfoRequest(), &info);
    if (status.ok()) break;
    // UNAVAILABLE: still loading (or no replica yet); anything else will not get better.
    if (status.error_code() != grpc::StatusCode::UNAVAILABLE || absl::Now() + backoff >= deadline) {
      return absl::Status(
          absl::StatusCode(int(status.error_code())),
          absl::StrCat("scorer ", target, ": no ready scorer within ",
                       absl::FormatDuration(options.connect_timeout), ": ", status.error_message(),
                       NoConnectionHint(*channel, options)));
    }
    absl::SleepFor(backoff);
    backoff = std::min(2 * backoff, kMaxConnectBackoff);
  }
  ASSIGN_OR_RETURN(StageInfo stage_info, InfoFromMessage(info, target));
  const int64_t server_limit =
      info.max_message_bytes() > 0 ? info.max_message_bytes() : options.max_message_bytes;
  return std::unique_ptr<CascadeStage>(std::make_unique<RemoteStage>(
      target, options, std::move(channel), std::move(stage_info), server_limit));
}

}  // namespace pb
