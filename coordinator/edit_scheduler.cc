#include "coordinator/edit_scheduler.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <mutex>
#include <random>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "common/atomic_file.h"
#include "common/exception_guard.h"
#include "coordinator/edit_config.h"
#include "coordinator/edit_loop.h"
#include "coordinator/pooled_renderer.h"
#include "coordinator/prompts.h"
#include "coordinator/renderer_pool.h"
#include "renderer/mesh.h"

namespace pb {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// The files of a finished edit a client gets back (the checkpoint and the mesh stay).
constexpr const char* kOutputFiles[] = {"localization.exr", "localization.png", "texture.png", "background.png",
                                        "result.glb",       "progress.png",     "edit.json"};

// Holds SubmitSpec::output_name in the edit's folder, so a restarted coordinator still copies there.
constexpr char kOutputNameFile[] = "output_name";

// A view of a shared scorer pool as the one stage an EditLoop owns; times each fan-out.
class PooledStage final : public CascadeStage {
 public:
  PooledStage(std::shared_ptr<CascadeStage> pool, std::function<void(int, double)> on_fanout)
      : pool_(std::move(pool)), on_fanout_(std::move(on_fanout)) {}
  const StageInfo& info() const override { return pool_->info(); }
  bool ComputesHere() const override { return pool_->ComputesHere(); }
  absl::StatusOr<ImageBatch> Score(const ScoreRequest& request) override { return pool_->Score(request); }
  std::vector<absl::StatusOr<ImageBatch>> ScoreMany(const std::vector<const ScoreRequest*>& requests) override {
    const auto t0 = Clock::now();
    auto out = pool_->ScoreMany(requests);
    if (on_fanout_) on_fanout_(pool_->info().stage, std::chrono::duration<double>(Clock::now() - t0).count());
    return out;
  }

