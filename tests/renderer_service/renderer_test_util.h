// Fixtures for the renderer service tests: a tiny edit, an in-process reference model, an idle
// HTTP/2 peer and the arguments of a `paintbrush renderer` child process.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "coordinator/edit_config.h"
#include "renderer/edit_model.h"
#include "renderer/remote_renderer.h"

namespace pb::test {

/// builtin:creature, 2 views at 16 and 32 px, fields of width 16: milliseconds per step.
EditConfig TinyConfig(uint64_t seed = 7);

/// The EditModel the renderer service builds for `config` (fails the test on error).
std::unique_ptr<EditModel> LocalModel(const EditConfig& config);

/// Opens `edit_id` with `config`'s mesh spec and fresh fields.
RemoteEditSpec SpecFor(const std::string& edit_id, const EditConfig& config);

/// A client that has opened an HTTP/2 connection (preface and SETTINGS) and then neither
/// sends nor closes: a hung or partitioned peer that ignores the server's GOAWAY.
class IdleHttp2Peer {
 public:
  explicit IdleHttp2Peer(int port);
  ~IdleHttp2Peer();
  IdleHttp2Peer(const IdleHttp2Peer&) = delete;
  IdleHttp2Peer& operator=(const IdleHttp2Peer&) = delete;
  bool connected() const { return fd_ >= 0; }

 private:
  int fd_ = -1;
};

/// `renderer --host 127.0.0.1 --port 0 FLAGS...`: the arguments of a test_support::ChildProcess
/// renderer on loopback (FLAGS should give --metrics-port).
std::vector<std::string> LoopbackRendererArgs(const std::vector<std::string>& flags);

}  // namespace pb::test
