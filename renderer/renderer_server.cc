#include "renderer/renderer_server.h"

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/server_interceptor.h>
#include <stdlib.h>

#include <algorithm>
#include <cmath>
#include <atomic>
#include <cctype>
#include <filesystem>
#include <map>
#include <mutex>
#include <set>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "common/atomic_file.h"
#include "common/call_gate.h"
#include "common/exception_guard.h"
#include "common/grpc_server.h"
#include "common/tensor_codec.h"
#include "paintbrush/v1/renderer.grpc.pb.h"
#include "renderer/edit_model.h"
#include "renderer/internal/renderer_requests.h"
#include "renderer/model_spec.h"

namespace pb {
namespace {

namespace fs = std::filesystem;
namespace v1 = paintbrush::v1;

constexpr char kDraining[] =
    "renderer is draining for shutdown; open the edit on another renderer (from its last "
    "checkpoint)";

absl::Status Prefixed(const std::string& edit_id, const absl::Status& status) {
  if (status.ok()) return status;
  return absl::Status(status.code(), absl::StrCat("edit \"", edit_id, "\": ", status.message()));
}

// A folder of its own under the system temp dir, removed with everything in it on scope exit.
class TempDir {
 public:
  static absl::StatusOr<TempDir> Create() {
    std::string pattern = (fs::temp_directory_path() / "pb-renderer-XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) {
      return absl::InternalError(absl::StrCat("cannot create a temp folder like ", pattern));
    }
    return TempDir(std::move(pattern));
  }
  TempDir(TempDir&& other) noexcept : path_(std::move(other.path_)) { other.path_.clear(); }
  TempDir(const TempDir&) = delete;
  ~TempDir() {
    std::error_code ignored;
    if (!path_.empty()) fs::remove_all(path_, ignored);
  }
  const std::string& path() const { return path_; }

 private:
  explicit TempDir(std::string path) : path_(std::move(path)) {}
  std::string path_;
};

absl::StatusOr<Mesh> LoadRequestMesh(const v1::OpenRequest& request, const ModelSpec& spec) {
  if (request.mesh().empty()) return LoadMesh(spec.mesh, spec.mesh_limits);
  std::string extension = fs::path(request.mesh_name()).extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  if (extension != ".obj" && extension != ".glb" && extension != ".gltf") {
    return absl::InvalidArgumentError(
        absl::StrCat("mesh_name: \"", request.mesh_name(), "\" must end in .obj, .glb or .gltf"));
  }
  // The loaders read files; nothing beside this copy is read (self_contained).
  ASSIGN_OR_RETURN(TempDir dir, TempDir::Create());
  const std::string path = (fs::path(dir.path()) / ("mesh" + extension)).string();
  RETURN_IF_ERROR(WriteFileAtomic(path, request.mesh()));
  LoadOptions options = spec.mesh_limits;
  options.self_contained = true;
  absl::StatusOr<Mesh> mesh = LoadMesh(path, options);
  // Messages name the client's file, not this host's copy.
  const auto client_named = [&](absl::string_view text) {
    return absl::StrReplaceAll(text, {{path, request.mesh_name()}});
  };
  if (!mesh.ok()) {
    return absl::Status(mesh.status().code(), absl::StrCat("mesh ", request.mesh_name(), ": ",
                                                           client_named(mesh.status().message())));
  }
  for (std::string& warning : mesh->warnings) warning = client_named(warning);
  mesh->source = request.mesh_name();
  return mesh;
}

void EncodeImages(const std::vector<ImageBatch>& stages, int branch, v1::BranchImages* message,
                  absl::Status* status) {
  message->set_branch(branch);
  for (size_t s = 0; s < stages.size() && status->ok(); ++s) {
    *status = EncodeTensor(stages[s], v1::FLOAT32, absl::StrCat(BranchName(branch), "[", s, "]"),
                           message->add_stages());
  }
}

// At most `slots` edits compute at once. One edit's renders and backward passes already use
// every core (torch intra-op threads, the rasterizer's pool); several at once only oversubscribe
// the cores, and OpenMP's spinning teams then slow every edit down many times over.
class ComputeSlots {
 public:
  explicit ComputeSlots(int slots) : free_(std::max(1, slots)) {}
  void Acquire() {
    absl::MutexLock lock(&mutex_);
    mutex_.Await(absl::Condition(
        +[](int* free) { return *free > 0; }, &free_));
    --free_;
  }
  void Release() {
    absl::MutexLock lock(&mutex_);
    ++free_;
  }
  // Holds a slot for its scope, so a failing or throwing call cannot leak one.
  class Lease {
   public:
    explicit Lease(ComputeSlots& slots) : slots_(slots) { slots_.Acquire(); }
    ~Lease() { slots_.Release(); }
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;

