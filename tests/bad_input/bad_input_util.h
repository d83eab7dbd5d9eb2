/** @file bad_input_util.h
 *  @brief What the bad-input suites share: the expectation of a case (a code, words its message
 *  must and must not hold), bad file contents, folder snapshots ("nothing was written"), a
 *  loopback port nothing listens on, raw gRPC calls and the memory cap of every child. */
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "paintbrush/v1/scorer.pb.h"
#include "tests/support/child_process.h"

namespace pb::bad_input {

/// What a refused input must produce. `code`: the exit code (CLI) or the grpc::StatusCode.
/// Every entry of `words` must be in the message, case-insensitively; "a|b" is met by either.
/// No entry of `forbidden` may be in it (host paths, echoed payloads).
struct Want {
  int code = 0;
  std::vector<std::string> words;
  std::vector<std::string> forbidden;
};

/// How the suites name codes: gRPC status codes, or exit codes of the CLI.
enum class Codes { kGrpc, kExit };

/// "" when `code` and `message` meet `want`; otherwise one line, "BADINPUT <case>: want ...,
/// got ...: <message>", that the suites print for every failing case. Also prints what came back
/// ("ANSWER <case>: <code>: <message>") for passing cases too, to reconcile messages by.
std::string Verdict(const std::string& case_name, const Want& want, Codes codes, int code,
                    const std::string& message);
/// The name of a grpc::StatusCode ("INVALID_ARGUMENT").
std::string CodeName(int code);

/// `s` `n` times.
std::string Repeat(const std::string& s, size_t n);
/// `open` `depth` times, `inner`, `close` `depth` times.
std::string Nested(const std::string& open, const std::string& inner, const std::string& close,
                   int depth);
/// A YAML "billion laughs": `levels` anchors, each a list of `width` aliases of the one before,
/// and `key: *last`.
std::string AliasBomb(const std::string& key, int levels, int width);

/// The JSON object `base` with the members `members_json` (e.g. `"views": 17` or
/// `"fields": {"texture": {"width": 0}}`) merged into it, nested objects key by key.
std::string MergeJson(const std::string& base, const std::string& members_json);

/// One triangle, faces 1 2 3, as OBJ text, with `extra` lines after it.
std::string TriangleObj(const std::string& extra = "");
/// The triangle as glTF (buffer embedded as a data: URI) and as GLB.
std::string TriangleGltf();
std::string TriangleGlb();
/// The triangle with a NaN coordinate, and with an index past its three vertices.
std::string NanTriangleGltf();
std::string BadIndexTriangleGltf();
/// The triangle glTF whose buffer is at `uri` instead of the embedded data.
std::string GltfWithBufferUri(const std::string& uri);
/// The triangle glTF with a base-colour texture whose image is at `uri`.
std::string GltfWithImageUri(const std::string& uri);
/// The triangle glTF listing `extension` in extensionsUsed and extensionsRequired.
std::string GltfRequiring(const std::string& extension);
/// The triangle glTF with `from` replaced by `to` in its JSON (e.g. a count or an index).
std::string GltfReplacing(const std::string& from, const std::string& to);

/// Relative path -> size and hash of every file and folder under `dir` ("" when missing): two
/// snapshots are equal when nothing was written, removed or changed there.
std::map<std::string, std::string> Snapshot(const std::string& dir);
/// What differs between two snapshots, one entry per line ("" when equal).
std::string SnapshotDiff(const std::map<std::string, std::string>& before,
                         const std::map<std::string, std::string>& after);

/// A 127.0.0.1 port that is bound but not listening while the object lives: a connect there is
/// refused, as to a coordinator that is not running.
class ClosedPort {
 public:
  ClosedPort();
  ~ClosedPort();
  ClosedPort(const ClosedPort&) = delete;
  ClosedPort& operator=(const ClosedPort&) = delete;
  int port() const { return port_; }

 private:
  int fd_ = -1;
  int port_ = 0;
};

/// Sends `bytes` as the request of unary `method` ("/paintbrush.v1.Scorer/Score") at `target`,
/// skipping the client's serializer: how a broken or hostile client reaches the server.
grpc::Status RawUnaryCall(const std::string& target, const std::string& method,
                          const std::string& bytes, std::chrono::seconds deadline);

/// A FLOAT32 tensor of `shape`, every element `value`.
paintbrush::v1::Tensor FloatTensor(const std::vector<int64_t>& shape, float value);

/// A `paintbrush` service (scorer, renderer) on loopback for one suite, under CappedPrefix. A case
/// that kills it fails; Restart() gives the next cases a live server again.
class Service {
 public:
  /// `args`: the command and its flags, without --host and --port. `tmpdir`: its TMPDIR ("" =
  /// inherited).
  Service(std::vector<std::string> args, std::string log_path, std::string tmpdir = "");
  /// (Re)starts it; false after a test failure when it did not come up.
  bool Restart();
  /// Whether its health check answers SERVING.
  bool Serving() const;
  const std::string& address() const { return process_->address(); }
  /// The end of its stderr log.
  std::string LogTail() const;

 private:
  std::vector<std::string> args_;
  std::string log_path_, tmpdir_;
  std::unique_ptr<test_support::ChildProcess> process_;
};

/// Words put before every child (test_support::ChildProcess prefix, or the command of a CLI
/// case): a cap on its address space, so a bad input that is not refused fails by itself instead
/// of taking the machine's memory; with `tmpdir`, its TMPDIR too.
std::vector<std::string> CappedPrefix(int64_t max_bytes, const std::string& tmpdir = "");

}  // namespace pb::bad_input
