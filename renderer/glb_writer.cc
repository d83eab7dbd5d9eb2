#include "renderer/glb_writer.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>
#include <sstream>
#include <unordered_map>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/atomic_file.h"
#include "common/image_io.h"

namespace pb {
namespace {

constexpr double kRoughness = 0.8;
// A GLB stores its total length in 32 bits; keep room for the JSON chunk.
constexpr size_t kMaxBinaryBytes =
    size_t(std::numeric_limits<uint32_t>::max()) - (size_t(64) << 20);

// One output vertex: glTF has a single index per vertex, so every distinct
// (position, uv, normal) corner becomes its own vertex.
struct CornerKey {
  int position, uv, normal;
  bool operator==(const CornerKey& o) const {
    return position == o.position && uv == o.uv && normal == o.normal;
  }
};

struct CornerKeyHash {
  size_t operator()(const CornerKey& k) const {
    uint64_t h = uint32_t(k.position);
    h = h * 0x9E3779B97F4A7C15ull ^ uint32_t(k.uv);
    h = h * 0x9E3779B97F4A7C15ull ^ uint32_t(k.normal);
    return size_t(h ^ (h >> 29));
  }
};

struct ExportVertices {
  std::vector<Vec3> positions, normals;
  std::vector<Vec2> uvs;
  std::vector<uint32_t> indices;
};

bool IsFiniteUv(Vec2 a) { return std::isfinite(a.x) && std::isfinite(a.y); }

absl::Status CheckIndices(const std::vector<Tri>& faces, size_t size, const char* field,
                          const char* target) {
  for (size_t f = 0; f < faces.size(); ++f)
    for (int k = 0; k < 3; ++k)
      if (faces[f][k] < 0 || size_t(faces[f][k]) >= size)
        return absl::InvalidArgumentError(absl::StrCat(field, "[", f, "][", k, "] = ", faces[f][k],
                                                       " is out of range: the mesh has ", size, " ",
                                                       target));
  return absl::OkStatus();
}

absl::Status CheckInputs(const Mesh& mesh, const Image& base_color, const GlbOptions& options) {
  if (mesh.faces.empty()) return absl::InvalidArgumentError("the mesh has no faces");
  if (!mesh.has_uvs())
    return absl::FailedPreconditionError(
        "the mesh has no UVs (face_uvs is empty); unwrap it first");
  if (mesh.face_uvs.size() != mesh.faces.size())
    return absl::InvalidArgumentError(absl::StrCat("face_uvs has ", mesh.face_uvs.size(),
                                                   " entries for ", mesh.faces.size(), " faces"));
  RETURN_IF_ERROR(CheckIndices(mesh.faces, mesh.positions.size(), "faces", "positions"));
  RETURN_IF_ERROR(CheckIndices(mesh.face_uvs, mesh.uvs.size(), "face_uvs", "uvs"));
  if (!mesh.normals.empty()) {
    if (!mesh.face_normals.empty()) {
      if (mesh.face_normals.size() != mesh.faces.size())
        return absl::InvalidArgumentError(absl::StrCat("face_normals has ",
                                                       mesh.face_normals.size(), " entries for ",
                                                       mesh.faces.size(), " faces"));
      RETURN_IF_ERROR(
          CheckIndices(mesh.face_normals, mesh.normals.size(), "face_normals", "normals"));
    } else if (mesh.normals.size() != mesh.positions.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("face_normals is empty, so normals must be per position, but there are ",
                       mesh.normals.size(), " normals for ", mesh.positions.size(), " positions"));
    }
  }
  for (size_t i = 0; i < mesh.positions.size(); ++i)
    if (!IsFinite(mesh.positions[i]))
      return absl::InvalidArgumentError(absl::StrCat("positions[", i, "] is not finite"));
  for (size_t i = 0; i < mesh.uvs.size(); ++i)
    if (!IsFiniteUv(mesh.uvs[i]))
      return absl::InvalidArgumentError(absl::StrCat("uvs[", i, "] is not finite"));
  if (!(options.scale > 0) || !std::isfinite(options.scale) || !IsFinite(options.translate))
    return absl::InvalidArgumentError(
        absl::StrCat("GlbOptions: scale must be positive and finite (got ", options.scale,
                     ") and translate finite"));
  if (base_color.width <= 0 || base_color.height <= 0 || base_color.channels < 1 ||
      base_color.channels > 4 ||
      base_color.data.size() != size_t(base_color.width) * base_color.height * base_color.channels)
    return absl::InvalidArgumentError(absl::StrCat(
        "base colour texture has an invalid shape ", base_color.width, "x", base_color.height, "x",
        base_color.channels, " with ", base_color.data.size(), " values"));
  return absl::OkStatus();
}

// Area-weighted: the unnormalised cross product is twice the face area.
std::vector<Vec3> SmoothNormals(const Mesh& mesh) {
  std::vector<Vec3> sum(mesh.positions.size());
  for (const Tri& t : mesh.faces) {
    const Vec3 n = Cross(mesh.positions[t[1]] - mesh.positions[t[0]],
                         mesh.positions[t[2]] - mesh.positions[t[0]]);
    for (int k = 0; k < 3; ++k) sum[t[k]] += n;
  }
  for (Vec3& n : sum) n = Normalize(n);
  return sum;
}

// glTF requires unit normals; unusable input normals fall back to the smooth one.
Vec3 UnitNormal(Vec3 candidate, Vec3 smooth) {
  const Vec3 n = IsFinite(candidate) ? Normalize(candidate) : Vec3{};
  if (Dot(n, n) > 0.5f) return n;
  if (Dot(smooth, smooth) > 0.5f) return smooth;
  return {0, 0, 1};  // only faces of zero area touch this vertex
}

absl::StatusOr<ExportVertices> SplitVertices(const Mesh& mesh, const GlbOptions& options) {
  const bool has_normals = !mesh.normals.empty();
  const std::vector<Vec3> smooth = SmoothNormals(mesh);
  ExportVertices out;
  std::unordered_map<CornerKey, uint32_t, CornerKeyHash> index_of;
  index_of.reserve(mesh.faces.size() * 2);
  out.indices.reserve(mesh.faces.size() * 3);
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    std::array<uint32_t, 3> tri;
    for (int k = 0; k < 3; ++k) {
      const int p = mesh.faces[f][k];
      const int n = !has_normals ? -1 : mesh.face_normals.empty() ? p : mesh.face_normals[f][k];
      const CornerKey key{p, mesh.face_uvs[f][k], n};
      auto [it, inserted] = index_of.try_emplace(key, uint32_t(out.positions.size()));
      if (inserted) {
        const Vec3 q = (mesh.positions[p] - options.translate) / options.scale;
        if (!IsFinite(q))
          return absl::InvalidArgumentError(
              absl::StrCat("positions[", p, "] is not finite after the GlbOptions transform"));
        out.positions.push_back(q);
        out.normals.push_back(UnitNormal(has_normals ? mesh.normals[n] : smooth[p], smooth[p]));
        const Vec2 uv = mesh.uvs[key.uv];
        out.uvs.push_back({uv.x, 1.f - uv.y});  // OBJ puts v = 0 at the bottom, glTF at the top
      }
      tri[k] = it->second;
    }
    // Repeated indices draw nothing and make the validator warn.
    if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2]) continue;
    out.indices.insert(out.indices.end(), tri.begin(), tri.end());
  }
  if (out.indices.empty())
    return absl::InvalidArgumentError("every face of the mesh is degenerate (repeated corners)");
  return out;
}

