// Real `paintbrush` processes for the distributed tests: scorers, renderers and a coordinator
// on loopback (or in a network namespace), and a gRPC client of the coordinator.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "paintbrush/v1/coordinator.grpc.pb.h"
#include "tests/support/child_process.h"

namespace pb::test {

/// The config of a tiny, fast edit (stages of 16, 32, 64... px, width-16 fields) with `steps`
/// steps; the scorers must serve those sizes (Cluster's do).
std::string TinyEditConfig(int steps, int checkpoint_every, int stages = 2);

/// Scorer replicas, renderers and a coordinator, each a process, in `dir`.
class Cluster {
 public:
  struct Options {
    int stages = 2;  // cascade stages; stage s serves 16 * 2^(s-1) px
    int replicas_per_stage = 2;
    int renderers = 1;
    std::vector<std::string> coordinator_flags;  // extra flags
    std::vector<std::string> renderer_flags;     // extra flags of every renderer
    std::vector<std::string> prefix;  // words before every process (e.g. a memory cap)
  };
  Cluster(const std::string& dir, const Options& options);
  bool ok() const { return ok_; }

  /// Starts (or restarts) the coordinator over the same data folder.
  bool StartCoordinator();
  test_support::ChildProcess& coordinator() { return *coordinator_; }
  std::vector<std::unique_ptr<test_support::ChildProcess>>& stage(int s) { return stages_[size_t(s - 1)]; }
  std::vector<std::unique_ptr<test_support::ChildProcess>>& renderers() { return renderers_; }
  /// Extra stage-1 address (e.g. a replica in a namespace) given to the next StartCoordinator.
  void AddStage1Address(const std::string& address) { extra_stage1_.push_back(address); }
  std::string data_dir() const { return dir_ + "/data"; }

  paintbrush::v1::EditService::Stub& client();

 private:
  std::string Addresses(const std::vector<std::unique_ptr<test_support::ChildProcess>>& ps) const;
  std::string dir_;
  Options options_;
  bool ok_ = false;
  int coordinator_starts_ = 0;
  std::vector<std::vector<std::unique_ptr<test_support::ChildProcess>>> stages_;
  std::vector<std::unique_ptr<test_support::ChildProcess>> renderers_;
  std::vector<std::string> extra_stage1_;
  std::unique_ptr<test_support::ChildProcess> coordinator_;
  std::unique_ptr<paintbrush::v1::EditService::Stub> stub_;
};

/// Get of `id` (deadline 10 s); the status, or a default one with state UNSPECIFIED.
paintbrush::v1::EditStatus GetStatus(paintbrush::v1::EditService::Stub& stub,
                                     const std::string& id);
/// Polls Get until `done(status)` or `timeout`; returns the last status.
template <typename F>
paintbrush::v1::EditStatus AwaitStatus(paintbrush::v1::EditService::Stub& stub,
                                       const std::string& id, F done, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  paintbrush::v1::EditStatus s = GetStatus(stub, id);
  while (!done(s) && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(10));
    s = GetStatus(stub, id);
  }
  return s;
}
bool IsTerminal(const paintbrush::v1::EditStatus& s);

/// The result files of an edit output folder, by name (without the checkpoint); edit.json
/// without its timings, which differ from run to run.
std::map<std::string, std::string> ResultFiles(const std::string& dir);

}  // namespace pb::test