   private:
    ComputeSlots& slots_;
  };

 private:
  absl::Mutex mutex_;
  int free_ ABSL_GUARDED_BY(mutex_);
};

// What the handlers and the call observers share with the server.
struct ServerState {
  ServerState(int64_t budget, int compute_slots) : metrics(budget), slots(compute_slots) {}
  RendererMetrics metrics;
  CallGate gate;
  ComputeSlots slots;
};

// Sees one Renderer call from its arrival until its ServerContext is destroyed, which in the
// synchronous server is after the answer has been sent; records it when it ends.
class CallObserver final : public grpc::experimental::Interceptor {
 public:
  CallObserver(RendererMethod method, CallGate::Call call, ServerState* state)
      : method_(method), call_(call), state_(state), arrival_(absl::Now()) {
    state_->gate.Arrive(call_);
    state_->metrics.AddInFlight(1);
  }
  ~CallObserver() override {
    state_->metrics.RecordRequest(method_, code_, absl::Now() - arrival_);
    state_->metrics.AddInFlight(-1);
    state_->gate.Leave(call_);
  }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      code_ = absl::StatusCode(int(methods->GetSendStatus().error_code()));
    }
    methods->Proceed();
  }

 private:
  const RendererMethod method_;
  const CallGate::Call call_;
  ServerState* const state_;
  const absl::Time arrival_;
  absl::StatusCode code_ = absl::StatusCode::kCancelled;  // no answer was sent
};

class CallObserverFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit CallObserverFactory(ServerState* state) : state_(state) {}
  // Health and reflection calls go unobserved: a health Watch stays open for good.
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    RendererMethod method;
    if (!ParseRendererMethod(info->method(), &method)) return nullptr;
    return new CallObserver(
        method, static_cast<const grpc::ServerContextBase*>(info->server_context()), state_);
  }

 private:
  ServerState* const state_;
};

// One open edit. `mutex` serializes its calls; `model` is null while it is being created and
// after a failed Open or a Close.
struct Edit {
  std::mutex mutex;
  std::unique_ptr<EditModel> model;
  int rendered_step = -1;  // the step whose Render the next Apply backpropagates through
  int64_t memory_bytes = 0;
};

class RendererService final : public v1::Renderer::Service {
 public:
  RendererService(int64_t budget, ModelSpecDecoder decode, ServerState* state)
      : budget_(budget), decode_(std::move(decode)), state_(state) {}

