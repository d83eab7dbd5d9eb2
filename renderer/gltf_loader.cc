// glTF 2.0 / GLB reader on top of tinygltf: the default scene's triangles, baked to world space.

#include <tiny_gltf.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <optional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/types/span.h"
#include "common/image_io.h"
#include "common/rng.h"
#include "renderer/internal/gltf_compression.h"
#include "renderer/internal/gltf_document.h"
#include "renderer/internal/gltf_files.h"
#include "renderer/internal/mesh_loaders.h"
#include "renderer/mesh.h"

namespace pb {
namespace {

constexpr Vec3 kMissingTextureGrey{0.5f, 0.5f, 0.5f};

// Handed to the image callback: which model is being filled, and whether to keep the bytes.
struct ImageCapture {
  const tinygltf::Model* model = nullptr;
  bool keep = true;
};

// Keeps the encoded bytes instead of letting tinygltf decode them, so that an undecodable
// texture is a warning (decoded later by DecodeImage) rather than a failed load.
bool CaptureImage(tinygltf::Image* image, const int index, std::string* err, std::string* warn,
                  int /*req_width*/, int /*req_height*/, const unsigned char* bytes, int size,
                  void* user_data) {
  const auto* capture = static_cast<const ImageCapture*>(user_data);
  if (image->bufferView >= 0) {
    // tinygltf checks that the view and its buffer exist, but not that the view fits.
    const tinygltf::BufferView& view = capture->model->bufferViews[image->bufferView];
    const size_t buffer_size = capture->model->buffers[view.buffer].data.size();
    if (view.byteLength > buffer_size || view.byteOffset > buffer_size - view.byteLength) {
      if (err)
        absl::StrAppend(err, "images[", index, "].bufferView: bufferViews[", image->bufferView,
                        "] (offset ", view.byteOffset, ", length ", view.byteLength,
                        ") exceeds buffers[", view.buffer, "] (", buffer_size, " bytes)\n");
      return false;
    }
  }
  image->as_is = true;
  if (capture->keep && bytes != nullptr && size > 0) image->image.assign(bytes, bytes + size);
  return true;
}

struct Vec3Key {
  std::array<uint32_t, 3> bits;
  bool operator==(const Vec3Key& o) const { return bits == o.bits; }
};
struct Vec3KeyHash {
  size_t operator()(const Vec3Key& k) const {
    return size_t(HashCombine(HashCombine(k.bits[0], k.bits[1]), k.bits[2]));
  }
};

// Merges exactly equal values, so non-indexed glTF triangles share their corners again.
class Welder {
 public:
  int Add(Vec3 v, std::vector<Vec3>* out) {
    Vec3Key key{{Bits(v.x), Bits(v.y), Bits(v.z)}};
    const auto [it, inserted] = ids_.emplace(key, int(out->size()));
    if (inserted) out->push_back(v);
    return it->second;
  }

 private:
  // +0 and -0 are the same point.
  static uint32_t Bits(float f) {
    f += 0.0f;
    uint32_t b;
    std::memcpy(&b, &f, sizeof b);
    return b;
  }
  std::unordered_map<Vec3Key, int, Vec3KeyHash> ids_;
};

Mat4 Translation(const std::vector<double>& t) {
  Mat4 m;
  m(0, 3) = float(t[0]);
  m(1, 3) = float(t[1]);
  m(2, 3) = float(t[2]);
  return m;
}

Mat4 Scale(const std::vector<double>& s) {
  Mat4 m;
  m(0, 0) = float(s[0]);
  m(1, 1) = float(s[1]);
  m(2, 2) = float(s[2]);
  return m;
}

// In double: a float matrix's products never overflow or underflow there, so the sign (what
// mirroring is told by) survives scales whose cube leaves float range.
double Det3(const Mat4& m) {
  auto e = [&m](int r, int k) { return double(m(r, k)); };
  return e(0, 0) * (e(1, 1) * e(2, 2) - e(1, 2) * e(2, 1)) - e(0, 1) * (e(1, 0) * e(2, 2) - e(1, 2) * e(2, 0)) +
         e(0, 2) * (e(1, 0) * e(2, 1) - e(1, 1) * e(2, 0));
}

// Inverse transpose of the upper 3x3 up to a positive factor: the cofactor matrix, with the
// determinant's sign so that mirrored normals still point outwards. Normals are renormalized,
// so the factor is free: the cofactors are taken in double and divided by the largest, so any
// finite transform gives float entries of at most 1.
Mat4 NormalMatrix(const Mat4& m) {
  double cof[3][3], big = 0;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) {
      const int r1 = (r + 1) % 3, r2 = (r + 2) % 3, k1 = (k + 1) % 3, k2 = (k + 2) % 3;
      cof[r][k] = double(m(r1, k1)) * m(r2, k2) - double(m(r1, k2)) * m(r2, k1);
      big = std::max(big, std::abs(cof[r][k]));
    }
  const double f = (big > 0 ? 1 / big : 1) * (Det3(m) < 0 ? -1 : 1);
  Mat4 c;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) c(r, k) = float(cof[r][k] * f);
  return c;
}

