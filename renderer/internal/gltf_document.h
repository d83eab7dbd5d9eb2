/** @file gltf_document.h
 *  @brief A glTF's JSON as read before tinygltf parses it (internal to the glTF loader): the
 *  GLB container, the URIs, the extensions the loader reads, and the rewrite that lets
 *  tinygltf parse compressed files at all.
 *
 *  tinygltf 2.7 (Debian's, built without Draco) refuses a primitive whose index accessor has
 *  no bufferView, as KHR_draco_mesh_compression writes them, and needs data for every buffer,
 *  which an EXT_meshopt_compression fallback buffer does not have. The rewrite drops those
 *  index accessors from their primitives and gives fallback buffers three placeholder bytes;
 *  the loader decodes both extensions itself. */
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/string_view.h"
#include "common/status.h"
#include "common/vec.h"
#include "renderer/internal/gltf_compression.h"

namespace pb {

/// A buffers[i].uri or images[i].uri of the document, as written.
struct GltfUri {
  std::string field;  // "buffers[0].uri"
  std::string uri;
  bool image = false;        // an unreadable image costs the texture, a buffer the load
  int64_t byte_length = -1;  // buffers: the declared byteLength
};

/// KHR_texture_transform of a textureInfo.
struct TextureTransform {
  double offset[2] = {0, 0};
  double rotation = 0;
  double scale[2] = {1, 1};
  int tex_coord = -1;  // overrides the textureInfo's texCoord when >= 0

  /// Maps a glTF UV (v down): scale, then rotate, then offset.
  Vec2 Apply(Vec2 uv) const;
};

struct DracoPrimitive {
  int buffer_view = -1;
  std::map<std::string, int> attributes;  // glTF attribute name -> Draco unique id
  int indices = -1;                       // the index accessor hidden from tinygltf
};

struct MeshoptBufferView {
  int buffer = -1;  // holds the compressed bytes
  uint64_t byte_offset = 0, byte_length = 0;
  MeshoptStream stream;
};

struct GltfDocument {
  bool binary = false;
  /// What tinygltf parses when the file itself will not do (see above); empty otherwise.
  std::string rewritten;
  std::vector<GltfUri> uris;
  std::map<std::pair<int, int>, DracoPrimitive> draco;  // by (mesh, primitive)
  std::map<int, MeshoptBufferView> meshopt;             // by bufferView
  std::vector<int> fallback_buffers;                    // meshopt fallbacks without data
  std::map<int, TextureTransform> base_color_transforms;  // by material
  std::vector<std::string> warnings;                      // extensions used but not read
};

/// Reads the container and JSON of a .gltf or .glb. Errors (InvalidArgument) name the field,
/// without the file: "extensionsRequired: ...". An extension in extensionsRequired that the
/// loader does not read is an error; one only in extensionsUsed a warning.
absl::StatusOr<GltfDocument> ReadGltfDocument(absl::string_view bytes);

}  // namespace pb
