#include "tests/geometry/mesh_test_util.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <utility>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"

namespace pb::mesh_test {
namespace {

namespace fs = std::filesystem;

void AppendU32(std::string* out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(char((v >> (8 * i)) & 0xFF));
}

std::string Array(const char* key, const std::vector<std::string>& items) {
  return items.empty() ? "" : absl::StrCat(",\"", key, "\":[", absl::StrJoin(items, ","), "]");
}

}  // namespace

size_t GltfWriter::Append(const std::string& bytes) {
  while (bin_.size() % 4 != 0) bin_.push_back('\0');
  const size_t offset = bin_.size();
  bin_ += bytes;
  return offset;
}

int GltfWriter::AddView(const std::string& bytes) {
  const size_t offset = Append(bytes);
  buffer_views.push_back(absl::StrCat(R"({"buffer":0,"byteOffset":)", offset,
                                      R"(,"byteLength":)", bytes.size(), "}"));
  return int(buffer_views.size()) - 1;
}

int GltfWriter::AddAccessor(const std::string& bytes, int component_type, const std::string& type,
                            size_t count, int byte_stride, const std::string& extra) {
  const int view = AddView(bytes);
  if (byte_stride > 0) {
    std::string& json = buffer_views.back();
    json.insert(json.size() - 1, absl::StrCat(",\"byteStride\":", byte_stride));
  }
  accessors.push_back(absl::StrCat(R"({"bufferView":)", view, R"(,"componentType":)",
                                   component_type, R"(,"count":)", count, R"(,"type":")", type,
                                   "\"", extra, "}"));
  return int(accessors.size()) - 1;
}

int GltfWriter::AddBytes(const std::string& bytes) { return AddView(bytes); }

int GltfWriter::AddVec3(const std::vector<Vec3>& values) {
  std::vector<float> flat;
  for (const Vec3& v : values) flat.insert(flat.end(), {v.x, v.y, v.z});
  const int view = AddView(BytesOf(flat));
  accessors.push_back(absl::StrCat(R"({"bufferView":)", view, R"(,"componentType":5126,"count":)",
                                   values.size(), R"(,"type":"VEC3"})"));
  return int(accessors.size()) - 1;
}

int GltfWriter::AddVec2(const std::vector<Vec2>& values) {
  std::vector<float> flat;
  for (const Vec2& v : values) flat.insert(flat.end(), {v.x, v.y});
  const int view = AddView(BytesOf(flat));
  accessors.push_back(absl::StrCat(R"({"bufferView":)", view, R"(,"componentType":5126,"count":)",
                                   values.size(), R"(,"type":"VEC2"})"));
  return int(accessors.size()) - 1;
}

int GltfWriter::AddIndices(const std::vector<uint32_t>& indices) {
  const int view = AddView(BytesOf(indices));
  accessors.push_back(absl::StrCat(R"({"bufferView":)", view, R"(,"componentType":5125,"count":)",
                                   indices.size(), R"(,"type":"SCALAR"})"));
  return int(accessors.size()) - 1;
}

std::string GltfWriter::Document(const std::string& buffer_json) const {
  const auto quoted = [](const std::vector<std::string>& names) {
    std::vector<std::string> out;
    for (const std::string& n : names) out.push_back(absl::StrCat("\"", n, "\""));
    return out;
  };
  std::string doc = R"({"asset":{"version":"2.0"})";
  if (scene >= 0) absl::StrAppend(&doc, ",\"scene\":", scene);
  std::vector<std::string> buffers = {buffer_json};
  buffers.insert(buffers.end(), extra_buffers.begin(), extra_buffers.end());
  absl::StrAppend(&doc, Array("extensionsUsed", quoted(extensions_used)),
                  Array("extensionsRequired", quoted(extensions_required)),
                  Array("scenes", scenes), Array("nodes", nodes), Array("meshes", meshes),
                  Array("materials", materials), Array("textures", textures),
                  Array("images", images), Array("accessors", accessors),
                  Array("bufferViews", buffer_views), Array("buffers", buffers), "}");
  return doc;
}