// Appends `bytes` to the single binary buffer as a new 4-byte aligned buffer view.
int AddBufferView(tinygltf::Model& model, const void* bytes, size_t size, int target) {
  std::vector<unsigned char>& data = model.buffers[0].data;
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = data.size();
  view.byteLength = size;
  view.target = target;
  const auto* p = static_cast<const unsigned char*>(bytes);
  data.insert(data.end(), p, p + size);
  data.resize((data.size() + 3) / 4 * 4, 0);
  model.bufferViews.push_back(view);
  return int(model.bufferViews.size()) - 1;
}

int AddAccessor(tinygltf::Model& model, int view, int component_type, int type, size_t count) {
  tinygltf::Accessor accessor;
  accessor.bufferView = view;
  accessor.byteOffset = 0;
  accessor.componentType = component_type;
  accessor.type = type;
  accessor.count = count;
  model.accessors.push_back(accessor);
  return int(model.accessors.size()) - 1;
}

template <typename T>
int AddVectorAccessor(tinygltf::Model& model, const std::vector<T>& values, int type) {
  const int view =
      AddBufferView(model, values.data(), values.size() * sizeof(T), TINYGLTF_TARGET_ARRAY_BUFFER);
  return AddAccessor(model, view, TINYGLTF_COMPONENT_TYPE_FLOAT, type, values.size());
}