bool AllFinite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

// A typed window into a buffer, bounds already checked.
struct AccessorView {
  const unsigned char* data = nullptr;
  size_t stride = 0, count = 0;
  int component_type = 0, components = 0;
  bool normalized = false;
};

const char* TypeName(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return "SCALAR";
    case TINYGLTF_TYPE_VEC2:
      return "VEC2";
    case TINYGLTF_TYPE_VEC3:
      return "VEC3";
    case TINYGLTF_TYPE_VEC4:
      return "VEC4";
    default:
      return "a matrix or unknown type";
  }
}

float ReadComponent(const unsigned char* p, int type, bool normalized) {
  // Normalised integers as the glTF spec maps them to [-1, 1] / [0, 1].
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      const auto v = static_cast<signed char>(*p);
      return normalized ? std::max(v / 127.f, -1.f) : float(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      return normalized ? *p / 255.f : float(*p);
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      int16_t v;
      std::memcpy(&v, p, 2);
      return normalized ? std::max(v / 32767.f, -1.f) : float(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      uint16_t v;
      std::memcpy(&v, p, 2);
      return normalized ? v / 65535.f : float(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
      uint32_t v;
      std::memcpy(&v, p, 4);
      return float(v);
    }
    default:
      return 0;
  }
}

// Per primitive vertex: the attribute values read for it.
struct PrimitiveData {
  std::vector<Vec3> positions, normals;
  std::vector<Vec2> uvs;
  std::vector<uint32_t> indices;  // one per triangle corner
};

// Where a primitive's UVs come from: the TEXCOORD set its base colour texture reads, and
// that texture's KHR_texture_transform, baked into the UVs.
struct UvSource {
  std::string attribute = "TEXCOORD_0";
  const TextureTransform* transform = nullptr;
};

int Components(int type) { return tinygltf::GetNumComponentsInType(uint32_t(type)); }

class GltfReader {
 public:
  GltfReader(std::string path, const tinygltf::Model& model, const GltfDocument& doc,
             const LoadOptions& options)
      : path_(std::move(path)), model_(model), doc_(doc), options_(options) {}

  absl::StatusOr<Mesh> Read() {
    mesh_.source = path_;
    RETURN_IF_ERROR(VisitScene());
    if (mesh_.faces.empty())
      return absl::InvalidArgumentError(absl::StrCat(path_, ": no triangles in the scene (",
                                                     model_.meshes.size(), " meshes in the file)"));
    FinishAttributes();
    RemoveDegenerateFaces(mesh_);
    if (mesh_.faces.empty())
      return absl::InvalidArgumentError(
          absl::StrCat(path_, ": all ", mesh_.degenerate_skipped, " triangles are degenerate"));
    if (mesh_.degenerate_skipped > 0)
      mesh_.warnings.push_back(
          absl::StrCat(path_, ": skipped ", mesh_.degenerate_skipped, " degenerate triangles"));
    RETURN_IF_ERROR(ApplyMaterial());
    return std::move(mesh_);
  }

 private:
  absl::Status Error(absl::string_view field, absl::string_view message) const {
    return absl::InvalidArgumentError(absl::StrCat(path_, ": ", field, ": ", message));
  }

  // The bytes of bufferViews[index], bounds checked.
  absl::StatusOr<absl::Span<const unsigned char>> ViewBytes(int index,
                                                            const std::string& field) const {
    if (index < 0 || size_t(index) >= model_.bufferViews.size())
      return Error(field, absl::StrCat("bufferView ", index, " is missing or out of range (",
                                       model_.bufferViews.size(), " bufferViews)"));
    const tinygltf::BufferView& bv = model_.bufferViews[index];
    const std::string bv_name = absl::StrCat("bufferViews[", index, "]");
    if (bv.buffer < 0 || size_t(bv.buffer) >= model_.buffers.size())
      return Error(bv_name + ".buffer", absl::StrCat("buffer ", bv.buffer, " is out of range"));
    const std::vector<unsigned char>& buffer = model_.buffers[bv.buffer].data;
    if (bv.byteLength > buffer.size() || bv.byteOffset > buffer.size() - bv.byteLength)
      return Error(bv_name,
                   absl::StrCat("offset ", bv.byteOffset, " + length ", bv.byteLength,
                                " exceeds buffers[", bv.buffer, "] (", buffer.size(), " bytes)"));
    return absl::MakeConstSpan(buffer.data() + bv.byteOffset, bv.byteLength);
  }

  absl::StatusOr<AccessorView> View(int index, int type, const std::string& field) const {
    if (index < 0 || size_t(index) >= model_.accessors.size())
      return Error(field, absl::StrCat("accessor index ", index, " is out of range (",
                                       model_.accessors.size(), " accessors)"));
    const tinygltf::Accessor& acc = model_.accessors[index];
    const std::string name = absl::StrCat("accessors[", index, "]");
    if (acc.sparse.isSparse) return Error(name + ".sparse", "sparse accessors are not supported");
    if (acc.type != type)
      return Error(name + ".type", absl::StrCat("is ", TypeName(acc.type), ", but ", field,
                                                " needs ", TypeName(type)));
    const int component_size = tinygltf::GetComponentSizeInBytes(uint32_t(acc.componentType));
    if (component_size <= 0 || acc.componentType == TINYGLTF_COMPONENT_TYPE_DOUBLE ||
        acc.componentType == TINYGLTF_COMPONENT_TYPE_INT)
      return Error(name + ".componentType", absl::StrCat("invalid value ", acc.componentType));
    ASSIGN_OR_RETURN(const absl::Span<const unsigned char> bytes,
                     ViewBytes(acc.bufferView, name + ".bufferView"));
    const tinygltf::BufferView& bv = model_.bufferViews[acc.bufferView];
    const std::string bv_name = absl::StrCat("bufferViews[", acc.bufferView, "]");
    const int stride = acc.ByteStride(bv);
    const int components = tinygltf::GetNumComponentsInType(uint32_t(acc.type));
    const size_t element = size_t(component_size) * components;
    if (stride <= 0 || size_t(stride) < element)
      return Error(bv_name + ".byteStride", absl::StrCat("invalid stride ", bv.byteStride));
    if (acc.count > 0) {
      // Overflow-safe form of offset + (count - 1) * stride + element <= length.
      const bool fits = acc.byteOffset <= bv.byteLength &&
                        bv.byteLength - acc.byteOffset >= element &&
                        (acc.count - 1) <= (bv.byteLength - acc.byteOffset - element) / stride;
      if (!fits)
        return Error(name + ".count",
                     absl::StrCat(acc.count, " elements of ", element, " bytes (stride ", stride,
                                  ", offset ", acc.byteOffset, ") do not fit in ", bv_name, " (",
                                  bv.byteLength, " bytes)"));
    }
    AccessorView view;
    view.data = bytes.data() + acc.byteOffset;
    view.stride = size_t(stride);
    view.count = acc.count;
    view.component_type = acc.componentType;
    view.components = components;
    view.normalized = acc.normalized;
    return view;
  }

  // Reads a VEC2/VEC3 float attribute; every value must be finite.
  absl::StatusOr<std::vector<float>> ReadFloats(int index, int type,
                                                const std::string& field) const {
    ASSIGN_OR_RETURN(const AccessorView view, View(index, type, field));
    std::vector<float> out(view.count * view.components);
    const int size = tinygltf::GetComponentSizeInBytes(uint32_t(view.component_type));
    for (size_t i = 0; i < view.count; ++i)
      for (int c = 0; c < view.components; ++c) {
        const float v = ReadComponent(view.data + i * view.stride + size_t(c) * size,
                                      view.component_type, view.normalized);
        if (!std::isfinite(v))
          return Error(field, absl::StrCat("accessors[", index, "] element ", i, " is not finite"));
        out[i * view.components + c] = v;
      }
    return out;
  }

  absl::StatusOr<std::vector<uint32_t>> ReadIndices(int index, const std::string& field) const {
    ASSIGN_OR_RETURN(const AccessorView view, View(index, TINYGLTF_TYPE_SCALAR, field));
    std::vector<uint32_t> out(view.count);
    for (size_t i = 0; i < view.count; ++i) {
      const unsigned char* p = view.data + i * view.stride;
      switch (view.component_type) {
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          out[i] = *p;
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t v;
          std::memcpy(&v, p, 2);
          out[i] = v;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
          std::memcpy(&out[i], p, 4);
          break;
        default:
          return Error(absl::StrCat("accessors[", index, "].componentType"),
                       absl::StrCat(view.component_type, " is not an index type"));
      }
    }
    return out;
  }

  absl::Status VisitScene() {
    std::vector<int> roots;
    std::string roots_field;
    if (!model_.scenes.empty()) {
      if (model_.defaultScene >= int(model_.scenes.size()))
        return Error("scene", absl::StrCat(model_.defaultScene, " is out of range (",
                                           model_.scenes.size(), " scenes)"));
      const int scene = std::max(model_.defaultScene, 0);
      roots = model_.scenes[scene].nodes;
      roots_field = absl::StrCat("scenes[", scene, "].nodes");
    } else {
      // No scene: every node that is nobody's child is a root.
      std::vector<bool> is_child(model_.nodes.size());
      for (const tinygltf::Node& node : model_.nodes)
        for (int c : node.children)
          if (c >= 0 && size_t(c) < is_child.size()) is_child[c] = true;
      for (size_t i = 0; i < is_child.size(); ++i)
        if (!is_child[i]) roots.push_back(int(i));
      roots_field = "nodes";
    }
    std::vector<bool> visited(model_.nodes.size());
    struct Pending {
      int node;
      Mat4 parent;
      std::string field;
    };
    std::vector<Pending> stack;
    for (size_t i = roots.size(); i-- > 0;)
      stack.push_back({roots[i], Mat4(), absl::StrCat(roots_field, "[", i, "]")});
    while (!stack.empty()) {
      const Pending item = std::move(stack.back());
      stack.pop_back();
      if (item.node < 0 || size_t(item.node) >= model_.nodes.size())
        return Error(item.field, absl::StrCat("node ", item.node, " is out of range (",
                                              model_.nodes.size(), " nodes)"));
      if (visited[item.node])
        return Error(item.field, absl::StrCat("nodes[", item.node,
                                              "] is reached twice (a cycle or a shared child)"));
      visited[item.node] = true;
      const tinygltf::Node& node = model_.nodes[item.node];
      ASSIGN_OR_RETURN(const Mat4 local, LocalMatrix(item.node));
      const Mat4 world = item.parent * local;
      // Finite doubles can leave float range in the product (or in the cast of a large entry).
      if (!std::all_of(world.m.begin(), world.m.end(), [](float x) { return std::isfinite(x); }))
        return Error(absl::StrCat("nodes[", item.node, "]"),
                     "its world transform (its own and its ancestors' translation, rotation, scale "
                     "or matrix) overflows single precision");
      if (node.mesh >= 0 || node.mesh < -1) RETURN_IF_ERROR(AddMesh(item.node, world));
      for (size_t c = node.children.size(); c-- > 0;)
        stack.push_back(
            {node.children[c], world, absl::StrCat("nodes[", item.node, "].children[", c, "]")});
    }
    return absl::OkStatus();
  }

  absl::StatusOr<Mat4> LocalMatrix(int index) const {
    const tinygltf::Node& node = model_.nodes[index];
    const std::string name = absl::StrCat("nodes[", index, "]");
    if (!node.matrix.empty()) {
      if (node.matrix.size() != 16 || !AllFinite(node.matrix))
        return Error(name + ".matrix", "must be 16 finite numbers");
      // glTF stores matrices column-major.
      Mat4 m;
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) m(r, c) = float(node.matrix[c * 4 + r]);
      return m;
    }
    const auto check = [&](const std::vector<double>& v, size_t n, const char* what) {
      return v.empty() || (v.size() == n && AllFinite(v))
                 ? absl::OkStatus()
                 : Error(absl::StrCat(name, ".", what),
                         absl::StrCat("must be ", n, " finite numbers"));
    };
    RETURN_IF_ERROR(check(node.translation, 3, "translation"));
    RETURN_IF_ERROR(check(node.rotation, 4, "rotation"));
    RETURN_IF_ERROR(check(node.scale, 3, "scale"));
    Mat4 m;
    if (!node.translation.empty()) m = m * Translation(node.translation);
    if (!node.rotation.empty()) {
      const auto& q = node.rotation;
      if (std::all_of(q.begin(), q.end(), [](double c) { return c == 0; }))
        return Error(name + ".rotation", "is a zero quaternion");
      m = m * QuaternionRotation(q[0], q[1], q[2], q[3]);
    }
    if (!node.scale.empty()) m = m * Scale(node.scale);
    return m;
  }

  absl::Status AddMesh(int node_index, const Mat4& world) {
    const int mesh_index = model_.nodes[node_index].mesh;
    if (size_t(mesh_index) >= model_.meshes.size() || mesh_index < 0)
      return Error(
          absl::StrCat("nodes[", node_index, "].mesh"),
          absl::StrCat(mesh_index, " is out of range (", model_.meshes.size(), " meshes)"));
    const tinygltf::Mesh& mesh = model_.meshes[mesh_index];
    for (size_t p = 0; p < mesh.primitives.size(); ++p)
      RETURN_IF_ERROR(AddPrimitive(mesh_index, int(p), world));
    return absl::OkStatus();
  }

  absl::StatusOr<UvSource> UvSourceFor(int material) const {
    UvSource source;
    if (material < 0) return source;
    const tinygltf::TextureInfo& info =
        model_.materials[material].pbrMetallicRoughness.baseColorTexture;
    if (info.index < 0) return source;
    int set = info.texCoord;
    if (const auto it = doc_.base_color_transforms.find(material);
        it != doc_.base_color_transforms.end()) {
      source.transform = &it->second;
      if (it->second.tex_coord >= 0) set = it->second.tex_coord;
    }
    if (set < 0)
      return Error(absl::StrCat("materials[", material,
                                "].pbrMetallicRoughness.baseColorTexture.texCoord"),
                   absl::StrCat(set, " is negative"));
    source.attribute = absl::StrCat("TEXCOORD_", set);
    return source;
  }

  // Decodes a KHR_draco_mesh_compression primitive's compressed attributes and triangles;
  // nullopt for an uncompressed primitive.
  absl::StatusOr<std::optional<DracoGeometry>> DecodeDraco(int mesh_index, int prim_index,
                                                           const std::vector<std::string>& wanted,
                                                           const std::string& field) const {
    const auto it = doc_.draco.find({mesh_index, prim_index});
    if (it == doc_.draco.end()) return std::nullopt;
    const DracoPrimitive& draco = it->second;
    const tinygltf::Primitive& prim = model_.meshes[mesh_index].primitives[prim_index];
    const std::string ext = field + ".extensions.KHR_draco_mesh_compression";
    // The declared index count bounds the work before the bitstream is trusted.
    if (draco.indices >= 0 && size_t(draco.indices) < model_.accessors.size() &&
        int64_t(model_.accessors[draco.indices].count / 3) > options_.max_faces)
      return absl::ResourceExhaustedError(absl::StrCat(
          path_, ": ", field, ".indices: ", model_.accessors[draco.indices].count / 3,
          " triangles, more than ", options_.max_faces, " (LoadOptions.max_faces)"));
    ASSIGN_OR_RETURN(const absl::Span<const unsigned char> bytes,
                     ViewBytes(draco.buffer_view, ext + ".bufferView"));
    std::vector<DracoAttributeRequest> requests;
    for (const std::string& name : wanted) {
      const auto id = draco.attributes.find(name);
      const auto accessor = prim.attributes.find(name);
      if (id == draco.attributes.end() || accessor == prim.attributes.end()) continue;
      if (accessor->second < 0 || size_t(accessor->second) >= model_.accessors.size())
        return Error(field + ".attributes." + name,
                     absl::StrCat("accessor index ", accessor->second, " is out of range (",
                                  model_.accessors.size(), " accessors)"));
      requests.push_back({name, id->second, Components(model_.accessors[accessor->second].type)});
    }
    absl::StatusOr<DracoGeometry> decoded = DecodeDracoMesh(bytes.data(), bytes.size(), requests);
    if (!decoded.ok())
      return absl::Status(decoded.status().code(),
                          absl::StrCat(path_, ": ", ext, ": ", decoded.status().message()));
    return std::optional<DracoGeometry>(*std::move(decoded));
  }

  // A float attribute from the Draco data when it holds it, else from its accessor; empty
  // when the primitive lacks it. Every value must be finite.
  absl::StatusOr<std::vector<float>> ReadAttribute(const tinygltf::Primitive& prim,
                                                   const std::string& name, int type,
                                                   const std::optional<DracoGeometry>& draco,
                                                   const std::string& field) const {
    const auto it = prim.attributes.find(name);
    if (it == prim.attributes.end()) return std::vector<float>();
    const std::string f = field + ".attributes." + name;
    if (draco.has_value())
      if (const auto d = draco->attributes.find(name); d != draco->attributes.end()) {
        if (model_.accessors[it->second].type != type)
          return Error(absl::StrCat("accessors[", it->second, "].type"),
                       absl::StrCat("is ", TypeName(model_.accessors[it->second].type), ", but ",
                                    f, " needs ", TypeName(type)));
        for (size_t i = 0; i < d->second.size(); ++i)
          if (!std::isfinite(d->second[i]))
            return Error(f, absl::StrCat("Draco value ", i, " is not finite"));
        return d->second;
      }
    return ReadFloats(it->second, type, f);
  }

  absl::StatusOr<PrimitiveData> ReadPrimitive(int mesh_index, int prim_index,
                                              const std::string& field) const {
    const tinygltf::Primitive& prim = model_.meshes[mesh_index].primitives[prim_index];
    ASSIGN_OR_RETURN(const UvSource uv_source, UvSourceFor(prim.material));
    ASSIGN_OR_RETURN(const std::optional<DracoGeometry> draco,
                     DecodeDraco(mesh_index, prim_index,
                                 {"POSITION", "NORMAL", uv_source.attribute}, field));
    PrimitiveData data;
    if (prim.attributes.count("POSITION") == 0)
      return Error(field + ".attributes.POSITION", "is missing");
    ASSIGN_OR_RETURN(const std::vector<float> p,
                     ReadAttribute(prim, "POSITION", TINYGLTF_TYPE_VEC3, draco, field));
    const size_t n = p.size() / 3;
    for (size_t i = 0; i < n; ++i) data.positions.push_back({p[3 * i], p[3 * i + 1], p[3 * i + 2]});

    ASSIGN_OR_RETURN(const std::vector<float> normals,
                     ReadAttribute(prim, "NORMAL", TINYGLTF_TYPE_VEC3, draco, field));
    if (!normals.empty() && normals.size() / 3 != n)
      return Error(field + ".attributes.NORMAL",
                   absl::StrCat(normals.size() / 3, " normals for ", n, " positions"));
    for (size_t i = 0; i < normals.size() / 3; ++i)
      data.normals.push_back({normals[3 * i], normals[3 * i + 1], normals[3 * i + 2]});

    ASSIGN_OR_RETURN(const std::vector<float> uvs,
                     ReadAttribute(prim, uv_source.attribute, TINYGLTF_TYPE_VEC2, draco, field));
    const std::string uv_field = field + ".attributes." + uv_source.attribute;
    if (!uvs.empty() && uvs.size() / 2 != n)
      return Error(uv_field, absl::StrCat(uvs.size() / 2, " texcoords for ", n, " positions"));
    for (size_t i = 0; i < uvs.size() / 2; ++i) {
      Vec2 uv{uvs[2 * i], uvs[2 * i + 1]};
      if (uv_source.transform != nullptr) uv = uv_source.transform->Apply(uv);
      if (!std::isfinite(uv.x) || !std::isfinite(uv.y))
        return Error(uv_field,
                     absl::StrCat("element ", i, " is not finite after KHR_texture_transform"));
      // glTF puts v = 0 at the top of the image, OBJ (and Mesh) at the bottom.
      data.uvs.push_back({uv.x, 1.f - uv.y});
    }

    std::string index_field = field + ".indices";
    if (draco.has_value()) {
      data.indices = draco->indices;
      index_field = field + ".extensions.KHR_draco_mesh_compression";
    } else if (prim.indices >= 0) {
      ASSIGN_OR_RETURN(data.indices, ReadIndices(prim.indices, index_field));
    } else {
      data.indices.resize(n);
      for (size_t i = 0; i < n; ++i) data.indices[i] = uint32_t(i);
    }
    for (size_t i = 0; i < data.indices.size(); ++i)
      if (data.indices[i] >= n)
        return Error(index_field, absl::StrCat("index ", data.indices[i], " at position ", i,
                                               " is out of range (", n, " vertices)"));
    return data;
  }

  absl::Status AddPrimitive(int mesh_index, int prim_index, const Mat4& world) {
    const tinygltf::Primitive& prim = model_.meshes[mesh_index].primitives[prim_index];
    const std::string field = absl::StrCat("meshes[", mesh_index, "].primitives[", prim_index, "]");
    const int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
    if (mode < TINYGLTF_MODE_TRIANGLES) {
      mesh_.warnings.push_back(
          absl::StrCat(path_, ": ", field, ": points/lines primitive (mode ", mode, ") skipped"));
      return absl::OkStatus();
    }
    if (mode > TINYGLTF_MODE_TRIANGLE_FAN)
      return Error(field + ".mode", absl::StrCat("unknown mode ", mode));
    if (prim.material < -1 || prim.material >= int(model_.materials.size()))
      return Error(field + ".material", absl::StrCat(prim.material, " is out of range (",
                                                     model_.materials.size(), " materials)"));
    if (doc_.draco.count({mesh_index, prim_index}) > 0 && mode != TINYGLTF_MODE_TRIANGLES)
      return Error(field + ".mode", absl::StrCat("is ", mode,
                                                 "; KHR_draco_mesh_compression primitives are "
                                                 "read as TRIANGLES (4) only"));
    ASSIGN_OR_RETURN(const PrimitiveData data, ReadPrimitive(mesh_index, prim_index, field));

    const std::vector<uint32_t>& idx = data.indices;
    std::vector<std::array<uint32_t, 3>> tris;
    if (mode == TINYGLTF_MODE_TRIANGLES) {
      if (idx.size() % 3 != 0)
        return Error(prim.indices >= 0 ? field + ".indices" : field + ".attributes.POSITION",
                     absl::StrCat("count ", idx.size(), " is not a multiple of 3"));
      for (size_t i = 0; i + 2 < idx.size(); i += 3)
        tris.push_back({idx[i], idx[i + 1], idx[i + 2]});
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
      // Every other strip triangle is flipped to keep one winding.
      for (size_t i = 0; i + 2 < idx.size(); ++i)
        tris.push_back(i % 2 == 0 ? std::array<uint32_t, 3>{idx[i], idx[i + 1], idx[i + 2]}
                                  : std::array<uint32_t, 3>{idx[i + 1], idx[i], idx[i + 2]});
    } else {
      for (size_t i = 1; i + 1 < idx.size(); ++i) tris.push_back({idx[0], idx[i], idx[i + 1]});
    }
    if (int64_t(mesh_.faces.size() + tris.size()) > options_.max_faces)
      return absl::ResourceExhaustedError(absl::StrCat(path_, ": ", field, ": more than ",
                                                       options_.max_faces,
                                                       " triangles (LoadOptions.max_faces)"));

    // A mirroring transform flips the winding; swapping two corners restores counter-clockwise.
    const bool mirrored = Det3(world) < 0;
    const Mat4 normal_matrix = NormalMatrix(world);
    std::vector<int> pos_id(data.positions.size()), nrm_id, uv_id;
    for (size_t i = 0; i < data.positions.size(); ++i) {
      const Vec3 p = world.TransformPoint(data.positions[i]);
      if (!IsFinite(p))
        return Error(field + ".attributes.POSITION",
                     absl::StrCat("vertex ", i, " overflows single precision under its node's transform"));
      pos_id[i] = positions_.Add(p, &mesh_.positions);
    }
    for (const Vec3& n : data.normals)
      nrm_id.push_back(normals_.Add(Normalize(normal_matrix.TransformDir(n)), &mesh_.normals));
    for (const Vec2& uv : data.uvs) uv_id.push_back(uvs_.Add({uv.x, uv.y, 0}, &uv3_));

    const auto corners = [&](const std::vector<int>& ids, const std::array<uint32_t, 3>& t) {
      if (ids.empty()) return Tri{-1, -1, -1};
      return mirrored ? Tri{ids[t[0]], ids[t[2]], ids[t[1]]} : Tri{ids[t[0]], ids[t[1]], ids[t[2]]};
    };
    for (const auto& t : tris) {
      mesh_.faces.push_back(corners(pos_id, t));
      uv_faces_.push_back(corners(uv_id, t));
      normal_faces_.push_back(corners(nrm_id, t));
    }
    if (prim.material >= 0 && std::find(used_materials_.begin(), used_materials_.end(),
                                        prim.material) == used_materials_.end())
      used_materials_.push_back(prim.material);
    return absl::OkStatus();
  }

  void FinishAttributes() {
    for (const Vec3& uv : uv3_) mesh_.uvs.push_back({uv.x, uv.y});
    AdoptFaceAttributes(mesh_, std::move(uv_faces_), std::move(normal_faces_), path_,
                        "texture coordinates");
  }

  absl::Status ApplyMaterial() {
    if (used_materials_.empty()) return absl::OkStatus();
    const int m = used_materials_.front();
    if (used_materials_.size() > 1)
      mesh_.warnings.push_back(absl::StrCat(path_, ": ", used_materials_.size(),
                                            " materials used; only materials[", m,
                                            "] is kept (one base colour per mesh)"));
    const tinygltf::PbrMetallicRoughness& pbr = model_.materials[m].pbrMetallicRoughness;
    const std::string field = absl::StrCat("materials[", m, "].pbrMetallicRoughness");
    const std::vector<double>& f = pbr.baseColorFactor;
    if (f.size() != 4 || !AllFinite(f))
      return Error(field + ".baseColorFactor", "must be 4 finite numbers");
    mesh_.base_color_factor = {float(f[0]), float(f[1]), float(f[2])};
    const int tex = pbr.baseColorTexture.index;
    if (tex < 0 || !options_.load_textures) return absl::OkStatus();
    if (size_t(tex) >= model_.textures.size())
      return Error(field + ".baseColorTexture.index",
                   absl::StrCat(tex, " is out of range (", model_.textures.size(), " textures)"));
    const int source = model_.textures[tex].source;
    if (source < -1 || source >= int(model_.images.size()))
      return Error(absl::StrCat("textures[", tex, "].source"),
                   absl::StrCat(source, " is out of range (", model_.images.size(), " images)"));
    absl::StatusOr<Image> image = absl::NotFoundError("the texture has no image source");
    if (source >= 0) {
      const tinygltf::Image& img = model_.images[source];
      const std::string what = absl::StrCat(path_, " images[", source, "]");
      image = img.image.empty()
                  ? absl::NotFoundError(absl::StrCat("'", img.uri, "' could not be read"))
                  : DecodeImage(img.image.data(), img.image.size(), what);
    }
    if (image.ok()) {
      mesh_.base_color = ToRgbOrRgba(*std::move(image));
      return absl::OkStatus();
    }
    mesh_.warnings.push_back(absl::StrCat(path_, ": ", field,
                                          ".baseColorTexture: ", image.status().message(),
                                          "; continuing without texture"));
    // Without its texture the declared factor is the colour; white would only mean "unset".
    const Vec3 c = mesh_.base_color_factor;
    if (c.x == 1 && c.y == 1 && c.z == 1) mesh_.base_color_factor = kMissingTextureGrey;
    return absl::OkStatus();
  }

  const std::string path_;
  const tinygltf::Model& model_;
  const GltfDocument& doc_;
  const LoadOptions& options_;
  Mesh mesh_;
  Welder positions_, normals_, uvs_;
  std::vector<Vec3> uv3_;                     // UVs welded as (u, v, 0)
  std::vector<Tri> uv_faces_, normal_faces_;  // -1 where a primitive lacks the attribute
  std::vector<int> used_materials_;
};

