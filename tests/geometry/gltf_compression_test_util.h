/** @file gltf_compression_test_util.h
 *  @brief Compressed and quantized glTF files for the loader tests, made with the libraries'
 *  own encoders (draco::Encoder, meshopt_encode*) from a mesh that is also written plainly. */
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "renderer/mesh.h"
#include "tests/geometry/mesh_test_util.h"

namespace pb::mesh_test {

/// A mesh as glTF vertex streams: one position, normal and UV (glTF's convention, v down)
/// per vertex, and a triangle list.
struct VertexStreams {
  std::vector<Vec3> positions, normals;
  std::vector<Vec2> uvs;
  std::vector<uint32_t> indices;
};

/// builtin:creature with its computed normals and planar UVs in [0, 1].
VertexStreams CreatureStreams();

/// The streams uncompressed (float attributes, uint32 indices) as mesh 0 under node 0.
GltfWriter PlainGltf(const VertexStreams& s);

/// KHR_draco_mesh_compression (required), attributes quantized to the given bits.
GltfWriter DracoGltf(const VertexStreams& s, int position_bits, int normal_bits, int uv_bits);

struct MeshoptOptions {
  bool index_sequence = false;      // INDICES mode instead of TRIANGLES
  bool octahedral_normals = false;  // OCTAHEDRAL filter: normals as normalized BYTE
  bool exponential_uvs = false;     // EXPONENTIAL filter on the UVs
};
/// EXT_meshopt_compression (required), with a fallback buffer that has no data.
GltfWriter MeshoptGltf(const VertexStreams& s, const MeshoptOptions& options);

/// KHR_mesh_quantization: positions as SHORT (normalized, or not with the node's scale and
/// translation undoing the quantization), normals as normalized BYTE, UVs as normalized
/// UNSIGNED_SHORT.
GltfWriter QuantizedGltf(const VertexStreams& s, bool normalized_positions);

/// Expects `b` to hold the triangles of `a`: each face of `b` matches one face of `a` (by
/// centroid) with its corners (winding kept), UVs and normals within the tolerances.
void ExpectSameSurface(const Mesh& a, const Mesh& b, float position_tol, float uv_tol,
                       float normal_tol);

/// Runs the Khronos validator (tools/validate_gltf.mjs) on `path`; returns its JSON report
/// and sets `errors` to its error count (-1 when it could not run, with a test failure).
std::string ValidateGltf(const std::string& path, int* errors);

}  // namespace pb::mesh_test
