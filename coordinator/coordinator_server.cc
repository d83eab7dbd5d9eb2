#include "coordinator/coordinator_server.h"

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "common/call_gate.h"
#include "common/exception_guard.h"
#include "common/grpc_server.h"
#include "paintbrush/v1/coordinator.grpc.pb.h"

namespace pb {
namespace {

namespace v1 = paintbrush::v1;

constexpr int kDefaultPageSize = 100, kMaxPageSize = 1000;

v1::EditState ToProto(EditState s) {
  switch (s) {
    case EditState::kQueued:
      return v1::QUEUED;
    case EditState::kRunning:
      return v1::RUNNING;
    case EditState::kSucceeded:
      return v1::SUCCEEDED;
    case EditState::kFailed:
      return v1::FAILED;
    case EditState::kCancelled:
      return v1::CANCELLED;
  }
  return v1::EDIT_STATE_UNSPECIFIED;
}

void ToProto(const EditView& v, v1::EditStatus* out) {
  out->set_edit_id(v.record.id);
  out->set_state(ToProto(v.record.state));
  out->set_step(v.record.step);
  out->set_total_steps(v.record.total_steps);
  for (double l : v.losses) out->add_losses(l);
  out->set_eta_seconds(v.eta_seconds);
  out->set_steps_per_second(v.steps_per_second);
  out->set_error(v.record.error);
  out->set_renderer(v.record.renderer);
  out->set_attempts(v.record.attempts);
  out->set_created_unix_ms(v.record.created_ms);
  out->set_updated_unix_ms(v.record.updated_ms);
  out->set_prompt(v.prompt);
  out->set_queue_position(v.queue_position);
}

class EditServiceImpl final : public v1::EditService::Service {
 public:
  EditServiceImpl(EditScheduler* scheduler, CallGate* calls, std::vector<std::string> tokens)
      : scheduler_(scheduler), calls_(calls), tokens_(std::move(tokens)) {}

  grpc::Status Submit(grpc::ServerContext* context, const v1::SubmitRequest* request,
                      v1::SubmitResponse* response) override {
    return Guard(*context, "Submit", [&]() -> absl::Status {
      SubmitSpec spec;
      spec.edit_id = request->edit_id();
      spec.config_json = request->spec().config_json();
      spec.mesh_bytes = request->spec().mesh();
      spec.mesh_name = request->spec().mesh_name();
      spec.output_name = request->output_name();
      ASSIGN_OR_RETURN(const EditView view, scheduler_->Submit(spec));
      ToProto(view, response->mutable_status());
      std::fprintf(stderr, "coordinator: submitted %s (%d steps)\n", view.record.id.c_str(),
                   view.record.total_steps);
      return absl::OkStatus();
    });
  }

  grpc::Status Get(grpc::ServerContext* context, const v1::GetRequest* request,
                   v1::GetResponse* response) override {
    return Guard(*context, "Get", [&]() -> absl::Status {
      ASSIGN_OR_RETURN(const EditView view, scheduler_->Get(request->edit_id()));
      ToProto(view, response->mutable_status());
      if (request->include_files() && view.record.state == EditState::kSucceeded) {
        ASSIGN_OR_RETURN(const auto files, scheduler_->Files(request->edit_id()));
        for (const auto& [name, data] : files) {
          v1::File* f = response->add_files();
          f->set_name(name);
          f->set_data(data);
        }
      }
      return absl::OkStatus();
    });
  }

  grpc::Status Watch(grpc::ServerContext* context, const v1::WatchRequest* request,
                     grpc::ServerWriter<v1::EditStatus>* writer) override {
    grpc::Status status;
    const absl::Status thrown = GuardExceptions("Watch", [&] {
      status = DoWatch(context, request, writer);
      return absl::OkStatus();
    });
    return thrown.ok() ? status : ToGrpcStatus(thrown);
  }

  grpc::Status DoWatch(grpc::ServerContext* context, const v1::WatchRequest* request,
                       grpc::ServerWriter<v1::EditStatus>* writer) {
    if (absl::Status auth = CheckBearerToken(*context, tokens_, "Watch"); !auth.ok()) {
      return ToGrpcStatus(auth);
    }
    // Not tracked as in flight: a stream lasts as long as its edit, and a drain ends it.
    absl::StatusOr<EditView> view = scheduler_->Get(request->edit_id());
    if (!view.ok()) return ToGrpcStatus(view.status());
    while (true) {
      v1::EditStatus message;
      ToProto(*view, &message);
      if (!writer->Write(message)) return grpc::Status::OK;  // the client went away
      if (IsTerminal(view->record.state)) return grpc::Status::OK;
      uint64_t seen = view->version;
      while (true) {
        if (context->IsCancelled()) return grpc::Status::CANCELLED;
        if (calls_->draining())
          return grpc::Status(grpc::StatusCode::UNAVAILABLE,
                              "coordinator is shutting down; watch again");
        view = scheduler_->WaitForChange(request->edit_id(), seen, absl::Milliseconds(500));
        if (!view.ok()) return ToGrpcStatus(view.status());
        // An ended edit's view may come from the store (version 0): send it and stop.
        if (view->version > seen || IsTerminal(view->record.state)) break;
      }
    }
  }