 private:
  std::shared_ptr<CascadeStage> pool_;
  std::function<void(int, double)> on_fanout_;
};

std::string NewEditId() {
  static std::mutex mutex;
  static std::mt19937_64 rng(std::random_device{}() ^ uint64_t(absl::ToUnixNanos(absl::Now())));
  std::lock_guard<std::mutex> lock(mutex);
  return absl::StrFormat("e-%016x", rng());
}

// A relative path that stays inside its base: no absolute paths, no "..", no empty parts.
absl::Status ValidateRelativePath(const std::string& field, const std::string& path) {
  if (path.empty() || path.size() > 200)
    return absl::InvalidArgumentError(absl::StrCat(field, ": expected 1 to 200 characters"));
  if (path.front() == '/') return absl::InvalidArgumentError(absl::StrCat(field, ": \"", path, "\" is absolute"));
  for (const auto& part : fs::path(path)) {
    const std::string p = part.string();
    if (p == ".." || p == "." || p.empty())
      return absl::InvalidArgumentError(absl::StrCat(field, ": \"", path, "\" leaves its folder (\"", p, "\")"));
    for (char ch : p)
      if (!(absl::ascii_isalnum(ch) || ch == '-' || ch == '_' || ch == '.'))
        return absl::InvalidArgumentError(absl::StrCat(field, ": \"", path, "\" has a character other than "
                                                       "letters, digits, '-', '_', '.' and '/'"));
  }
  return absl::OkStatus();
}

absl::StatusOr<EditConfig> ParseConfig(const std::string& json, const std::string& source) {
  EditConfig config;
  RETURN_IF_ERROR(MergeEditConfig(json, source, config));
  return config;
}

// What a client may not ask for, whatever the config schema allows.
absl::Status CheckLimits(const EditConfig& c, const EditLimits& l) {
  auto over = [](const char* key, int64_t v, int64_t max) {
    return absl::InvalidArgumentError(absl::StrCat("spec.config_json: ", key, " = ", v, " is over this "
                                                   "coordinator's limit of ", max));
  };
  if (c.steps > l.max_steps) return over("steps", c.steps, l.max_steps);
  if (c.views > l.max_views) return over("views", c.views, l.max_views);
  if (c.model.texture_resolution > l.max_texture_resolution)
    return over("texture_resolution", c.model.texture_resolution, l.max_texture_resolution);
  if (c.export_resolution > l.max_export_resolution)
    return over("export.resolution", c.export_resolution, l.max_export_resolution);
  if (c.mesh_limits.max_faces > l.max_mesh_faces) return over("mesh_limits.max_faces", c.mesh_limits.max_faces, l.max_mesh_faces);
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateEditId(const std::string& id) {
  const bool ok = !id.empty() && id.size() <= 63 && (absl::ascii_islower(id[0]) || absl::ascii_isdigit(id[0])) &&
                  std::all_of(id.begin(), id.end(), [](char c) {
                    return absl::ascii_islower(c) || absl::ascii_isdigit(c) || c == '-';
                  });
  if (!ok)
    return absl::InvalidArgumentError(absl::StrCat("edit_id \"", id, "\": expected [a-z0-9][a-z0-9-]{0,62}"));
  return absl::OkStatus();
}

struct EditScheduler::Impl {
  // In-memory state of an edit this process has touched.
  struct Live {
    JobRecord record;
    std::vector<double> losses;
    double rate = 0, eta = -1;
    std::string prompt;
    std::string output_name;
    uint64_t version = 1;
    bool cancel = false;
    bool ended = false;  // listed in Impl::ended
    int watchers = 0;    // WaitForChange calls holding this entry
  };

  SchedulerOptions options;
  std::unique_ptr<JobStore> store;
  std::unique_ptr<RendererPool> pool;

  std::mutex submit_mutex;  // one Submit at a time: id checks, files and the insert go together
  mutable std::mutex mutex;
  mutable std::condition_variable changed;  // any Live changed, or the queue did
  std::map<std::string, Live> live;
  std::deque<std::string> queue;
  // Ended edits in the order they ended; all but the newest keep_ended_views are dropped from
  // `live` (the store still answers for them), so a long-running coordinator does not grow.
  std::deque<std::string> ended;
  int running = 0;
  bool shutdown = false;
  std::vector<std::thread> workers;

  fs::path EditDir(const std::string& id) const { return fs::path(options.data_dir) / "edits" / id; }

  EditView ViewOf(const Live& l) const {  // mutex held
    EditView v;
    v.record = l.record;
    v.losses = l.losses;
    v.steps_per_second = l.rate;
    v.eta_seconds = l.eta;
    v.prompt = l.prompt;
    v.version = l.version;
    if (l.record.state == EditState::kQueued) {
      auto it = std::find(queue.begin(), queue.end(), l.record.id);
      v.queue_position = it == queue.end() ? 0 : int(it - queue.begin()) + 1;
    }
    return v;
  }

  EditView ViewOfRecord(const JobRecord& r) const {
    EditView v;
    v.record = r;
    if (auto c = ParseConfig(r.config_json, r.id); c.ok())
      if (auto p = BuildPrompts(c->prompt); p.ok()) v.prompt = p->texture;
    return v;
  }

  // Persists `l.record` and wakes watchers (mutex held).
  void Commit(Live& l) {
    ++l.version;
    if (IsTerminal(l.record.state) && !l.ended) {
      l.ended = true;
      ended.push_back(l.record.id);
    }
    if (absl::Status st = store->Update(l.record); !st.ok())
      std::fprintf(stderr, "coordinator: edit %s: %s\n", l.record.id.c_str(), std::string(st.message()).c_str());
    changed.notify_all();
  }

  // Drops the oldest ended edits' views beyond keep_ended_views, unless a watcher holds one (mutex held).
  void EvictEndedLocked() {
    while (ended.size() > size_t(std::max(0, options.keep_ended_views))) {
      auto it = live.find(ended.front());
      if (it != live.end() && it->second.watchers > 0) break;
      if (it != live.end()) live.erase(it);
      ended.pop_front();
    }
  }

  Live& Track(const JobRecord& r, const std::string& output_name) {  // mutex held
    Live& l = live[r.id];
    l.record = r;
    l.output_name = output_name;
    if (auto c = ParseConfig(r.config_json, r.id); c.ok())
      if (auto p = BuildPrompts(c->prompt); p.ok()) l.prompt = p->texture;
    return l;
  }

  void Worker() {
    while (true) {
      std::string id;
      {
        std::unique_lock<std::mutex> lock(mutex);
        changed.wait(lock, [&] { return shutdown || !queue.empty(); });
        if (shutdown) return;
        id = queue.front();
        queue.pop_front();
        ++running;
        changed.notify_all();  // queue positions moved
      }
      // An exception would end the process and every edit in it: it fails this edit only.
      if (absl::Status thrown = GuardExceptions("coordinator", [&] {
            RunEdit(id);
            return absl::OkStatus();
          });
          !thrown.ok())
        Finish(id, EditState::kFailed, std::string(thrown.message()));
      std::lock_guard<std::mutex> lock(mutex);
      --running;
      changed.notify_all();
    }
  }

  // Ends the edit in `state` (mutex not held).
  void Finish(const std::string& id, EditState state, const std::string& error) {
    std::lock_guard<std::mutex> lock(mutex);
    Live& l = live[id];
    l.record.state = state;
    l.record.error = error;
    if (state != EditState::kSucceeded) l.eta = -1;
    else l.eta = 0;
    Commit(l);
  }

  void RunEdit(const std::string& id) {
    JobRecord record;
    std::string output_name;
    {
      std::lock_guard<std::mutex> lock(mutex);
      Live& l = live[id];
      if (l.cancel) {
        l.record.state = EditState::kCancelled;
        Commit(l);
        return;
      }
      record = l.record;
      output_name = l.output_name;
    }
    auto config = ParseConfig(record.config_json, id);
    if (!config.ok()) return Finish(id, EditState::kFailed, std::string(config.status().message()));
    std::string mesh_bytes;
    if (!record.mesh_file.empty()) {
      auto bytes = ReadFile((fs::path(options.data_dir) / record.mesh_file).string());
      if (!bytes.ok()) return Finish(id, EditState::kFailed, std::string(bytes.status().message()));
      mesh_bytes = std::move(bytes).value();
    }
    const std::string out_dir = (fs::path(options.data_dir) / record.out_dir).string();
    absl::Duration backoff = absl::Milliseconds(200);
    std::string last_error;

    while (true) {
      if (EndedBeforeAttempt(id, last_error)) return;
      auto address = pool->Acquire();
      if (!address.ok()) {  // no renderer up: wait for one, this is not the edit's fault
        last_error = std::string(address.status().message());
        std::unique_lock<std::mutex> lock(mutex);
        changed.wait_for(lock, std::chrono::milliseconds(500), [&] { return shutdown || live[id].cancel; });
        continue;
      }
      {
        std::lock_guard<std::mutex> lock(mutex);
        Live& l = live[id];
        l.record.state = EditState::kRunning;
        l.record.renderer = *address;
        ++l.record.attempts;
        l.record.error.clear();
        Commit(l);
      }
      const Attempt attempt = RunOnRenderer(id, record, *config, mesh_bytes, out_dir, *address);
      pool->Release(*address);
      const absl::StatusOr<EditResult>& result = attempt.result;

      if (result.ok() && result->finished) {
        absl::Status copied = CopyOutputs(out_dir, output_name);
        return Finish(id, copied.ok() ? EditState::kSucceeded : EditState::kFailed,
                      copied.ok() ? "" : std::string(copied.message()));
      }
      if (result.ok()) continue;  // stopped: the loop head sees cancel or shutdown
      last_error = std::string(result.status().message());
      const bool transient = attempt.renderer_failed || absl::IsUnavailable(result.status()) ||
                             absl::IsDeadlineExceeded(result.status());
      if (!transient) return Finish(id, EditState::kFailed, last_error);
      std::fprintf(stderr, "coordinator: edit %s: %s; resuming from its checkpoint%s\n", id.c_str(),
                   last_error.c_str(), attempt.renderer_failed ? " on another renderer" : "");
      if (attempt.renderer_failed) {
        pool->MarkDown(*address);
        if (options.on_failover) options.on_failover();
      }
      std::unique_lock<std::mutex> lock(mutex);
      changed.wait_for(lock, absl::ToChronoMilliseconds(backoff), [&] { return shutdown || live[id].cancel; });
      backoff = std::min(backoff * 2, absl::Seconds(5));
    }
  }

  // Whether edit `id` is over before its next attempt (mutex not held): shut down (it stays
  // unfinished in the store, the next start resumes it), cancelled, or out of attempts.
  bool EndedBeforeAttempt(const std::string& id, const std::string& last_error) {
    std::lock_guard<std::mutex> lock(mutex);
    Live& l = live[id];
    if (shutdown) return true;
    if (l.cancel) {
      l.record.state = EditState::kCancelled;
      Commit(l);
      return true;
    }
    if (l.record.attempts >= options.max_attempts) {
      l.record.state = EditState::kFailed;
      l.record.error = absl::StrCat("gave up after ", l.record.attempts, " attempts; last: ", last_error);
      Commit(l);
      return true;
    }
    return false;
  }

  // What one attempt on a renderer came to.
  struct Attempt {
    absl::StatusOr<EditResult> result = absl::UnknownError("not started");
    bool renderer_failed = false;
  };

  // Edit `id` on the renderer at `address`, from out_dir's checkpoint if there is one, until it
  // ends or stops; the edit is closed there unless that renderer failed.
  Attempt RunOnRenderer(const std::string& id, const JobRecord& record, const EditConfig& config,
                        const std::string& mesh_bytes, const std::string& out_dir,
                        const std::string& address) {
    RemoteEditSpec spec;
    spec.edit_id = id;
    spec.config_json = record.config_json;
    spec.mesh_bytes = mesh_bytes;
    spec.mesh_name = record.mesh_file.empty() ? "" : fs::path(record.mesh_file).filename().string();
    for (const auto& stage : options.stages) spec.stage_resolutions.push_back(stage->info().resolution);
    auto remote = std::make_unique<PooledRenderer>(address, spec, options.renderer_options);
    PooledRenderer* renderer = remote.get();
    std::vector<std::unique_ptr<CascadeStage>> stages;
    for (const auto& s : options.stages) stages.push_back(std::make_unique<PooledStage>(s, options.on_fanout));

    Attempt attempt;
    auto loop = EditLoop::Create(config, std::move(stages), std::move(remote));
    if (!loop.ok()) {
      attempt.result = loop.status();
    } else {
      absl::Status resumed = absl::OkStatus();
      if (fs::exists(fs::path(out_dir) / "checkpoint" / "state.json")) resumed = (*loop)->Resume(out_dir);
      if (!resumed.ok()) {
        attempt.result = resumed;
      } else {
        const int start_step = (*loop)->step();
        const auto t0 = Clock::now();
        auto last = Clock::now();
        RunOptions run;
        run.out_dir = out_dir;
        run.progress_bar = false;
        run.should_stop = [this, &id] {
          std::lock_guard<std::mutex> lock(mutex);
          return shutdown || live[id].cancel;
        };
        run.on_step = [&, this](const StepReport& r) {
          const auto now = Clock::now();
          if (options.on_step) options.on_step(std::chrono::duration<double>(now - last).count());
          last = now;
          const double elapsed = std::chrono::duration<double>(now - t0).count();
          (void)store->UpdateProgress(id, r.step);
          std::lock_guard<std::mutex> lock(mutex);
          Live& l = live[id];
          l.record.step = r.step;
          l.losses.clear();
          for (const auto& stage : r.losses) l.losses.push_back(stage[0] + stage[1] + stage[2]);
          l.rate = elapsed > 0 ? (r.step - start_step) / elapsed : 0;
          l.eta = l.rate > 0 ? (r.total - r.step) / l.rate : -1;
          ++l.version;
          changed.notify_all();
        };
        attempt.result = (*loop)->Run(run);
      }
    }
    attempt.renderer_failed = renderer->failed_on_renderer();
    if (!attempt.renderer_failed) renderer->Close();
    return attempt;
  }

  absl::Status CopyOutputs(const std::string& out_dir, const std::string& output_name) const {
    if (output_name.empty()) return absl::OkStatus();
    const fs::path dest = fs::path(options.data_dir) / "outputs" / output_name;
    RETURN_IF_ERROR(EnsureWritableDir(dest.string()));
    for (const char* name : kOutputFiles) {
      const fs::path src = fs::path(out_dir) / name;
      if (!fs::exists(src)) continue;
      ASSIGN_OR_RETURN(const std::string bytes, ReadFile(src.string()));
      RETURN_IF_ERROR(WriteFileAtomic((dest / name).string(), bytes));
    }
    return absl::OkStatus();
  }
};

EditScheduler::EditScheduler(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

EditScheduler::~EditScheduler() { Shutdown(); }

absl::StatusOr<std::unique_ptr<EditScheduler>> EditScheduler::Create(SchedulerOptions options) {
  if (options.data_dir.empty()) return absl::InvalidArgumentError("coordinator: no data folder");
  if (options.renderers.empty()) return absl::InvalidArgumentError("coordinator: no renderers");
  if (options.stages.empty()) return absl::InvalidArgumentError("coordinator: no scorer stages");
  if (options.max_running < 1) return absl::InvalidArgumentError("coordinator: max_running must be >= 1");
  RETURN_IF_ERROR(EnsureWritableDir((fs::path(options.data_dir) / "edits").string()));
  auto impl = std::make_unique<Impl>();
  ASSIGN_OR_RETURN(impl->store, JobStore::Open((fs::path(options.data_dir) / "jobs.sqlite").string()));
  impl->pool = std::make_unique<RendererPool>(options.renderers, options.renderer_down_time);
  impl->options = std::move(options);

  // Resume what the last process left unfinished, in submission order.
  ASSIGN_OR_RETURN(const std::vector<JobRecord> unfinished, impl->store->Unfinished());
  for (const JobRecord& r : unfinished) {
    auto output_name = ReadFile((impl->EditDir(r.id) / kOutputNameFile).string());
    Impl::Live& l = impl->Track(r, output_name.ok() ? *output_name : "");
    if (r.cancel_requested) {
      l.record.state = EditState::kCancelled;
      l.ended = true;
      impl->ended.push_back(r.id);
    } else {
      l.record.state = EditState::kQueued;
      impl->queue.push_back(r.id);
    }
    RETURN_IF_ERROR(impl->store->Update(l.record));
  }
  if (!unfinished.empty())
    std::fprintf(stderr, "coordinator: resuming %zu unfinished edits\n", impl->queue.size());
  Impl* raw = impl.get();
  for (int i = 0; i < raw->options.max_running; ++i) raw->workers.emplace_back([raw] { raw->Worker(); });
  return std::unique_ptr<EditScheduler>(new EditScheduler(std::move(impl)));
}

void EditScheduler::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (impl_->shutdown && impl_->workers.empty()) return;
    impl_->shutdown = true;
    impl_->changed.notify_all();
  }
  for (std::thread& t : impl_->workers) t.join();
  impl_->workers.clear();
}

absl::StatusOr<EditView> EditScheduler::Submit(const SubmitSpec& spec) {
  Impl& m = *impl_;
  std::lock_guard<std::mutex> submitting(m.submit_mutex);
  const std::string id = spec.edit_id.empty() ? NewEditId() : spec.edit_id;
  RETURN_IF_ERROR(ValidateEditId(id));
  if (!spec.output_name.empty()) RETURN_IF_ERROR(ValidateRelativePath("output_name", spec.output_name));

  ASSIGN_OR_RETURN(EditConfig config, ParseConfig(spec.config_json.empty() ? "{}" : spec.config_json,
                                                  "spec.config_json"));
  RETURN_IF_ERROR(CheckLimits(config, m.options.limits));
  if (config.stage_resolutions.size() != m.options.stages.size())
    return absl::InvalidArgumentError(absl::StrCat("spec.config_json: guidance.stage_resolutions has ",
                                                   config.stage_resolutions.size(), " stages; this coordinator's "
                                                   "pools serve ", m.options.stages.size()));
  for (size_t i = 0; i < m.options.stages.size(); ++i)
    if (config.stage_resolutions[i] != m.options.stages[i]->info().resolution)
      return absl::InvalidArgumentError(absl::StrCat(
          "spec.config_json: guidance.stage_resolutions[", i, "] = ", config.stage_resolutions[i],
          " but the stage-", i + 1, " pool serves ", m.options.stages[i]->info().resolution, " px"));
  if (absl::Status st = ValidateEditConfig(config); !st.ok())
    return absl::InvalidArgumentError(absl::StrCat("spec.config_json: ", st.message()));
  auto prompts = BuildPrompts(config.prompt);
  if (!prompts.ok())
    return absl::InvalidArgumentError(absl::StrCat("spec.config_json: prompt: ", prompts.status().message()));
  for (size_t i = 0; i < m.options.stages.size(); ++i)
    if (absl::Status st = CheckStageReadsPrompts(int(i) + 1, m.options.stages[i]->info(), *prompts); !st.ok())
      return absl::InvalidArgumentError(absl::StrCat("spec.config_json: ", st.message()));

  // A repeated Submit (a client retrying) gets the edit it already made.
  if (auto existing = m.store->Get(id); existing.ok()) {
    bool same = existing->config_json == EditConfigToJson(config);
    if (same && !existing->mesh_file.empty()) {
      auto bytes = ReadFile((fs::path(m.options.data_dir) / existing->mesh_file).string());
      same = bytes.ok() && *bytes == spec.mesh_bytes;
    } else if (same) {
      same = spec.mesh_bytes.empty();
    }
    if (!same) return absl::AlreadyExistsError(absl::StrCat("edit_id \"", id, "\" is taken by another spec"));
    return Get(id);
  }

  const fs::path dir = m.EditDir(id);
  JobRecord record;
  record.id = id;
  record.out_dir = (fs::path("edits") / id).string();
  record.total_steps = config.steps;
  RETURN_IF_ERROR(EnsureWritableDir(dir.string()));
  auto discard = [&](absl::Status st) {
    std::error_code ec;
    fs::remove_all(dir, ec);
    return st;
  };
  if (!spec.mesh_bytes.empty()) {
    if (int64_t(spec.mesh_bytes.size()) > m.options.limits.max_mesh_bytes)
      return discard(absl::InvalidArgumentError(absl::StrCat("spec.mesh: ", spec.mesh_bytes.size(),
                                                             " bytes is over this coordinator's limit of ",
                                                             m.options.limits.max_mesh_bytes)));
    const std::string ext = absl::AsciiStrToLower(fs::path(spec.mesh_name).extension().string());
    if (ext != ".obj" && ext != ".glb" && ext != ".gltf")
      return discard(absl::InvalidArgumentError(absl::StrCat("spec.mesh_name \"", spec.mesh_name,
                                                             "\": expected a .obj, .glb or .gltf name")));
    const fs::path mesh_path = dir / ("mesh" + ext);
    if (absl::Status st = WriteFileAtomic(mesh_path.string(), spec.mesh_bytes); !st.ok()) return discard(st);
    LoadOptions limits = config.mesh_limits;
    limits.self_contained = true;  // nothing outside the upload is read (no .bin, MTL, texture)
    if (auto mesh = LoadMesh(mesh_path.string(), limits); !mesh.ok()) {
      // The loader names our copy; the client knows the file by its own name.
      const std::string message = absl::StrReplaceAll(mesh.status().message(), {{mesh_path.string(), spec.mesh_name}});
      return discard(absl::InvalidArgumentError(absl::StrCat("spec.mesh: ", message)));
    }
    config.mesh = spec.mesh_name;
    record.mesh_file = (fs::path(record.out_dir) / ("mesh" + ext)).string();
  } else {
    // Without bytes only a builtin mesh: a client may not name files on the coordinator.
    if (!absl::StartsWith(config.mesh, "builtin:"))
      return discard(absl::InvalidArgumentError(absl::StrCat("spec.config_json: mesh \"", config.mesh,
                                                             "\": send the mesh file's bytes (spec.mesh); only "
                                                             "builtin:* meshes are named")));
    if (auto mesh = LoadMesh(config.mesh, config.mesh_limits); !mesh.ok())
      return discard(absl::InvalidArgumentError(absl::StrCat("spec.config_json: mesh: ", mesh.status().message())));
  }
  record.config_json = EditConfigToJson(config);
  if (!spec.output_name.empty())
    if (absl::Status st = WriteFileAtomic((dir / kOutputNameFile).string(), spec.output_name); !st.ok())
      return discard(st);
  if (absl::Status st = m.store->Insert(record); !st.ok()) return discard(st);

  std::lock_guard<std::mutex> lock(m.mutex);
  ASSIGN_OR_RETURN(JobRecord stored, m.store->Get(id));
  m.EvictEndedLocked();
  m.Track(stored, spec.output_name);
  m.queue.push_back(id);
  m.changed.notify_all();
  if (m.options.on_submit) m.options.on_submit();
  return m.ViewOf(m.live[id]);
}

absl::StatusOr<EditView> EditScheduler::Get(const std::string& id) const {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    auto it = impl_->live.find(id);
    if (it != impl_->live.end()) return impl_->ViewOf(it->second);
  }
  ASSIGN_OR_RETURN(const JobRecord r, impl_->store->Get(id));
  return impl_->ViewOfRecord(r);
}