std::string GltfWriter::Json() const {
  return JsonWithBufferUri(
      absl::StrCat("data:application/octet-stream;base64,", absl::Base64Escape(bin_)));
}

std::string GltfWriter::JsonWithBufferUri(const std::string& uri) const {
  const std::string escaped = absl::StrReplaceAll(uri, {{"\\", "\\\\"}, {"\"", "\\\""}});
  return Document(absl::StrCat(R"({"byteLength":)", bin_.size(), R"(,"uri":")", escaped, "\"}"));
}

std::string GltfWriter::Glb() const {
  std::string json = Document(absl::StrCat(R"({"byteLength":)", bin_.size(), "}"));
  while (json.size() % 4 != 0) json.push_back(' ');
  std::string bin = bin_;
  while (bin.size() % 4 != 0) bin.push_back('\0');
  std::string out = "glTF";
  AppendU32(&out, 2);
  AppendU32(&out, uint32_t(12 + 8 + json.size() + 8 + bin.size()));
  AppendU32(&out, uint32_t(json.size()));
  AppendU32(&out, 0x4E4F534A);  // "JSON"
  out += json;
  AppendU32(&out, uint32_t(bin.size()));
  AppendU32(&out, 0x004E4942);  // "BIN\0"
  out += bin;
  return out;
}

GltfWriter TetrahedronGltf() {
  GltfWriter w;
  w.AddVec3({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}});
  w.AddIndices({0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3});
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0},"indices":1}]})"};
  w.nodes = {R"({"mesh":0})"};
  w.scenes = {R"({"nodes":[0]})"};
  return w;
}

EdgeReport AnalyzeEdges(const Mesh& mesh) {
  struct Use {
    int count = 0, forward = 0;
    int label = -1;
    bool mixed = false;
  };
  std::map<std::pair<int, int>, Use> uses;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const int label = mesh.face_labels.empty() ? 0 : mesh.face_labels[f];
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.faces[f][k], b = mesh.faces[f][(k + 1) % 3];
      Use& use = uses[std::minmax(a, b)];
      ++use.count;
      if (a < b) ++use.forward;
      if (use.label >= 0 && use.label != label) use.mixed = true;
      use.label = label;
    }
  }
  EdgeReport report;
  report.edges = int(uses.size());
  for (const auto& [edge, use] : uses) {
    report.not_two_faces += use.count != 2;
    report.mixed_labels += use.mixed;
    report.same_direction += use.count == 2 && use.forward != 1;
  }
  return report;
}

double SignedVolume(const Mesh& mesh, int label) {
  double volume = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    if (label >= 0 && mesh.face_labels[f] != label) continue;
    const Vec3 a = mesh.positions[mesh.faces[f][0]], b = mesh.positions[mesh.faces[f][1]],
               c = mesh.positions[mesh.faces[f][2]];
    volume += Dot(a, Cross(b, c)) / 6.0;
  }
  return volume;
}

void LabelBounds(const Mesh& mesh, int label, Vec3* lo, Vec3* hi) {
  const float inf = std::numeric_limits<float>::infinity();
  *lo = {inf, inf, inf};
  *hi = {-inf, -inf, -inf};
  for (int f = 0; f < mesh.num_faces(); ++f) {
    if (label >= 0 && mesh.face_labels[f] != label) continue;
    for (int i : mesh.faces[f]) {
      const Vec3 p = mesh.positions[i];
      *lo = {std::min(lo->x, p.x), std::min(lo->y, p.y), std::min(lo->z, p.z)};
      *hi = {std::max(hi->x, p.x), std::max(hi->y, p.y), std::max(hi->z, p.z)};
    }
  }
}

}  // namespace pb::mesh_test
