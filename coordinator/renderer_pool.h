/** @file renderer_pool.h
 *  @brief The renderer processes a coordinator spreads its edits over. An edit is pinned to
 *  its renderer (the model lives there, pooled_renderer.h); when that renderer fails, the
 *  edit reopens on another one from its checkpoint. */
#pragma once

#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "common/status.h"

namespace pb {

class RendererPool {
 public:
  /// `targets`: "host:port" entries, or dns:///name:port entries that resolve to several
  /// addresses (a headless Service), re-resolved on every pick.
  explicit RendererPool(std::vector<std::string> targets, absl::Duration down_time = absl::Seconds(5));

  /// The address with the fewest edits placed on it by this pool that is not marked down
  /// (ties: the least recently picked); counts the placement. UNAVAILABLE when none is up.
  absl::StatusOr<std::string> Acquire();
  void Release(const std::string& address);
  /// A failed call: skip `address` for down_time.
  void MarkDown(const std::string& address);
  /// Edits placed per address.
  std::map<std::string, int> load() const;

 private:
  std::vector<std::string> Resolve() const;
  const std::vector<std::string> targets_;
  const absl::Duration down_time_;
  mutable std::mutex mutex_;
  std::map<std::string, int> load_;
  std::map<std::string, absl::Time> down_until_, last_pick_;
};

}  // namespace pb