  grpc::Status Cancel(grpc::ServerContext* context, const v1::CancelRequest* request,
                      v1::CancelResponse* response) override {
    return Guard(*context, "Cancel", [&]() -> absl::Status {
      ASSIGN_OR_RETURN(const EditView view, scheduler_->Cancel(request->edit_id()));
      ToProto(view, response->mutable_status());
      std::fprintf(stderr, "coordinator: cancel %s: %s\n", request->edit_id().c_str(),
                   EditStateName(view.record.state));
      return absl::OkStatus();
    });
  }

  grpc::Status List(grpc::ServerContext* context, const v1::ListRequest* request,
                    v1::ListResponse* response) override {
    return Guard(*context, "List", [&]() -> absl::Status {
      const int size = request->page_size() == 0 ? kDefaultPageSize : request->page_size();
      if (size < 0 || size > kMaxPageSize)
        return absl::InvalidArgumentError(
            absl::StrCat("page_size: expected 0 to ", kMaxPageSize, ", got ", size));
      std::optional<EditState> state;
      switch (request->state()) {
        case v1::EDIT_STATE_UNSPECIFIED:
          break;
        case v1::QUEUED:
          state = EditState::kQueued;
          break;
        case v1::RUNNING:
          state = EditState::kRunning;
          break;
        case v1::SUCCEEDED:
          state = EditState::kSucceeded;
          break;
        case v1::FAILED:
          state = EditState::kFailed;
          break;
        case v1::CANCELLED:
          state = EditState::kCancelled;
          break;
        default:
          return absl::InvalidArgumentError(
              absl::StrCat("state: unknown value ", request->state()));
      }
      // One more than asked tells whether another page follows.
      ASSIGN_OR_RETURN(std::vector<EditView> views,
                       scheduler_->List(state, size + 1, request->page_token()));
      const bool more = int(views.size()) > size;
      if (more) views.resize(size);
      for (const EditView& v : views) ToProto(v, response->add_edits());
      if (more) response->set_next_page_token(views.back().record.id);
      return absl::OkStatus();
    });
  }

 private:
  // Authenticates the call, then runs it as in flight unless the server is draining.
  template <typename F>
  grpc::Status Guard(const grpc::ServerContext& context, const char* method, F&& body) {
    if (absl::Status auth = CheckBearerToken(context, tokens_, method); !auth.ok()) {
      return ToGrpcStatus(auth);
    }
    CallGate::Visit visit(*calls_, &context);
    return ToGrpcStatus(calls_->Refused(&context)
                            ? absl::UnavailableError("coordinator is shutting down")
                            : GuardExceptions(method, body));
  }

  EditScheduler* scheduler_;
  CallGate* calls_;
  const std::vector<std::string> tokens_;
};

}  // namespace

struct CoordinatorServer::Impl {
  EditScheduler* scheduler;
  CoordinatorServerOptions options;
  CallGate calls;
  std::unique_ptr<EditServiceImpl> service;
  GrpcServer grpc;
  std::atomic<bool> shutdown_started{false};
  absl::Notification stopped;
};

CoordinatorServer::CoordinatorServer(EditScheduler* scheduler) : impl_(std::make_unique<Impl>()) {
  impl_->scheduler = scheduler;
}

CoordinatorServer::~CoordinatorServer() { Shutdown(); }

absl::StatusOr<int> CoordinatorServer::Start(const std::string& address,
                                             const CoordinatorServerOptions& options) {
  if (impl_->grpc.started())
    return absl::FailedPreconditionError("coordinator: already started");
  GrpcServerSpec spec;
  spec.service_name = v1::EditService::service_full_name();
  spec.max_message_bytes = options.max_message_bytes;
  spec.tls = options.tls;
  spec.address_name = "coordinator";
  spec.metrics_address = options.metrics_address;
  spec.metrics = options.metrics;
  spec.on_call_end = options.on_call_end;
  RETURN_IF_ERROR(impl_->grpc.Configure(std::move(spec)));
  impl_->options = options;
  impl_->service =
      std::make_unique<EditServiceImpl>(impl_->scheduler, &impl_->calls, options.bearer_tokens);
  return impl_->grpc.Start(address, impl_->service.get());
}

// As in the renderer: Server::Shutdown(deadline) would also wait for idle client connections,
// so the drain waits for the calls in flight itself and then closes at once.
void CoordinatorServer::Shutdown() {
  if (impl_->shutdown_started.exchange(true)) return Wait();
  impl_->grpc.Drain(impl_->calls, impl_->options.drain_grace);
  impl_->stopped.Notify();
}

void CoordinatorServer::Wait() { impl_->stopped.WaitForNotification(); }

int CoordinatorServer::metrics_port() const { return impl_->grpc.metrics_port(); }

}  // namespace pb
