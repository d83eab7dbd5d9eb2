#include "renderer/internal/gltf_document.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstring>
#include <iterator>
#include <limits>
#include <set>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "renderer/internal/mesh_loaders.h"

namespace pb {
namespace {

using Json = nlohmann::json;

constexpr char kDraco[] = "KHR_draco_mesh_compression";
constexpr char kMeshopt[] = "EXT_meshopt_compression";
constexpr char kTextureTransform[] = "KHR_texture_transform";
const std::set<std::string>& SupportedExtensions() {
  static const std::set<std::string> kSupported = {kDraco, kMeshopt, "KHR_mesh_quantization",
                                                   kTextureTransform};
  return kSupported;
}

// Placeholder data for an EXT_meshopt_compression fallback buffer: 3 bytes.
constexpr char kPlaceholderUri[] = "data:application/octet-stream;base64,AAAA";
constexpr int kPlaceholderBytes = 3;

constexpr uint32_t kGlbMagic = 0x46546C67;  // "glTF"
constexpr uint32_t kChunkJson = 0x4E4F534A;
constexpr uint32_t kChunkBin = 0x004E4942;

absl::Status Bad(absl::string_view field, absl::string_view message) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", message));
}

std::string Quote(absl::string_view s) { return absl::StrCat("\"", absl::CHexEscape(s), "\""); }

uint32_t U32(absl::string_view bytes, size_t at) {
  uint32_t v;
  std::memcpy(&v, bytes.data() + at, 4);
  return v;  // GLB is little-endian, as is every machine this runs on
}

void AppendU32(std::string* out, uint32_t v) {
  char b[4];
  std::memcpy(b, &v, 4);
  out->append(b, 4);
}

struct GlbParts {
  absl::string_view json;
  absl::string_view bin_chunk;  // the whole chunk, header included; empty when absent
  uint64_t bin_length = 0;
};

absl::StatusOr<GlbParts> SplitGlb(absl::string_view bytes) {
  if (bytes.size() < 20)
    return Bad("GLB header", absl::StrCat("the file is ", bytes.size(),
                                          " bytes, too short for a header and a JSON chunk"));
  if (U32(bytes, 0) != kGlbMagic) return Bad("GLB header", "no \"glTF\" magic");
  if (U32(bytes, 4) != 2)
    return Bad("GLB header", absl::StrCat("version ", U32(bytes, 4), " is not supported (only 2)"));
  const uint64_t length = U32(bytes, 8);
  if (length > bytes.size())
    return Bad("GLB header", absl::StrCat("length is ", length, " bytes, but the file has ",
                                          bytes.size(), " (truncated?)"));
  if (length < 20) return Bad("GLB header", absl::StrCat("length ", length, " is too short"));
  const uint64_t json_length = U32(bytes, 12);
  if (U32(bytes, 16) != kChunkJson) return Bad("GLB chunk 0", "is not the JSON chunk");
  if (json_length > length - 20)
    return Bad("GLB chunk 0", absl::StrCat("length ", json_length, " runs past the end (",
                                           length, " bytes)"));
  GlbParts parts;
  parts.json = bytes.substr(20, size_t(json_length));
  const uint64_t next = 20 + json_length;
  if (next + 8 <= length && U32(bytes, size_t(next) + 4) == kChunkBin) {
    parts.bin_length = U32(bytes, size_t(next));
    if (parts.bin_length > length - next - 8)
      return Bad("GLB chunk 1", absl::StrCat("BIN length ", parts.bin_length,
                                             " runs past the end (", length, " bytes)"));
    parts.bin_chunk = bytes.substr(size_t(next), size_t(8 + parts.bin_length));
  }
  return parts;
}

std::string BuildGlb(std::string json, absl::string_view bin_chunk) {
  while (json.size() % 4 != 0) json.push_back(' ');
  std::string out;
  AppendU32(&out, kGlbMagic);
  AppendU32(&out, 2);
  AppendU32(&out, uint32_t(12 + 8 + json.size() + bin_chunk.size()));
  AppendU32(&out, uint32_t(json.size()));
  AppendU32(&out, kChunkJson);
  out += json;
  out.append(bin_chunk.data(), bin_chunk.size());
  return out;
}

// --- typed access with the field named on failure

const Json* Member(const Json& object, const char* key) {
  if (!object.is_object()) return nullptr;
  const auto it = object.find(key);
  return it == object.end() ? nullptr : &*it;
}

const Json* Extension(const Json& object, const char* name) {
  const Json* extensions = Member(object, "extensions");
  return extensions == nullptr ? nullptr : Member(*extensions, name);
}

absl::StatusOr<uint64_t> Unsigned(const Json& v, const std::string& field) {
  if (!v.is_number_integer() || (!v.is_number_unsigned() && v.get<int64_t>() < 0))
    return Bad(field, "must be a non-negative integer");
  return v.get<uint64_t>();
}

absl::StatusOr<int> Index(const Json& v, const std::string& field) {
  ASSIGN_OR_RETURN(const uint64_t u, Unsigned(v, field));
  if (u > uint64_t(INT_MAX)) return Bad(field, absl::StrCat(u, " is out of range"));
  return int(u);
}

absl::StatusOr<double> Finite(const Json& v, const std::string& field) {
  if (!v.is_number() || !std::isfinite(v.get<double>())) return Bad(field, "must be a finite number");
  return v.get<double>();
}

absl::Status FinitePair(const Json& v, const std::string& field, double out[2]) {
  if (!v.is_array() || v.size() != 2) return Bad(field, "must be 2 finite numbers");
  for (int i = 0; i < 2; ++i) {
    ASSIGN_OR_RETURN(out[i], Finite(v[i], absl::StrCat(field, "[", i, "]")));
  }
  return absl::OkStatus();
}

// Calls fn(i, item, "parent.key[i]") for each item of the array object[key], if any.
template <typename Fn>
absl::Status ForEach(const Json& object, const char* key, Fn fn, const std::string& parent = "") {
  const Json* items = Member(object, key);
  const std::string field = parent.empty() ? key : absl::StrCat(parent, ".", key);
  if (items == nullptr) return absl::OkStatus();
  if (!items->is_array()) return Bad(field, "must be an array");
  for (size_t i = 0; i < items->size(); ++i)
    RETURN_IF_ERROR(fn(int(i), (*items)[i], absl::StrCat(field, "[", i, "]")));
  return absl::OkStatus();
}

// --- the parts read

absl::Status ReadExtensionLists(const Json& root, GltfDocument* doc) {
  const auto supported_list = [] { return absl::StrJoin(SupportedExtensions(), ", "); };
  std::set<std::string> required;
  RETURN_IF_ERROR(ForEach(root, "extensionsRequired", [&](int, const Json& name, const std::string& field) {
    if (!name.is_string()) return Bad(field, "must be a string");
    const std::string ext = name.get<std::string>();
    if (SupportedExtensions().count(ext) == 0)
      return Bad("extensionsRequired", absl::StrCat(Quote(ext), " is not supported (supported: ",
                                                    supported_list(), ")"));
    required.insert(ext);
    return absl::OkStatus();
  }));
  return ForEach(root, "extensionsUsed", [&](int, const Json& name, const std::string& field) {
    if (!name.is_string()) return Bad(field, "must be a string");
    const std::string ext = name.get<std::string>();
    if (SupportedExtensions().count(ext) == 0)
      doc->warnings.push_back(absl::StrCat("extensionsUsed: ", Quote(ext),
                                           " is not supported; ignored (supported: ",
                                           supported_list(), ")"));
    return absl::OkStatus();
  });
}

// The data: URIs tinygltf decodes (its IsDataURI); it takes any other URI for a file name.
bool IsDecodedDataUri(absl::string_view uri) {
  static constexpr const char* kPrefixes[] = {
      "data:application/octet-stream;base64,", "data:application/gltf-buffer;base64,",
      "data:image/png;base64,", "data:image/jpeg;base64,", "data:image/bmp;base64,",
      "data:image/gif;base64,", "data:text/plain;base64,"};
  return std::any_of(std::begin(kPrefixes), std::end(kPrefixes),
                     [&](const char* prefix) { return absl::StartsWith(uri, prefix); });
}

// A data: URI is read in memory, and refused here when tinygltf cannot decode it; any other
// URI is listed for the file-system callbacks.
absl::Status ListUri(GltfUri uri, GltfDocument* doc) {
  if (uri.uri.empty()) return Bad(uri.field, "is empty");
  if (IsDecodedDataUri(uri.uri)) return absl::OkStatus();
  if (absl::StartsWithIgnoreCase(uri.uri, "data:"))
    return Bad(uri.field, absl::StrCat(ShortenDataUri(uri.uri),
                                       " is a data: URI of a kind that is not read (it must be "
                                       "base64, with a media type such as "
                                       "application/octet-stream or image/png)"));
  doc->uris.push_back(std::move(uri));
  return absl::OkStatus();
}

// Bytes a base64 data: URI decodes to, or -1 where that is not plain to see.
int64_t DataUriBytes(absl::string_view uri) {
  const size_t comma = uri.find(',');
  if (!absl::StartsWith(uri, "data:") || comma == absl::string_view::npos ||
      !absl::EndsWith(uri.substr(0, comma), ";base64"))
    return -1;
  const absl::string_view payload = uri.substr(comma + 1);
  if (payload.size() % 4 != 0) return -1;
  const size_t padding = absl::EndsWith(payload, "==") ? 2 : absl::EndsWith(payload, "=") ? 1 : 0;
  return int64_t(payload.size() / 4 * 3 - std::min(padding, payload.size()));
}

absl::Status ReadBuffers(Json& root, const GlbParts& glb, GltfDocument* doc, bool* rewrite) {
  Json* buffers = root.is_object() && root.contains("buffers") ? &root["buffers"] : nullptr;
  return ForEach(root, "buffers", [&](int i, const Json& buffer, const std::string& field) {
    if (!buffer.is_object()) return Bad(field, "must be an object");
    const Json* length_json = Member(buffer, "byteLength");
    if (length_json == nullptr) return Bad(field + ".byteLength", "is missing");
    ASSIGN_OR_RETURN(const uint64_t length, Unsigned(*length_json, field + ".byteLength"));
    const Json* uri = Member(buffer, "uri");
    if (uri != nullptr) {
      if (!uri->is_string()) return Bad(field + ".uri", "must be a string");
      const std::string& text = uri->get_ref<const std::string&>();
      const int64_t data_bytes = DataUriBytes(text);
      if (data_bytes >= 0 && uint64_t(data_bytes) != length)
        return Bad(field + ".uri", absl::StrCat("the data: URI holds ", data_bytes, " bytes, but ",
                                                field, ".byteLength is ", length));
      return ListUri({field + ".uri", text, /*image=*/false, int64_t(length)}, doc);
    }
    const bool bin = doc->binary && i == 0 && !glb.bin_chunk.empty();
    const Json* meshopt = Extension(buffer, kMeshopt);
    const Json* fallback = meshopt == nullptr ? nullptr : Member(*meshopt, "fallback");
    if (!bin && fallback != nullptr && fallback->is_boolean() && fallback->get<bool>()) {
      Json& b = (*buffers)[size_t(i)];
      b["uri"] = kPlaceholderUri;
      b["byteLength"] = kPlaceholderBytes;
      doc->fallback_buffers.push_back(i);
      *rewrite = true;
      return absl::OkStatus();
    }
    if (!doc->binary || i > 0)
      return Bad(field, "has no uri (only a GLB's buffers[0] may leave it out, for the BIN chunk)");
    if (glb.bin_chunk.empty()) return Bad(field, "has no uri, and the GLB has no BIN chunk");
    if (length > glb.bin_length)
      return Bad(field + ".byteLength", absl::StrCat(length, " is more than the GLB's BIN chunk (",
                                                     glb.bin_length, " bytes)"));
    return absl::OkStatus();
  });
}

absl::Status ReadImages(const Json& root, GltfDocument* doc) {
  return ForEach(root, "images", [&](int, const Json& image, const std::string& field) {
    const Json* uri = Member(image, "uri");
    if (uri == nullptr) return absl::OkStatus();
    if (!uri->is_string()) return Bad(field + ".uri", "must be a string");
    return ListUri({field + ".uri", uri->get<std::string>(), /*image=*/true}, doc);
  });
}

// tinygltf refuses an index accessor without a bufferView with a message that names neither
// the primitive nor why; only Draco primitives may have one.
absl::Status CheckIndexView(const Json& root, const Json& prim, const std::string& field) {
  const Json* indices = Member(prim, "indices");
  const Json* accessors = Member(root, "accessors");
  if (indices == nullptr || !indices->is_number_unsigned() || accessors == nullptr ||
      !accessors->is_array() || indices->get<uint64_t>() >= accessors->size())
    return absl::OkStatus();  // the reader names what is wrong with these
  const uint64_t index = indices->get<uint64_t>();
  if (Member((*accessors)[size_t(index)], "bufferView") == nullptr)
    return Bad(field + ".indices", absl::StrCat("accessors[", index, "] has no bufferView (only a ",
                                                kDraco, " primitive's may leave it out)"));
  return absl::OkStatus();
}

absl::Status ReadDraco(Json& root, GltfDocument* doc, bool* rewrite) {
  return ForEach(root, "meshes", [&](int m, const Json& mesh, const std::string& mesh_field) {
    return ForEach(mesh, "primitives", [&](int p, const Json& prim, const std::string& field) {
      const Json* ext = Extension(prim, kDraco);
      if (ext == nullptr) return CheckIndexView(root, prim, field);
      const std::string ext_field = absl::StrCat(field, ".extensions.", kDraco);
      if (!ext->is_object()) return Bad(ext_field, "must be an object");
      DracoPrimitive draco;
      const Json* view = Member(*ext, "bufferView");
      if (view == nullptr) return Bad(ext_field + ".bufferView", "is missing");
      ASSIGN_OR_RETURN(draco.buffer_view, Index(*view, ext_field + ".bufferView"));
      const Json* attributes = Member(*ext, "attributes");
      if (attributes == nullptr || !attributes->is_object())
        return Bad(ext_field + ".attributes", "must be an object");
      for (const auto& [name, id] : attributes->items()) {
        ASSIGN_OR_RETURN(draco.attributes[name], Index(id, ext_field + ".attributes." + name));
      }
      if (const Json* indices = Member(prim, "indices"); indices != nullptr) {
        ASSIGN_OR_RETURN(draco.indices, Index(*indices, field + ".indices"));
        root["meshes"][size_t(m)]["primitives"][size_t(p)].erase("indices");
        *rewrite = true;
      }
      doc->draco[{m, p}] = std::move(draco);
      return absl::OkStatus();
    }, mesh_field);
  });
}

absl::StatusOr<MeshoptMode> ParseMode(const Json* v, const std::string& field) {
  if (v == nullptr) return Bad(field, "is missing");
  const std::string s = v->is_string() ? v->get<std::string>() : "";
  if (s == "ATTRIBUTES") return MeshoptMode::kAttributes;
  if (s == "TRIANGLES") return MeshoptMode::kTriangles;
  if (s == "INDICES") return MeshoptMode::kIndices;
  return Bad(field, "must be \"ATTRIBUTES\", \"TRIANGLES\" or \"INDICES\"");
}

absl::StatusOr<MeshoptFilter> ParseFilter(const Json* v, const std::string& field) {
  if (v == nullptr) return MeshoptFilter::kNone;
  const std::string s = v->is_string() ? v->get<std::string>() : "";
  if (s == "NONE") return MeshoptFilter::kNone;
  if (s == "OCTAHEDRAL") return MeshoptFilter::kOctahedral;
  if (s == "QUATERNION") return MeshoptFilter::kQuaternion;
  if (s == "EXPONENTIAL") return MeshoptFilter::kExponential;
  return Bad(field, "must be \"NONE\", \"OCTAHEDRAL\", \"QUATERNION\" or \"EXPONENTIAL\"");
}

absl::Status ReadMeshopt(const Json& root, GltfDocument* doc) {
  return ForEach(root, "bufferViews", [&](int i, const Json& view, const std::string& field) {
    const Json* ext = Extension(view, kMeshopt);
    if (ext == nullptr) return absl::OkStatus();
    const std::string f = absl::StrCat(field, ".extensions.", kMeshopt);
    if (!ext->is_object()) return Bad(f, "must be an object");
    const auto required = [&](const char* key) -> absl::StatusOr<uint64_t> {
      const Json* v = Member(*ext, key);
      if (v == nullptr) return Bad(f + "." + key, "is missing");
      return Unsigned(*v, f + "." + key);
    };
    MeshoptBufferView m;
    ASSIGN_OR_RETURN(const uint64_t buffer, required("buffer"));
    if (buffer > uint64_t(INT_MAX)) return Bad(f + ".buffer", "is out of range");
    m.buffer = int(buffer);
    if (const Json* offset = Member(*ext, "byteOffset"); offset != nullptr) {
      ASSIGN_OR_RETURN(m.byte_offset, Unsigned(*offset, f + ".byteOffset"));
    }
    ASSIGN_OR_RETURN(m.byte_length, required("byteLength"));
    ASSIGN_OR_RETURN(m.stream.byte_stride, required("byteStride"));
    ASSIGN_OR_RETURN(m.stream.count, required("count"));
    ASSIGN_OR_RETURN(m.stream.mode, ParseMode(Member(*ext, "mode"), f + ".mode"));
    ASSIGN_OR_RETURN(m.stream.filter, ParseFilter(Member(*ext, "filter"), f + ".filter"));
    doc->meshopt[i] = m;
    return absl::OkStatus();
  });
}

absl::Status ReadTextureTransforms(const Json& root, GltfDocument* doc) {
  return ForEach(root, "materials", [&](int i, const Json& material, const std::string& field) {
    const Json* pbr = Member(material, "pbrMetallicRoughness");
    const Json* info = pbr == nullptr ? nullptr : Member(*pbr, "baseColorTexture");
    const Json* ext = info == nullptr ? nullptr : Extension(*info, kTextureTransform);
    if (ext == nullptr) return absl::OkStatus();
    const std::string f = absl::StrCat(field, ".pbrMetallicRoughness.baseColorTexture.extensions.",
                                       kTextureTransform);
    if (!ext->is_object()) return Bad(f, "must be an object");
    TextureTransform t;
    if (const Json* v = Member(*ext, "offset")) RETURN_IF_ERROR(FinitePair(*v, f + ".offset", t.offset));
    if (const Json* v = Member(*ext, "scale")) RETURN_IF_ERROR(FinitePair(*v, f + ".scale", t.scale));
    if (const Json* v = Member(*ext, "rotation")) {
      ASSIGN_OR_RETURN(t.rotation, Finite(*v, f + ".rotation"));
    }
    if (const Json* v = Member(*ext, "texCoord")) {
      ASSIGN_OR_RETURN(t.tex_coord, Index(*v, f + ".texCoord"));
    }
    doc->base_color_transforms[i] = t;
    return absl::OkStatus();
  });
}

}  // namespace