// Replaces every EXT_meshopt_compression bufferView by its decoded bytes, in a buffer of its
// own, so that accessors read it like any other view. The decoded total is held to
// LoadOptions.max_file_bytes.
absl::Status ExpandMeshopt(const std::string& path, const GltfDocument& doc,
                           const LoadOptions& options, tinygltf::Model* model) {
  for (int b : doc.fallback_buffers)
    if (size_t(b) < model->buffers.size()) model->buffers[b].data.clear();
  const uint64_t budget = uint64_t(std::max<int64_t>(options.max_file_bytes, 0));
  uint64_t decoded_total = 0;
  for (const auto& [index, ext] : doc.meshopt) {
    const std::string field =
        absl::StrCat(path, ": bufferViews[", index, "].extensions.EXT_meshopt_compression");
    if (size_t(index) >= model->bufferViews.size()) continue;  // both read the same array
    if (ext.buffer < 0 || size_t(ext.buffer) >= model->buffers.size())
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".buffer: ", ext.buffer, " is out of range (", model->buffers.size(), " buffers)"));
    const std::vector<unsigned char>& source = model->buffers[ext.buffer].data;
    if (ext.byte_length > source.size() || ext.byte_offset > source.size() - ext.byte_length)
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": offset ", ext.byte_offset, " + length ", ext.byte_length,
                       " exceeds buffers[", ext.buffer, "] (", source.size(), " bytes)"));
    const uint64_t stride = ext.stream.byte_stride;
    if (stride > 0 && ext.stream.count > (budget - decoded_total) / stride)
      return absl::ResourceExhaustedError(
          absl::StrCat(field, ": ", ext.stream.count, " elements of ", stride,
                       " bytes decode to more than LoadOptions.max_file_bytes (", budget,
                       " bytes, all views together)"));
    absl::StatusOr<std::vector<unsigned char>> decoded = DecodeMeshoptStream(
        ext.stream, source.data() + ext.byte_offset, size_t(ext.byte_length));
    if (!decoded.ok())
      return absl::Status(decoded.status().code(),
                          absl::StrCat(field, ": ", decoded.status().message()));
    decoded_total += decoded->size();
    tinygltf::Buffer buffer;
    buffer.data = *std::move(decoded);
    model->buffers.push_back(std::move(buffer));  // `source` is not used past this point
    tinygltf::BufferView& view = model->bufferViews[index];
    view.buffer = int(model->buffers.size()) - 1;
    view.byteOffset = 0;
    // Vertex data is laid out at the stream's stride, whether or not the view repeats it.
    if (ext.stream.mode == MeshoptMode::kAttributes && view.byteStride == 0)
      view.byteStride = size_t(stride);
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Mesh> LoadGltf(const std::string& path, const LoadOptions& options) {
  ASSIGN_OR_RETURN(const std::string bytes, ReadMeshFile(path, options.max_file_bytes));
  absl::StatusOr<GltfDocument> doc = ReadGltfDocument(bytes);
  if (!doc.ok())
    return absl::Status(doc.status().code(), absl::StrCat(path, ": ", doc.status().message()));
  const std::string& parsed = doc->rewritten.empty() ? bytes : doc->rewritten;
  if (parsed.size() > std::numeric_limits<unsigned int>::max())
    return absl::ResourceExhaustedError(
        absl::StrCat(path, ": glTF files over 4 GiB are not supported"));
  tinygltf::Model model;
  tinygltf::TinyGLTF parser;
  ImageCapture capture{&model, options.load_textures};
  parser.SetImageLoader(CaptureImage, &capture);
  GltfFileAccess files(path, options, doc->uris);
  parser.SetFsCallbacks(files.Callbacks());
  std::string err, warn;
  bool ok = false;
  try {
    // No base folder: the callbacks resolve each URI themselves (GltfFileAccess).
    ok = doc->binary
             ? parser.LoadBinaryFromMemory(&model, &err, &warn,
                                           reinterpret_cast<const unsigned char*>(parsed.data()),
                                           static_cast<unsigned int>(parsed.size()), "")
             : parser.LoadASCIIFromString(&model, &err, &warn, parsed.data(),
                                          static_cast<unsigned int>(parsed.size()), "");
  } catch (const std::exception& e) {
    // tinygltf's JSON layer may throw on some malformed input; keep it inside this module.
    err = e.what();
  }
  // A refused URI fails the load even where tinygltf only warned (images).
  if (!files.failure().ok())
    return absl::Status(files.failure().code(),
                        absl::StrCat(path, ": ", files.failure().message()));
  if (!ok) {
    while (!err.empty() && (err.back() == '\n' || err.back() == ' ')) err.pop_back();
    return absl::InvalidArgumentError(absl::StrCat(path, ": invalid ", doc->binary ? "GLB" : "glTF",
                                                   ": ", err.empty() ? "parse error" : err));
  }
  RETURN_IF_ERROR(ExpandMeshopt(path, *doc, options, &model));
  ASSIGN_OR_RETURN(Mesh mesh, GltfReader(path, model, *doc, options).Read());
  std::vector<std::string> warnings;
  while (!warn.empty() && warn.back() == '\n') warn.pop_back();
  if (!warn.empty()) warnings.push_back(absl::StrCat(path, ": ", warn));
  for (const std::string& w : doc->warnings) warnings.push_back(absl::StrCat(path, ": ", w));
  mesh.warnings.insert(mesh.warnings.begin(), warnings.begin(), warnings.end());
  return mesh;
}

}  // namespace pb