absl::StatusOr<EditView> EditScheduler::WaitForChange(const std::string& id, uint64_t after_version,
                                                      absl::Duration timeout) const {
  std::unique_lock<std::mutex> lock(impl_->mutex);
  auto it = impl_->live.find(id);
  if (it == impl_->live.end()) {
    lock.unlock();
    return Get(id);  // not touched by this process: it has ended, nothing will change
  }
  ++it->second.watchers;  // keeps the entry from eviction while we wait on it
  impl_->changed.wait_for(lock, absl::ToChronoMilliseconds(timeout),
                          [&] { return it->second.version > after_version || impl_->shutdown; });
  --it->second.watchers;
  return impl_->ViewOf(it->second);
}

absl::StatusOr<EditView> EditScheduler::Cancel(const std::string& id) {
  Impl& m = *impl_;
  {
    std::lock_guard<std::mutex> lock(m.mutex);
    auto it = m.live.find(id);
    if (it != m.live.end()) {
      Impl::Live& l = it->second;
      if (!IsTerminal(l.record.state)) {
        l.cancel = true;
        l.record.cancel_requested = true;
        auto q = std::find(m.queue.begin(), m.queue.end(), id);
        if (q != m.queue.end()) {
          m.queue.erase(q);
          l.record.state = EditState::kCancelled;
        }
        m.Commit(l);
      }
      return m.ViewOf(l);
    }
  }
  return Get(id);
}

