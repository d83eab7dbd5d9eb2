#include "tests/bad_input/bad_input_util.h"

#include <arpa/inet.h>
#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "tests/geometry/mesh_test_util.h"
#include "tests/support/health_check.h"

namespace pb::bad_input {
namespace {

namespace fs = std::filesystem;

// Messages are quoted up to this length in a verdict: enough to reconcile, not a flood.
constexpr size_t kQuoted = 400;

mesh_test::GltfWriter Triangle(const std::vector<Vec3>& positions,
                               const std::vector<uint32_t>& indices) {
  mesh_test::GltfWriter w;
  const int p = w.AddVec3(positions);
  const int i = w.AddIndices(indices);
  w.meshes.push_back(
      absl::StrCat(R"({"primitives":[{"attributes":{"POSITION":)", p, R"(},"indices":)", i, "}]}"));
  w.nodes.push_back(R"({"mesh":0})");
  w.scenes.push_back(R"({"nodes":[0]})");
  return w;
}

const std::vector<Vec3> kTriangle = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};

}  // namespace

std::string CodeName(int code) {
  static const char* const kNames[] = {"OK",
                                       "CANCELLED",
                                       "UNKNOWN",
                                       "INVALID_ARGUMENT",
                                       "DEADLINE_EXCEEDED",
                                       "NOT_FOUND",
                                       "ALREADY_EXISTS",
                                       "PERMISSION_DENIED",
                                       "RESOURCE_EXHAUSTED",
                                       "FAILED_PRECONDITION",
                                       "ABORTED",
                                       "OUT_OF_RANGE",
                                       "UNIMPLEMENTED",
                                       "INTERNAL",
                                       "UNAVAILABLE",
                                       "DATA_LOSS",
                                       "UNAUTHENTICATED"};
  if (code >= 0 && code < int(std::size(kNames))) return kNames[code];
  return absl::StrCat("code ", code);
}

std::string Verdict(const std::string& case_name, const Want& want, Codes codes, int code,
                    const std::string& message) {
  auto name = [codes](int c) {
    if (codes == Codes::kGrpc) return CodeName(c);
    return c < 0 ? std::string("no exit (a signal or the deadline)") : absl::StrCat("exit ", c);
  };
  std::string quoted = message.size() > kQuoted ? absl::StrCat(message.substr(0, kQuoted), "... (",
                                                               message.size(), " bytes)")
                                                : message;
  absl::StrReplaceAll({{"\n", "\\n"}}, &quoted);
  std::printf("ANSWER %s: %s: %s\n", case_name.c_str(), name(code).c_str(), quoted.c_str());
  std::vector<std::string> wrong;
  if (code != want.code) wrong.push_back(absl::StrCat(name(want.code), ", got ", name(code)));
  const std::string lower = absl::AsciiStrToLower(message);
  if (message.empty()) wrong.push_back("a message, got none");
  for (const std::string& word : want.words) {
    bool found = false;
    for (absl::string_view alternative : absl::StrSplit(word, '|'))
      found = found || absl::StrContains(lower, absl::AsciiStrToLower(alternative));
    if (!found) wrong.push_back(absl::StrCat("\"", word, "\" in the message"));
  }
  for (const std::string& word : want.forbidden)
    if (absl::StrContains(lower, absl::AsciiStrToLower(word)))
      wrong.push_back(absl::StrCat("no \"", word.substr(0, 60), "\" in the message"));
  if (wrong.empty()) return "";
  return absl::StrCat("BADINPUT ", case_name, ": want ", absl::StrJoin(wrong, "; "),
                      ": message: ", quoted);
}

std::string Repeat(const std::string& s, size_t n) {
  std::string out;
  out.reserve(s.size() * n);
  for (size_t i = 0; i < n; ++i) out += s;
  return out;
}

std::string Nested(const std::string& open, const std::string& inner, const std::string& close,
                   int depth) {
  return absl::StrCat(Repeat(open, depth), inner, Repeat(close, depth));
}