int AddIndexAccessor(tinygltf::Model& model, const std::vector<uint32_t>& indices,
                     size_t num_vertices) {
  // The largest value of the type is reserved (primitive restart), hence the strict bound.
  if (num_vertices < 65536) {
    const std::vector<uint16_t> shorts(indices.begin(), indices.end());
    const int view = AddBufferView(model, shorts.data(), shorts.size() * sizeof(uint16_t),
                                   TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    return AddAccessor(model, view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR,
                       shorts.size());
  }
  const int view = AddBufferView(model, indices.data(), indices.size() * sizeof(uint32_t),
                                 TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  return AddAccessor(model, view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                     indices.size());
}

tinygltf::Model BuildModel(const ExportVertices& v, const std::vector<unsigned char>& png,
                           const Image& base_color, const GlbOptions& options) {
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = options.generator;
  model.buffers.resize(1);

  tinygltf::Primitive primitive;
  primitive.mode = TINYGLTF_MODE_TRIANGLES;
  primitive.material = 0;
  const int position = AddVectorAccessor(model, v.positions, TINYGLTF_TYPE_VEC3);
  Vec3 lo = v.positions[0], hi = v.positions[0];
  for (const Vec3& p : v.positions) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  }
  model.accessors[position].minValues = {lo.x, lo.y, lo.z};
  model.accessors[position].maxValues = {hi.x, hi.y, hi.z};
  primitive.attributes["POSITION"] = position;
  primitive.attributes["NORMAL"] = AddVectorAccessor(model, v.normals, TINYGLTF_TYPE_VEC3);
  primitive.attributes["TEXCOORD_0"] = AddVectorAccessor(model, v.uvs, TINYGLTF_TYPE_VEC2);
  primitive.indices = AddIndexAccessor(model, v.indices, v.positions.size());

  tinygltf::Image image;
  image.mimeType = "image/png";
  image.bufferView = AddBufferView(model, png.data(), png.size(), /*target=*/0);
  image.width = base_color.width;
  image.height = base_color.height;
  image.component = base_color.channels;
  model.images.push_back(image);

  tinygltf::Sampler sampler;
  sampler.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
  sampler.minFilter = TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR;
  // Atlas charts end at the texture border; repeating would blend in the opposite edge.
  sampler.wrapS = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
  sampler.wrapT = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
  model.samplers.push_back(sampler);

  tinygltf::Texture texture;
  texture.sampler = 0;
  texture.source = 0;
  model.textures.push_back(texture);

  tinygltf::Material material;
  material.name = "paintbrush";
  material.pbrMetallicRoughness.baseColorTexture.index = 0;
  material.pbrMetallicRoughness.metallicFactor = 0;
  material.pbrMetallicRoughness.roughnessFactor = kRoughness;
  material.doubleSided = true;
  model.materials.push_back(material);

  tinygltf::Mesh mesh;
  mesh.primitives.push_back(primitive);
  model.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;
  return model;
}

}  // namespace

absl::StatusOr<std::string> EncodeGlb(const Mesh& mesh, const Image& base_color,
                                      const GlbOptions& options) {
  RETURN_IF_ERROR(CheckInputs(mesh, base_color, options));
  ASSIGN_OR_RETURN(const ExportVertices vertices, SplitVertices(mesh, options));
  ASSIGN_OR_RETURN(const std::vector<unsigned char> png, EncodePng(base_color));
  const tinygltf::Model model = BuildModel(vertices, png, base_color, options);
  if (model.buffers[0].data.size() > kMaxBinaryBytes)
    return absl::ResourceExhaustedError(absl::StrCat("the GLB binary chunk would be ",
                                                     model.buffers[0].data.size(),
                                                     " bytes, over the 4 GiB format limit"));
  std::ostringstream out(std::ios::binary);
  try {
    tinygltf::TinyGLTF gltf;
    if (!gltf.WriteGltfSceneToStream(&model, out, /*prettyPrint=*/false, /*writeBinary=*/true))
      return absl::InternalError("tinygltf failed to serialize the GLB");
  } catch (const std::exception& e) {  // e.g. the JSON writer rejecting invalid UTF-8
    return absl::InvalidArgumentError(absl::StrCat("serializing the GLB: ", e.what()));
  }
  if (!out) return absl::InternalError("writing the GLB to memory failed");
  return out.str();
}

absl::Status WriteGlb(const std::string& path, const Mesh& mesh, const Image& base_color,
                      const GlbOptions& options) {
  absl::StatusOr<std::string> bytes = EncodeGlb(mesh, base_color, options);
  if (!bytes.ok()) {
    const std::string what = mesh.source.empty() ? "" : absl::StrCat(" from ", mesh.source);
    return absl::Status(bytes.status().code(),
                        absl::StrCat("exporting ", path, what, ": ", bytes.status().message()));
  }
  return WriteFileAtomic(path, *bytes);
}

}  // namespace pb
