#include "coordinator/renderer_pool.h"

#include <netdb.h>
#include <sys/socket.h>
#include <arpa/inet.h>

#include <algorithm>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/atomic_file.h"

namespace pb {
namespace {

// "dns:///host:port" -> every address host resolves to, as "ip:port" (IPv6 in brackets).
std::vector<std::string> ResolveDns(const std::string& target) {
  std::string rest = target.substr(std::string("dns:").size());
  while (absl::StartsWith(rest, "/")) rest.erase(0, 1);
  const size_t colon = rest.rfind(':');
  if (colon == std::string::npos) return {};
  const std::string host = rest.substr(0, colon), port = rest.substr(colon + 1);
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* result = nullptr;
  if (getaddrinfo(host.c_str(), port.c_str(), &hints, &result) != 0) return {};
  std::vector<std::string> out;
  for (addrinfo* a = result; a != nullptr; a = a->ai_next) {
    char ip[INET6_ADDRSTRLEN] = {};
    if (a->ai_family == AF_INET) {
      inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(a->ai_addr)->sin_addr, ip, sizeof(ip));
      out.push_back(absl::StrCat(ip, ":", port));
    } else if (a->ai_family == AF_INET6) {
      inet_ntop(AF_INET6, &reinterpret_cast<sockaddr_in6*>(a->ai_addr)->sin6_addr, ip, sizeof(ip));
      out.push_back(absl::StrCat("[", ip, "]:", port));
    }
  }
  freeaddrinfo(result);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

// Errors that say the renderer (or the way to it) failed, not the edit. Deterministic
// refusals are not among them: INVALID_ARGUMENT, and RESOURCE_EXHAUSTED for an edit over a
// renderer's whole budget (a renderer that is only full answers UNAVAILABLE).
bool RendererFault(const absl::Status& s) {
  return absl::IsUnavailable(s) || absl::IsDeadlineExceeded(s) || absl::IsCancelled(s) || absl::IsAborted(s) ||
         absl::IsUnknown(s) || absl::IsNotFound(s);
}

}  // namespace

RendererPool::RendererPool(std::vector<std::string> targets, absl::Duration down_time)
    : targets_(std::move(targets)), down_time_(down_time) {}

std::vector<std::string> RendererPool::Resolve() const {
  std::vector<std::string> out;
  for (const std::string& t : targets_) {
    if (absl::StartsWith(t, "dns:")) {
      for (std::string& a : ResolveDns(t)) out.push_back(std::move(a));
    } else {
      out.push_back(t);
    }
  }
  return out;
}

absl::StatusOr<std::string> RendererPool::Acquire() {
  const std::vector<std::string> addresses = Resolve();
  std::lock_guard<std::mutex> lock(mutex_);
  const absl::Time now = absl::Now();
  const std::string* best = nullptr;
  for (const std::string& a : addresses) {
    auto down = down_until_.find(a);
    if (down != down_until_.end() && down->second > now) continue;
    if (best == nullptr || load_[a] < load_[*best] ||
        (load_[a] == load_[*best] && last_pick_[a] < last_pick_[*best]))
      best = &a;
  }
  if (best == nullptr)
    return absl::UnavailableError(addresses.empty() ? absl::StrCat("no renderer address resolves (", targets_.size(),
                                                                   " targets)")
                                                    : absl::StrCat("all ", addresses.size(),
                                                                   " renderers failed recently"));
  ++load_[*best];
  last_pick_[*best] = now;
  return *best;
}

void RendererPool::Release(const std::string& address) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = load_.find(address);
  if (it != load_.end() && it->second > 0) --it->second;
}

void RendererPool::MarkDown(const std::string& address) {
  std::lock_guard<std::mutex> lock(mutex_);
  down_until_[address] = absl::Now() + down_time_;
}

std::map<std::string, int> RendererPool::load() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return load_;
}

RemoteEditRenderer::RemoteEditRenderer(std::string address, RemoteEditSpec spec, RendererClientOptions options)
    : address_(std::move(address)), spec_(std::move(spec)), options_(options) {
  spec_.replace = true;  // a restarted coordinator finds its edits still open there
}

RemoteEditRenderer::~RemoteEditRenderer() = default;

absl::Status RemoteEditRenderer::Note(absl::Status status) {
  if (!status.ok() && RendererFault(status)) failed_ = true;
  return status;
}

absl::Status RemoteEditRenderer::EnsureOpen() {
  if (remote_ != nullptr) return absl::OkStatus();
  auto remote = RemoteRenderer::Open(address_, spec_, options_);
  if (!remote.ok()) return Note(remote.status());
  remote_ = std::move(remote).value();
  spec_.checkpoint.clear();  // sent once; the renderer holds the state now
  return absl::OkStatus();
}

absl::StatusOr<BranchImages> RemoteEditRenderer::Render(const std::vector<Camera>& cameras) {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->Render(cameras);
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::StatusOr<ApplyStats> RemoteEditRenderer::Apply(const BranchImages& gradients, const ApplyOptions& options) {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->Apply(gradients, options);
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::StatusOr<std::string> RemoteEditRenderer::SaveCheckpoint() {
  RETURN_IF_ERROR(EnsureOpen());
  auto r = remote_->SaveCheckpoint();
  if (!r.ok()) return Note(r.status());
  return r;
}

absl::Status RemoteEditRenderer::LoadCheckpoint(const std::string& bytes) {
  remote_.reset();  // the next call reopens the edit from these bytes
  spec_.checkpoint = bytes;
  return EnsureOpen();
}

absl::Status RemoteEditRenderer::Export(const std::string& out_dir, int resolution, const ExportOptions& options) {
  RETURN_IF_ERROR(EnsureOpen());
  RemoteExportOptions o;
  o.resolution = resolution;
  o.files = options;
  auto files = remote_->Export(o);
  if (!files.ok()) return Note(files.status());
  RETURN_IF_ERROR(EnsureWritableDir(out_dir));
  // RemoteRenderer::Export has refused any name that is not a plain file name.
  for (const auto& [name, data] : *files) RETURN_IF_ERROR(WriteFileAtomic(out_dir + "/" + name, data));
  return absl::OkStatus();
}

int RemoteEditRenderer::step() const { return remote_ ? remote_->step() : 0; }

RendererFacts RemoteEditRenderer::facts() const {
  RendererFacts f;
  f.location = address_;
  if (remote_ == nullptr) return f;
  const RemoteEditInfo& info = remote_->info();
  f.mesh_source = info.mesh_source;
  f.vertices = info.vertices;
  f.faces = info.faces;
  f.degenerate_skipped = info.degenerate_skipped;
  f.atlas_charts = info.atlas_charts;
  f.atlas_utilization = info.atlas_utilization;
  f.num_parameters = info.num_parameters;
  return f;
}

void RemoteEditRenderer::Close() {
  if (remote_ != nullptr) (void)remote_->Close();
  remote_.reset();
}

}  // namespace pb
