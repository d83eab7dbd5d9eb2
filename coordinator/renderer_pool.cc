#include "coordinator/renderer_pool.h"

#include <netdb.h>
#include <sys/socket.h>
#include <arpa/inet.h>

#include <algorithm>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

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

}  // namespace pb
