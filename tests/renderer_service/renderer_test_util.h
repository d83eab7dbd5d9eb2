// Fixtures for the renderer service tests: a tiny edit, an in-process reference model, health
// probes, HTTP scrapes of /metrics, an idle HTTP/2 peer and a `paintbrush renderer` child.
#pragma once

#include <sys/types.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "coordinator/edit_config.h"
#include "renderer/edit_model.h"
#include "renderer/renderer_client.h"

namespace pb::test {

/// builtin:creature, 2 views at 16 and 32 px, fields of width 16: milliseconds per step.
EditConfig TinyConfig(uint64_t seed = 7);

/// The EditModel the renderer service builds for `config` (fails the test on error).
std::unique_ptr<EditModel> LocalModel(const EditConfig& config);

/// Opens `edit_id` with `config`'s mesh spec and fresh fields.
RemoteEditSpec SpecFor(const std::string& edit_id, const EditConfig& config);

/// grpc.health.v1 Check of `service` at `target`: "SERVING", "NOT_SERVING", or the RPC's
/// error code name ("UNAVAILABLE", ...).
std::string CheckHealth(const std::string& target, const std::string& service);
/// Polls CheckHealth until it returns `want` or `timeout` passes; returns the last answer.
std::string AwaitHealth(const std::string& target, const std::string& service,
                        const std::string& want, absl::Duration timeout);

/// GET http://127.0.0.1:`port``path`; the body of a 200 answer, or "" on any failure.
std::string HttpGet(int port, const std::string& path);

/// The value of the sample `name` whose labels are exactly `labels`, in Prometheus text
/// format; -1 when there is none.
double MetricValue(const std::string& text, const std::string& name,
                   const std::map<std::string, std::string>& labels = {});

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

/// `paintbrush renderer --host 127.0.0.1 --port 0 ARGS...` as a child process (ARGS should
/// give --metrics-port).
class RendererProcess {
 public:
  explicit RendererProcess(const std::vector<std::string>& args);
  ~RendererProcess();  // SIGKILL if still running
  RendererProcess(const RendererProcess&) = delete;
  RendererProcess& operator=(const RendererProcess&) = delete;

  /// Reads the first stdout line; false if none came within `timeout`.
  bool AwaitListening(absl::Duration timeout);
  /// That line, without its newline.
  const std::string& listening_line() const { return line_; }
  /// The ports in it: "renderer listening on 127.0.0.1:P metrics 127.0.0.1:Q" (0 when absent,
  /// e.g. "metrics none").
  int port() const { return port_; }
  int metrics_port() const { return metrics_port_; }
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }
  void Signal(int signal);
  /// waitpid with a timeout: the exit code, or -1 (still running, or killed by a signal).
  int AwaitExit(absl::Duration timeout);

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  bool exited_ = false;
  std::string line_;
  int port_ = 0, metrics_port_ = 0;
};

}  // namespace pb::test
