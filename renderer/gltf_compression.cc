// KHR_draco_mesh_compression and EXT_meshopt_compression decoding with Debian's libdraco and
// libmeshoptimizer.

#include "renderer/internal/gltf_compression.h"

#include <draco/compression/decode.h>
#include <meshoptimizer.h>

#include <exception>
#include <limits>
#include <memory>

#include "absl/strings/str_cat.h"

namespace pb {
namespace {

const char* ModeName(MeshoptMode mode) {
  switch (mode) {
    case MeshoptMode::kAttributes:
      return "ATTRIBUTES";
    case MeshoptMode::kTriangles:
      return "TRIANGLES";
    case MeshoptMode::kIndices:
      return "INDICES";
  }
  return "?";
}

// The preconditions meshoptimizer asserts on (and, in a release build, would run into).
absl::Status CheckStream(const MeshoptStream& s) {
  const uint64_t stride = s.byte_stride;
  if (s.mode == MeshoptMode::kAttributes) {
    if (stride == 0 || stride % 4 != 0 || stride > 256)
      return absl::InvalidArgumentError(absl::StrCat(
          "byteStride ", stride, " must be a multiple of 4 between 4 and 256 for ATTRIBUTES"));
  } else {
    if (stride != 2 && stride != 4)
      return absl::InvalidArgumentError(
          absl::StrCat("byteStride ", stride, " must be 2 or 4 for ", ModeName(s.mode)));
    if (s.filter != MeshoptFilter::kNone)
      return absl::InvalidArgumentError(
          absl::StrCat("filter must be NONE for ", ModeName(s.mode)));
    if (s.mode == MeshoptMode::kTriangles && s.count % 3 != 0)
      return absl::InvalidArgumentError(
          absl::StrCat("count ", s.count, " is not a multiple of 3 for TRIANGLES"));
  }
  if (s.filter == MeshoptFilter::kOctahedral && stride != 4 && stride != 8)
    return absl::InvalidArgumentError(
        absl::StrCat("byteStride ", stride, " must be 4 or 8 for the OCTAHEDRAL filter"));
  if (s.filter == MeshoptFilter::kQuaternion && stride != 8)
    return absl::InvalidArgumentError(
        absl::StrCat("byteStride ", stride, " must be 8 for the QUATERNION filter"));
  if (stride != 0 && s.count > std::numeric_limits<size_t>::max() / stride)
    return absl::ResourceExhaustedError(absl::StrCat("count ", s.count, " is too large"));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<unsigned char>> DecodeMeshoptStream(const MeshoptStream& stream,
                                                               const unsigned char* data,
                                                               size_t size) {
  RETURN_IF_ERROR(CheckStream(stream));
  const size_t count = size_t(stream.count), stride = size_t(stream.byte_stride);
  std::vector<unsigned char> out(count * stride);
  if (count == 0) return out;
  int rc = 0;
  switch (stream.mode) {
    case MeshoptMode::kAttributes:
      rc = meshopt_decodeVertexBuffer(out.data(), count, stride, data, size);
      break;
    case MeshoptMode::kTriangles:
      rc = meshopt_decodeIndexBuffer(out.data(), count, stride, data, size);
      break;
    case MeshoptMode::kIndices:
      rc = meshopt_decodeIndexSequence(out.data(), count, stride, data, size);
      break;
  }
  if (rc != 0)
    return absl::InvalidArgumentError(absl::StrCat("the ", ModeName(stream.mode), " stream (",
                                                   size, " bytes) does not decode (meshopt error ",
                                                   rc, ")"));
  switch (stream.filter) {
    case MeshoptFilter::kNone:
      break;
    case MeshoptFilter::kOctahedral:
      meshopt_decodeFilterOct(out.data(), count, stride);
      break;
    case MeshoptFilter::kQuaternion:
      meshopt_decodeFilterQuat(out.data(), count, stride);
      break;
    case MeshoptFilter::kExponential:
      meshopt_decodeFilterExp(out.data(), count, stride);
      break;
  }
  return out;
}

absl::StatusOr<DracoGeometry> DecodeDracoMesh(const unsigned char* data, size_t size,
                                              const std::vector<DracoAttributeRequest>& requests) {
  draco::DecoderBuffer buffer;
  buffer.Init(reinterpret_cast<const char*>(data), size);
  const auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok())
    return absl::InvalidArgumentError(
        absl::StrCat("not Draco data: ", type.status().error_msg_string()));
  if (type.value() != draco::TRIANGULAR_MESH)
    return absl::InvalidArgumentError("the Draco data is a point cloud, not a triangle mesh");
  std::unique_ptr<draco::Mesh> mesh;
  try {
    draco::Decoder decoder;
    auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
    if (!decoded.ok())
      return absl::InvalidArgumentError(
          absl::StrCat("Draco decoding failed: ", decoded.status().error_msg_string()));
    mesh = std::move(decoded).value();
  } catch (const std::exception& e) {
    // Only allocation failures can get here: a bitstream claiming a huge mesh.
    return absl::ResourceExhaustedError(absl::StrCat("Draco decoding failed: ", e.what()));
  }
  DracoGeometry out;
  out.num_points = mesh->num_points();
  out.indices.reserve(size_t(mesh->num_faces()) * 3);
  for (draco::FaceIndex f(0); f < mesh->num_faces(); ++f)
    for (int k = 0; k < 3; ++k) out.indices.push_back(mesh->face(f)[k].value());
  for (const DracoAttributeRequest& request : requests) {
    const draco::PointAttribute* attribute =
        request.unique_id < 0 ? nullptr : mesh->GetAttributeByUniqueId(uint32_t(request.unique_id));
    if (attribute == nullptr)
      return absl::InvalidArgumentError(absl::StrCat("attributes.", request.name, ": Draco id ",
                                                     request.unique_id,
                                                     " is not in the compressed data"));
    if (attribute->num_components() < request.components)
      return absl::InvalidArgumentError(
          absl::StrCat("attributes.", request.name, ": the Draco attribute has ",
                       int(attribute->num_components()), " components, ", request.components,
                       " are needed"));
    std::vector<float>& values = out.attributes[request.name];
    values.resize(out.num_points * request.components);
    for (draco::PointIndex p(0); p < mesh->num_points(); ++p)
      if (!attribute->ConvertValue<float>(attribute->mapped_index(p), int8_t(request.components),
                                          &values[size_t(p.value()) * request.components]))
        return absl::InvalidArgumentError(absl::StrCat(
            "attributes.", request.name, ": Draco value for point ", p.value(), " is unreadable"));
  }
  return out;
}

}  // namespace pb