  int num_edits() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return int(edits_.size());
  }
  int64_t memory_bytes() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return used_;
  }

  grpc::Status Open(grpc::ServerContext* context, const v1::OpenRequest* request,
                    v1::OpenResponse* response) override {
    return Answer(context, request->edit_id(), [&] { return DoOpen(*request, response); });
  }

  grpc::Status Render(grpc::ServerContext* context, const v1::RenderRequest* request,
                      v1::RenderResponse* response) override {
    return OnEdit(context, request->edit_id(),
                  [&](Edit& e) { return DoRender(e, *request, response); });
  }

  grpc::Status Apply(grpc::ServerContext* context, const v1::ApplyRequest* request,
                     v1::ApplyResponse* response) override {
    return OnEdit(context, request->edit_id(),
                  [&](Edit& e) { return DoApply(e, *request, response); });
  }

  grpc::Status Checkpoint(grpc::ServerContext* context, const v1::CheckpointRequest* request,
                          v1::CheckpointResponse* response) override {
    return OnEdit(context, request->edit_id(), [&](Edit& e) -> absl::Status {
      ASSIGN_OR_RETURN(*response->mutable_checkpoint(), e.model->SaveCheckpoint());
      response->set_step(e.model->step());
      return absl::OkStatus();
    });
  }

  grpc::Status Export(grpc::ServerContext* context, const v1::ExportRequest* request,
                      v1::ExportResponse* response) override {
    return OnEdit(context, request->edit_id(),
                  [&](Edit& e) { return DoExport(e, *request, response); });
  }

  grpc::Status Close(grpc::ServerContext* context, const v1::CloseRequest* request,
                     v1::CloseResponse*) override {
    return Answer(context, request->edit_id(), [&] { return DoClose(request->edit_id()); });
  }

 private:
  static absl::Status NotFound() { return absl::NotFoundError("not open on this renderer"); }

  // Answers with `body`'s status, the edit id in front; a call that arrived during the drain
  // is refused.
  template <typename Body>
  grpc::Status Answer(const grpc::ServerContext* context, const std::string& edit_id, Body body) {
    const absl::Status status =
        state_->gate.Refused(static_cast<const grpc::ServerContextBase*>(context))
            ? absl::UnavailableError(kDraining)
            : GuardExceptions("renderer", body);
    return ToGrpcStatus(Prefixed(edit_id, status));
  }

  // Answer() with `body` run on the open edit `edit_id`, its calls serialized.
  template <typename Body>
  grpc::Status OnEdit(const grpc::ServerContext* context, const std::string& edit_id, Body body) {
    return Answer(context, edit_id, [&]() -> absl::Status {
      std::shared_ptr<Edit> edit;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        auto it = edits_.find(edit_id);
        if (it == edits_.end()) return NotFound();
        edit = it->second;
      }
      std::lock_guard<std::mutex> lock(edit->mutex);
      if (edit->model == nullptr) return NotFound();
      ComputeSlots::Lease slot(state_->slots);
      return body(*edit);
    });
  }

  // The gauges follow every change of edits_ and used_.
  void PublishLocked() { state_->metrics.SetEdits(int(edits_.size()), used_); }

  absl::Status DoClose(const std::string& edit_id) {
    std::shared_ptr<Edit> edit;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto it = edits_.find(edit_id);
      if (it == edits_.end()) return NotFound();
      edit = std::move(it->second);
      edits_.erase(it);
      used_ -= edit->memory_bytes;
      PublishLocked();
    }
    FreeModel(*edit);
    return absl::OkStatus();
  }

  // Waits for a call in flight on `edit` (it holds the shared_ptr), then frees the model; later
  // calls that still hold `edit` find no model and answer NOT_FOUND.
  static void FreeModel(Edit& edit) {
    std::lock_guard<std::mutex> lock(edit.mutex);
    edit.model.reset();
  }

  absl::Status DoOpen(const v1::OpenRequest& request, v1::OpenResponse* response) {
    if (request.edit_id().empty()) return absl::InvalidArgumentError("edit_id: empty");
    ASSIGN_OR_RETURN(ModelSpec spec, decode_(request.model_config_json(), "model_config_json"));
    std::vector<int> resolutions(request.stage_resolutions().begin(),
                                 request.stage_resolutions().end());
    for (size_t i = 0; i < resolutions.size(); ++i)
      if (resolutions[i] < kMinStageResolution || resolutions[i] > kMaxStageResolution)
        return absl::InvalidArgumentError(absl::StrCat("stage_resolutions[", i, "]: must be in [",
                                                       kMinStageResolution, ", ",
                                                       kMaxStageResolution, "], got ", resolutions[i]));
    if (!resolutions.empty()) spec.model.stage_resolutions = std::move(resolutions);
    if (spec.model.stage_resolutions.empty()) {
      return absl::InvalidArgumentError("stage_resolutions: at least one stage");
    }
    const ModelConfig& model = spec.model;
    const int64_t estimate = EstimateEditBytes(model, spec.views);

    // Reserve the id and the memory first, so concurrent Opens cannot both pass the checks;
    // the edit stays locked (and unusable) until its model exists. A replaced edit's memory
    // counts as free: it is released before the new model is built.
    auto edit = std::make_shared<Edit>();
    edit->memory_bytes = estimate;
    std::unique_lock<std::mutex> edit_lock(edit->mutex);
    std::shared_ptr<Edit> replaced;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto it = edits_.find(request.edit_id());
      const bool open = it != edits_.end();
      if (open && !request.replace()) {
        return absl::AlreadyExistsError(
            "already open on this renderer; Close it first or Open with replace");
      }
      const int64_t in_use = used_ - (open ? it->second->memory_bytes : 0);
      // Never fits: deterministic, so RESOURCE_EXHAUSTED, which the coordinator does not retry.
      if (estimate > budget_) {
        return absl::ResourceExhaustedError(absl::StrCat(
            "needs an estimated ", estimate, " bytes, over this renderer's whole memory budget of ",
            budget_, " bytes; make the fields, views or stage resolutions smaller"));
      }
      // Fits once other edits close: transient, so UNAVAILABLE (another renderer, or later).
      if (in_use + estimate > budget_) {
        return absl::UnavailableError(absl::StrCat(
            "needs an estimated ", estimate, " bytes, but ", in_use, " of the memory budget of ",
            budget_, " bytes are in use by ", edits_.size() - (open ? 1 : 0), " other edits"));
      }
      if (open) replaced = std::move(it->second);
      edits_[request.edit_id()] = edit;
      used_ = in_use + estimate;
      PublishLocked();
    }
    if (replaced != nullptr) FreeModel(*replaced);
    // Guarded here too, so a throw cannot leave the reservation above behind.
    absl::Status created = GuardExceptions("Open", [&] { return CreateModel(request, spec, *edit); });
    if (!created.ok()) {
      std::lock_guard<std::mutex> lock(mutex_);
      auto it = edits_.find(request.edit_id());
      if (it != edits_.end() && it->second == edit) {
        edits_.erase(it);
        used_ -= estimate;
        PublishLocked();
      }
      return created;
    }
    const EditModel& created_model = *edit->model;
    const Mesh& mesh = created_model.mesh();
    response->set_num_parameters(created_model.num_parameters());
    response->set_atlas_charts(created_model.atlas_stats().charts);
    response->set_atlas_utilization(created_model.atlas_stats().utilization);
    response->set_step(created_model.step());
    response->set_memory_bytes(estimate);
    response->set_mesh_source(mesh.source);
    response->set_vertices(int64_t(mesh.positions.size()));
    response->set_faces(int64_t(mesh.faces.size()));
    response->set_degenerate_skipped(mesh.degenerate_skipped);
    return absl::OkStatus();
  }

  static absl::Status CreateModel(const v1::OpenRequest& request, const ModelSpec& spec,
                                  Edit& edit) {
    ASSIGN_OR_RETURN(Mesh mesh, LoadRequestMesh(request, spec));
    ASSIGN_OR_RETURN(std::unique_ptr<EditModel> model,
                     EditModel::Create(std::move(mesh), spec.model));
    if (!request.checkpoint().empty()) {
      absl::Status loaded = model->LoadCheckpoint(request.checkpoint());
      if (!loaded.ok()) {
        return absl::Status(loaded.code(), absl::StrCat("checkpoint: ", loaded.message()));
      }
    }
    edit.model = std::move(model);
    return absl::OkStatus();
  }

  static absl::Status CheckStep(const Edit& edit, int step, const char* call) {
    const int at = edit.model->step();
    if (step == at) return absl::OkStatus();
    return absl::FailedPreconditionError(absl::StrCat(
        call, " for step ", step, ", but the model is at step ", at,
        step < at ? " (that step was already applied; not done again)" : " (step is ahead)"));
  }

  static absl::Status DoRender(Edit& edit, const v1::RenderRequest& request,
                               v1::RenderResponse* response) {
    RETURN_IF_ERROR(CheckStep(edit, request.step(), "Render"));
    ASSIGN_OR_RETURN(const std::vector<Camera> cameras, DecodeCameras(request.cameras()));
    ASSIGN_OR_RETURN(const BranchImages images, edit.model->Render(cameras));
    edit.rendered_step = request.step();
    absl::Status status;
    for (int branch = 0; branch < kNumBranches && status.ok(); ++branch) {
      if (images.images[branch].empty()) continue;
      EncodeImages(images.images[branch], branch, response->add_branches(), &status);
    }
    const std::vector<int>& coverage = edit.model->last_coverage();
    response->mutable_coverage()->Assign(coverage.begin(), coverage.end());
    return status;
  }

  static absl::Status DoApply(Edit& edit, const v1::ApplyRequest& request,
                              v1::ApplyResponse* response) {
    RETURN_IF_ERROR(CheckStep(edit, request.step(), "Apply"));
    if (edit.rendered_step != request.step()) {
      return absl::FailedPreconditionError(
          absl::StrCat("Apply for step ", request.step(), " without a Render for that step"));
    }
    ASSIGN_OR_RETURN(const BranchImages gradients, DecodeGradients(request.gradients()));
    ApplyOptions options;
    options.update_localization = request.update_localization();
    options.update_texture = request.update_texture();
    options.update_background = request.update_background();
    ASSIGN_OR_RETURN(const ApplyStats stats, edit.model->Apply(gradients, options));
    edit.rendered_step = -1;
    response->set_grad_norm(stats.grad_norm);
    response->set_step(stats.step);
    return absl::OkStatus();
  }

  static absl::Status DoExport(Edit& edit, const v1::ExportRequest& request,
                               v1::ExportResponse* response) {
    if (request.resolution() < 8 || request.resolution() > 8192) {
      return absl::InvalidArgumentError(
          absl::StrCat("resolution: expected [8, 8192], got ", request.resolution()));
    }
    if (request.dilate_texels() < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("dilate_texels: expected >= 0, got ", request.dilate_texels()));
    }
    ASSIGN_OR_RETURN(const TextureMaps maps, edit.model->BakeMaps(request.resolution()));
    ExportOptions options;
    options.threshold = request.threshold();
    options.dilate_texels = request.dilate_texels();
    options.write_glb = request.glb();
    ASSIGN_OR_RETURN(TempDir dir, TempDir::Create());
    RETURN_IF_ERROR(ExportTextureMaps(dir.path(), maps, edit.model->mesh(),
                                      edit.model->normalization(), options));
    std::vector<fs::path> paths;
    for (const fs::directory_entry& entry : fs::directory_iterator(dir.path())) {
      if (entry.is_regular_file()) paths.push_back(entry.path());
    }
    std::sort(paths.begin(), paths.end());
    for (const fs::path& path : paths) {
      v1::File* file = response->add_files();
      file->set_name(path.filename().string());
      ASSIGN_OR_RETURN(*file->mutable_data(), ReadFile(path.string()));
    }
    return absl::OkStatus();
  }

  const int64_t budget_;
  const ModelSpecDecoder decode_;
  ServerState* const state_;
  mutable std::mutex mutex_;  // guards edits_ and used_
  std::map<std::string, std::shared_ptr<Edit>> edits_;
  int64_t used_ = 0;
};

}  // namespace

