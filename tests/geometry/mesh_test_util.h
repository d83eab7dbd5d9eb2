/** @file mesh_test_util.h
 *  @brief Fixtures for the mesh tests: a scratch folder, a small glTF writer, mesh invariants. */
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "renderer/mesh.h"
#include "tests/support/scratch_dir.h"

namespace pb::mesh_test {

using test_support::ScratchDir;

/// Builds glTF documents piece by piece. Data goes into one binary buffer; the JSON of every
/// accessor / bufferView / mesh / node is kept as text that tests may edit to break it.
class GltfWriter {
 public:
  int AddVec3(const std::vector<Vec3>& values);
  int AddVec2(const std::vector<Vec2>& values);
  int AddIndices(const std::vector<uint32_t>& indices);
  /// Adds raw bytes as a bufferView (e.g. an encoded PNG); returns the bufferView index.
  int AddBytes(const std::string& bytes);
  /// Appends bytes to buffer 0 (4-byte aligned) without a view; returns their offset.
  size_t Append(const std::string& bytes);
  /// Adds `bytes` as a view (with `byte_stride` when > 0) and an accessor over it; `extra` is
  /// more accessor JSON (",\"normalized\":true", min/max). Returns the accessor index.
  int AddAccessor(const std::string& bytes, int component_type, const std::string& type,
                  size_t count, int byte_stride = 0, const std::string& extra = "");

  std::vector<std::string> accessors, buffer_views, meshes, nodes, scenes, materials, textures,
      images;
  /// Buffers after buffer 0 (JSON objects), and the extension lists.
  std::vector<std::string> extra_buffers, extensions_used, extensions_required;
  int scene = 0;  // < 0 leaves "scene" out

  /// .gltf text with the buffer embedded as a base64 data URI.
  std::string Json() const;
  /// .gltf text whose buffer 0 is the file `uri` (write bin() there).
  std::string JsonWithBufferUri(const std::string& uri) const;
  /// .glb bytes: the same document with the buffer in the BIN chunk.
  std::string Glb() const;
  /// Buffer 0's bytes.
  const std::string& bin() const { return bin_; }

 private:
  int AddView(const std::string& bytes);
  std::string Document(const std::string& buffer_json) const;
  std::string bin_;
};

/// The raw bytes of `values` (floats, ints, ... in memory order).
template <typename T>
std::string BytesOf(const std::vector<T>& values) {
  return std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
}

/// A closed tetrahedron with outward (counter-clockwise) faces: accessor 0 the positions,
/// accessor 1 the indices, a 96-byte buffer.
GltfWriter TetrahedronGltf();

/// Edge statistics of a triangle mesh, undirected edges keyed by position indices.
struct EdgeReport {
  int edges = 0;
  int not_two_faces = 0;   // edges used by other than exactly two faces
  int mixed_labels = 0;    // edges whose two faces carry different labels
  int same_direction = 0;  // edges both faces traverse the same way (inconsistent winding)
};
EdgeReport AnalyzeEdges(const Mesh& mesh);

/// Signed volume enclosed by the faces (positive when they wind outwards).
double SignedVolume(const Mesh& mesh, int label = -1);

/// Axis-aligned bounds of the positions used by faces of `label` (all faces when -1).
void LabelBounds(const Mesh& mesh, int label, Vec3* lo, Vec3* hi);

}  // namespace pb::mesh_test
