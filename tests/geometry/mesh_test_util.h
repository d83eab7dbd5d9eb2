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

  std::vector<std::string> accessors, buffer_views, meshes, nodes, scenes, materials, textures,
      images;
  int scene = 0;  // < 0 leaves "scene" out

  /// .gltf text with the buffer embedded as a base64 data URI.
  std::string Json() const;
  /// .glb bytes: the same document with the buffer in the BIN chunk.
  std::string Glb() const;

 private:
  int AddView(const std::string& bytes);
  std::string Document(const std::string& buffer_json) const;
  std::string bin_;
};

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
