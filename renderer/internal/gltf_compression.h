/** @file gltf_compression.h
 *  @brief Decoders for compressed glTF geometry: KHR_draco_mesh_compression primitives and
 *  EXT_meshopt_compression buffer views (internal to the glTF loader).
 *
 *  Both take untrusted bytes and return a clear error instead of handing the libraries input
 *  they assert on; messages name the property at fault, without a file prefix. */
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/status.h"

namespace pb {

enum class MeshoptMode { kAttributes, kTriangles, kIndices };
enum class MeshoptFilter { kNone, kOctahedral, kQuaternion, kExponential };

/// One EXT_meshopt_compression stream: `count` elements of `byte_stride` bytes once decoded.
struct MeshoptStream {
  uint64_t count = 0;
  uint64_t byte_stride = 0;
  MeshoptMode mode = MeshoptMode::kAttributes;
  MeshoptFilter filter = MeshoptFilter::kNone;
};

/// Decodes `size` compressed bytes into count * byte_stride bytes, filter applied. The caller
/// bounds count * byte_stride first (it is what gets allocated).
absl::StatusOr<std::vector<unsigned char>> DecodeMeshoptStream(const MeshoptStream& stream,
                                                               const unsigned char* data,
                                                               size_t size);

/// A glTF attribute wanted from a Draco mesh: its name, the Draco unique id the extension
/// maps it to, and how many float components to read per point.
struct DracoAttributeRequest {
  std::string name;
  int unique_id = 0;
  int components = 0;
};

struct DracoGeometry {
  size_t num_points = 0;
  std::vector<uint32_t> indices;  // three point indices per triangle
  /// Per requested name: `components` floats per point, dequantized and, for normalized
  /// integer attributes, mapped to [-1, 1] / [0, 1].
  std::map<std::string, std::vector<float>> attributes;
};

/// Decodes a Draco-compressed triangle mesh.
absl::StatusOr<DracoGeometry> DecodeDracoMesh(const unsigned char* data, size_t size,
                                              const std::vector<DracoAttributeRequest>& requests);

}  // namespace pb