Vec2 TextureTransform::Apply(Vec2 uv) const {
  // The order and rotation sense of the extension's implementations (Khronos sample viewer,
  // three.js, Babylon, Cesium): u' = u cos r + v sin r, v' = v cos r - u sin r.
  const double u = uv.x * scale[0], v = uv.y * scale[1];
  const double c = std::cos(rotation), s = std::sin(rotation);
  // Beyond float's range is infinity (which the loader refuses), not an undefined cast.
  const auto to_float = [](double x) {
    return std::fabs(x) <= std::numeric_limits<float>::max()
               ? float(x)
               : std::numeric_limits<float>::infinity();
  };
  return {to_float(c * u + s * v + offset[0]), to_float(c * v - s * u + offset[1])};
}

absl::StatusOr<GltfDocument> ReadGltfDocument(absl::string_view bytes) {
  GltfDocument doc;
  doc.binary = bytes.size() >= 4 && bytes.substr(0, 4) == "glTF";
  GlbParts glb;
  if (doc.binary) {
    ASSIGN_OR_RETURN(glb, SplitGlb(bytes));
  } else {
    glb.json = bytes;
  }
  Json root;
  try {
    root = Json::parse(glb.json.begin(), glb.json.end());
  } catch (const Json::exception& e) {
    std::string message = e.what();
    if (message.size() > 300) message = message.substr(0, 300) + "...";
    return Bad("JSON", message);
  }
  if (!root.is_object()) return Bad("JSON", "the document is not an object");
  RETURN_IF_ERROR(ReadExtensionLists(root, &doc));
  bool rewrite = false;
  RETURN_IF_ERROR(ReadBuffers(root, glb, &doc, &rewrite));
  RETURN_IF_ERROR(ReadImages(root, &doc));
  RETURN_IF_ERROR(ReadDraco(root, &doc, &rewrite));
  RETURN_IF_ERROR(ReadMeshopt(root, &doc));
  RETURN_IF_ERROR(ReadTextureTransforms(root, &doc));
  if (rewrite) {
    std::string json = root.dump(-1, ' ', false, Json::error_handler_t::replace);
    doc.rewritten = doc.binary ? BuildGlb(std::move(json), glb.bin_chunk) : std::move(json);
  }
  return doc;
}

}  // namespace pb
