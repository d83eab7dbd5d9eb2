/** @file mesh.h
 *  @brief The triangle mesh every renderer stage works on, and how to load one. */
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "common/vec.h"

namespace pb {

using Tri = std::array<int, 3>;

/// Indexed triangle mesh. Positions, UVs and normals have their own index lists, as in OBJ,
/// so UV seams need no duplicated positions. UVs use the OBJ convention: v = 0 at the bottom
/// row of the texture image.
struct Mesh {
  std::vector<Vec3> positions;
  std::vector<Tri> faces;  // indices into positions

  std::vector<Vec2> uvs;        // may be empty
  std::vector<Tri> face_uvs;    // empty, or one per face (indices into uvs)
  std::vector<Vec3> normals;    // per-vertex normals (may be empty until ComputeNormals)
  std::vector<Tri> face_normals;

  /// Part label per face (builtin:creature parts, OBJ groups); empty when unlabelled.
  std::vector<int> face_labels;
  std::vector<std::string> label_names;

  /// The mesh's own base colour texture (map_Kd / baseColorTexture), RGB or RGBA.
  std::optional<Image> base_color;
  Vec3 base_color_factor{1, 1, 1};

  std::string source;          // path or builtin spec it was loaded from
  int degenerate_skipped = 0;  // zero-area / repeated-index faces dropped at load
  std::vector<std::string> warnings;

  bool has_uvs() const { return !face_uvs.empty(); }
  int num_faces() const { return int(faces.size()); }
};

struct LoadOptions {
  /// Meshes above these limits are refused (a clear error, not an OOM).
  int64_t max_faces = 2'000'000;
  int64_t max_file_bytes = int64_t(512) << 20;
  bool load_textures = true;
  /// For meshes sent by a client: nothing but the mesh file itself is read. A glTF must be a
  /// GLB or embed its buffers and images as data: URIs (any other URI is refused, before
  /// anything is opened); an OBJ's mtllib is ignored. Without it a glTF's external files are
  /// read only from inside its own folder.
  bool self_contained = false;
};

/// Loads "path.obj", "path.gltf", "path.glb" or "builtin:NAME[?key=value&...]".
/// Errors name the file and the line (OBJ) or the field (glTF) that is wrong; data: URIs in
/// messages are shortened to their media type and size.
/// glTF extensions read: KHR_draco_mesh_compression, EXT_meshopt_compression,
/// KHR_mesh_quantization and KHR_texture_transform (baked into the UVs); a file that requires
/// any other is refused.
absl::StatusOr<Mesh> LoadMesh(const std::string& spec, const LoadOptions& options = {});

/// Fills `normals`/`face_normals` with area-weighted smooth vertex normals.
void ComputeNormals(Mesh& mesh);

/// Geometric (unnormalised-then-normalised) normal of face f.
Vec3 FaceNormal(const Mesh& mesh, int f);
float FaceArea(const Mesh& mesh, int f);

/// Checks indices, finiteness and face count; every loader runs it before returning.
absl::Status ValidateMesh(const Mesh& mesh);

struct NormalizeOptions {
  bool enabled = true;
  float scale = 0.6f;  // farthest vertex from the mean ends at this radius
  Vec3 offset{0, 0.25f, 0};
};

/// The similarity transform applied by NormalizeMesh: p' = p * scale + translate.
struct Similarity {
  float scale = 1;
  Vec3 translate{0, 0, 0};
  Vec3 Apply(Vec3 p) const { return p * scale + translate; }
  Vec3 Invert(Vec3 p) const { return (p - translate) / scale; }
};

/// As the authors: vertex mean to the origin, farthest vertex at 1, times `scale`, plus `offset`.
Similarity NormalizeMesh(Mesh& mesh, const NormalizeOptions& options = {});

}  // namespace pb