std::string AliasBomb(const std::string& key, int levels, int width) {
  std::string text =
      absl::StrCat("l0: &l0 [", absl::StrJoin(std::vector<std::string>(width, "x"), ", "), "]\n");
  for (int level = 1; level < levels; ++level)
    absl::StrAppend(
        &text, "l", level, ": &l", level, " [",
        absl::StrJoin(std::vector<std::string>(width, absl::StrCat("*l", level - 1)), ", "), "]\n");
  absl::StrAppend(&text, key, ": *l", levels - 1, "\n");
  return text;
}

std::string MergeJson(const std::string& base, const std::string& members_json) {
  nlohmann::ordered_json merged = nlohmann::ordered_json::parse(base);
  merged.merge_patch(nlohmann::ordered_json::parse(absl::StrCat("{", members_json, "}")));
  return merged.dump();
}

std::string TriangleObj(const std::string& extra) {
  return absl::StrCat("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", extra);
}

std::string TriangleGltf() { return Triangle(kTriangle, {0, 1, 2}).Json(); }
std::string TriangleGlb() { return Triangle(kTriangle, {0, 1, 2}).Glb(); }

std::string NanTriangleGltf() {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  return Triangle({{0, 0, 0}, {nan, 0, 0}, {0, 1, 0}}, {0, 1, 2}).Json();
}

std::string BadIndexTriangleGltf() { return Triangle(kTriangle, {0, 1, 99}).Json(); }

std::string GltfWithBufferUri(const std::string& uri) {
  std::string json = TriangleGltf();
  const size_t start = json.find("\"uri\":\"data:");
  const size_t end = json.find('"', start + 7);
  return json.replace(start, end + 1 - start, absl::StrCat("\"uri\":\"", uri, "\""));
}

std::string GltfWithImageUri(const std::string& uri) {
  mesh_test::GltfWriter w = Triangle(kTriangle, {0, 1, 2});
  w.meshes[0] = R"({"primitives":[{"attributes":{"POSITION":0},"indices":1,"material":0}]})";
  w.materials.push_back(R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}})");
  w.textures.push_back(R"({"source":0})");
  w.images.push_back(absl::StrCat(R"({"uri":")", uri, "\"}"));
  return w.Json();
}

std::string GltfRequiring(const std::string& extension) {
  return GltfReplacing(R"({"asset":{"version":"2.0"})",
                       absl::StrCat(R"({"asset":{"version":"2.0"},"extensionsUsed":[")", extension,
                                    R"("],"extensionsRequired":[")", extension, R"("])"));
}

std::string GltfReplacing(const std::string& from, const std::string& to) {
  std::string json = TriangleGltf();
  const size_t at = json.find(from);
  return at == std::string::npos ? json : json.replace(at, from.size(), to);
}

std::map<std::string, std::string> Snapshot(const std::string& dir) {
  std::map<std::string, std::string> entries;
  std::error_code ec;
  if (!fs::exists(dir, ec)) return entries;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::end(it);
       it.increment(ec)) {
    const std::string name = fs::relative(it->path(), dir).string();
    if (it->is_directory()) {
      entries[name + "/"] = "folder";
      continue;
    }
    std::ifstream in(it->path(), std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    const std::string data = bytes.str();
    entries[name] = absl::StrCat(data.size(), " bytes, hash ", std::hash<std::string>()(data));
  }
  return entries;
}

std::string SnapshotDiff(const std::map<std::string, std::string>& before,
                         const std::map<std::string, std::string>& after) {
  std::vector<std::string> lines;
  for (const auto& [name, what] : after) {
    const auto it = before.find(name);
    if (it == before.end())
      lines.push_back(absl::StrCat("written: ", name, " (", what, ")"));
    else if (it->second != what)
      lines.push_back(absl::StrCat("changed: ", name));
  }
  for (const auto& [name, what] : before)
    if (after.count(name) == 0) lines.push_back(absl::StrCat("removed: ", name));
  return absl::StrJoin(lines, "\n");
}