absl::StatusOr<std::vector<EditView>> EditScheduler::List(std::optional<EditState> state, int limit,
                                                          const std::string& before_id) const {
  ASSIGN_OR_RETURN(const std::vector<JobRecord> records, impl_->store->List(state, limit, before_id));
  std::vector<EditView> out;
  for (const JobRecord& r : records) {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    auto it = impl_->live.find(r.id);
    out.push_back(it != impl_->live.end() ? impl_->ViewOf(it->second) : impl_->ViewOfRecord(r));
  }
  return out;
}

absl::StatusOr<std::map<std::string, std::string>> EditScheduler::Files(const std::string& id) const {
  ASSIGN_OR_RETURN(const EditView view, Get(id));
  if (view.record.state != EditState::kSucceeded)
    return absl::FailedPreconditionError(absl::StrCat("edit ", id, " is ", EditStateName(view.record.state),
                                                      ", not succeeded: it has no output files"));
  std::map<std::string, std::string> files;
  const fs::path dir = fs::path(impl_->options.data_dir) / view.record.out_dir;
  for (const char* name : kOutputFiles) {
    if (!fs::exists(dir / name)) continue;
    ASSIGN_OR_RETURN(files[name], ReadFile((dir / name).string()));
  }
  return files;
}

int EditScheduler::queue_length() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return int(impl_->queue.size());
}

int EditScheduler::running() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->running;
}

std::map<EditState, int> EditScheduler::CountByState() const {
  auto counts = impl_->store->CountByState();
  return counts.ok() ? *counts : std::map<EditState, int>{};
}

}  // namespace pb
