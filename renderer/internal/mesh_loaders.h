/** @file mesh_loaders.h
 *  @brief Format-specific loaders behind LoadMesh, and helpers they share (internal header).
 *
 *  Error codes used by every loader: NotFound for a missing file, ResourceExhausted for input
 *  over a LoadOptions limit, InvalidArgument for everything malformed (a directory given as a
 *  mesh, a glTF URI refused by LoadOptions::self_contained or leading out of the mesh's
 *  folder), PermissionDenied / DataLoss when an existing file cannot be read. */
#pragma once

#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "common/image.h"
#include "common/status.h"
#include "renderer/mesh.h"

namespace pb {

/// Wavefront OBJ with its MTL (Kd, map_Kd), groups/objects as face labels.
absl::StatusOr<Mesh> LoadObj(const std::string& path, const LoadOptions& options);

/// glTF 2.0 (.gltf, or binary .glb): every triangle primitive of the default scene, baked
/// through its node transforms, positions welded.
absl::StatusOr<Mesh> LoadGltf(const std::string& path, const LoadOptions& options);

/// Builds "builtin:sphere", "builtin:cube" or "builtin:creature" (with "?key=value&..." params).
absl::StatusOr<Mesh> MakeBuiltinMesh(const std::string& spec, const LoadOptions& options);

/// Names accepted after "builtin:".
std::vector<std::string> BuiltinMeshNames();

/// Part names of builtin:creature, in label order.
const std::vector<std::string>& CreaturePartNames();

/// Reads a whole regular file, refusing it (before reading) when larger than `max_bytes`.
/// A directory or other non-regular file is named as such, not "not found".
absl::StatusOr<std::string> ReadMeshFile(const std::string& path, int64_t max_bytes);

/// "data:application/octet-stream;base64,... (12345 bytes)": a data: URI for a message.
std::string ShortenDataUri(absl::string_view uri);

/// `text` with every data: URI in it shortened (messages quote tinygltf's and the JSON
/// parser's, which may repeat a whole embedded buffer).
std::string ShortenDataUris(absl::string_view text);

/// Drops degenerate faces (a repeated position index or numerically zero area) with their
/// face_uvs / face_normals / face_labels entries; adds the number to mesh.degenerate_skipped.
void RemoveDegenerateFaces(Mesh& mesh);

/// Moves per-face UV and normal index lists (-1 marks a face without the attribute) into the
/// mesh. UVs are all-or-nothing: faces without one share an extra (0,0) UV and a warning
/// says how many. Partial normals are dropped (with a warning) so LoadMesh recomputes them all.
void AdoptFaceAttributes(Mesh& mesh, std::vector<Tri> uv_faces, std::vector<Tri> normal_faces,
                         const std::string& source, const std::string& uv_name);

/// Expands grey / grey+alpha images to RGB / RGBA so `Mesh::base_color` is always RGB(A).
Image ToRgbOrRgba(Image image);

}  // namespace pb