ClosedPort::ClosedPort() {
  fd_ = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  if (fd_ >= 0 && bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &len) == 0)
    port_ = ntohs(addr.sin_port);
}

ClosedPort::~ClosedPort() {
  if (fd_ >= 0) close(fd_);
}

grpc::Status RawUnaryCall(const std::string& target, const std::string& method,
                          const std::string& bytes, std::chrono::seconds deadline) {
  grpc::GenericStub stub(grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + deadline);
  grpc::Slice slice(bytes.data(), bytes.size());
  const grpc::ByteBuffer request(&slice, 1);
  grpc::ByteBuffer response;
  grpc::CompletionQueue queue;
  std::unique_ptr<grpc::GenericClientAsyncResponseReader> call =
      stub.PrepareUnaryCall(&context, method, request, &queue);
  call->StartCall();
  grpc::Status status;
  call->Finish(&response, &status, reinterpret_cast<void*>(1));
  void* tag = nullptr;
  bool ok = false;
  if (!queue.Next(&tag, &ok)) return grpc::Status(grpc::StatusCode::INTERNAL, "no completion");
  queue.Shutdown();
  while (queue.Next(&tag, &ok)) {
  }
  return status;
}

paintbrush::v1::Tensor FloatTensor(const std::vector<int64_t>& shape, float value) {
  paintbrush::v1::Tensor tensor;
  int64_t n = 1;
  for (int64_t d : shape) {
    tensor.add_shape(d);
    n *= d;
  }
  tensor.set_dtype(paintbrush::v1::FLOAT32);
  const std::vector<float> values(size_t(std::max<int64_t>(n, 0)), value);
  tensor.set_data(std::string(reinterpret_cast<const char*>(values.data()), values.size() * 4));
  return tensor;
}

// Big enough for a service's libraries and a tiny edit; a bad input that is not refused runs
// into it instead of into the machine's memory.
constexpr int64_t kServiceMemory = int64_t(4) << 30;

Service::Service(std::vector<std::string> args, std::string log_path, std::string tmpdir)
    : args_(std::move(args)), log_path_(std::move(log_path)), tmpdir_(std::move(tmpdir)) {}

bool Service::Restart() {
  std::vector<std::string> args = args_;
  args.insert(args.begin() + 1, {"--host", "127.0.0.1", "--port", "0", "--metrics-port", "-1"});
  process_.reset();  // SIGKILL of the previous one, if any
  process_ = std::make_unique<test_support::ChildProcess>(args, log_path_,
                                                          CappedPrefix(kServiceMemory, tmpdir_));
  const bool up =
      process_->AwaitListening(absl::Seconds(60)) &&
      test_support::AwaitHealth(process_->address(), "", "SERVING", absl::Seconds(60)) == "SERVING";
  if (!up) ADD_FAILURE() << args_[0] << " did not start: " << LogTail();
  return up;
}

bool Service::Serving() const {
  return process_ != nullptr && test_support::CheckHealth(process_->address(), "") == "SERVING";
}

std::string Service::LogTail() const {
  const std::string log = process_ == nullptr ? "" : process_->Log();
  return log.size() > 2000 ? log.substr(log.size() - 2000) : log;
}

std::vector<std::string> CappedPrefix(int64_t max_bytes, const std::string& tmpdir) {
  std::vector<std::string> words;
  if (!tmpdir.empty()) words = {"/usr/bin/env", absl::StrCat("TMPDIR=", tmpdir)};
  // exec keeps the process id, so the caller's signals and waits reach the binary itself.
  words.insert(
      words.end(),
      {"/bin/sh", "-c", absl::StrCat("ulimit -v ", max_bytes >> 10, " && exec \"$0\" \"$@\"")});
  return words;
}

}  // namespace pb::bad_input