struct RendererServer::Impl {
  RendererServerOptions options;
  // Declared before the server: calls cancelled by its shutdown still record into them.
  std::unique_ptr<ServerState> state;
  std::unique_ptr<RendererService> service;
  GrpcServer grpc;
  std::atomic<bool> shutdown_started{false};
  absl::Notification stopped;
};

RendererServer::RendererServer() : impl_(std::make_unique<Impl>()) {}

RendererServer::~RendererServer() { Shutdown(); }

absl::StatusOr<int> RendererServer::Start(const std::string& address,
                                          const RendererServerOptions& options) {
  if (impl_->service != nullptr) return absl::FailedPreconditionError("Start: already started");
  if (options.memory_budget_bytes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("memory_budget_bytes: expected > 0, got ", options.memory_budget_bytes));
  }
  if (!options.decode_model_spec) {
    return absl::InvalidArgumentError("decode_model_spec: the config decoder is not set");
  }
  GrpcServerSpec spec;
  spec.service_name = v1::Renderer::service_full_name();
  spec.max_message_bytes = options.max_message_bytes;
  spec.tls = options.tls;
  // Made at Start, when the state it records into exists.
  spec.interceptors.push_back([impl = impl_.get()] {
    return std::make_unique<CallObserverFactory>(impl->state.get());
  });
  auto state = std::make_unique<ServerState>(options.memory_budget_bytes, options.compute_slots);
  spec.metrics_address = options.metrics_address;
  spec.metrics = state->metrics.registry();
  RETURN_IF_ERROR(impl_->grpc.Configure(std::move(spec)));
  impl_->options = options;
  impl_->state = std::move(state);
  impl_->service =
      std::make_unique<RendererService>(options.memory_budget_bytes, options.decode_model_spec,
                                        impl_->state.get());
  return impl_->grpc.Start(address, impl_->service.get());
}

// gRPC's own Server::Shutdown(deadline) also waits, up to the deadline, for every client to
// close its connection, which a hung or partitioned one never does. So the drain refuses new
// calls and waits for the calls in flight itself, then closes the server at once.
void RendererServer::Shutdown() {
  if (impl_->shutdown_started.exchange(true)) return Wait();
  if (impl_->state != nullptr) impl_->grpc.Drain(impl_->state->gate, impl_->options.drain_grace);
  impl_->stopped.Notify();
}

void RendererServer::Wait() { impl_->stopped.WaitForNotification(); }

int RendererServer::num_edits() const {
  return impl_->service == nullptr ? 0 : impl_->service->num_edits();
}

int64_t RendererServer::memory_bytes() const {
  return impl_->service == nullptr ? 0 : impl_->service->memory_bytes();
}

int RendererServer::metrics_port() const { return impl_->grpc.metrics_port(); }

const RendererMetrics& RendererServer::metrics() const { return impl_->state->metrics; }

}  // namespace pb
