#include "tests/geometry/gltf_compression_test_util.h"

#include <draco/compression/encode.h>
#include <draco/mesh/triangle_soup_mesh_builder.h>
#include <gtest/gtest.h>
#include <meshoptimizer.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "tests/support/run_command.h"

namespace pb::mesh_test {
namespace {

constexpr int kFloat = 5126, kUnsignedInt = 5125, kShort = 5122, kUnsignedShort = 5123,
              kByte = 5120;

std::string MinMax(const std::vector<double>& lo, const std::vector<double>& hi) {
  return absl::StrCat(",\"min\":[", absl::StrJoin(lo, ","), "],\"max\":[", absl::StrJoin(hi, ","),
                      "]");
}

std::string PositionBounds(const std::vector<Vec3>& p) {
  std::vector<double> lo(3, std::numeric_limits<double>::max()), hi(3, -lo[0]);
  for (const Vec3& v : p)
    for (int c = 0; c < 3; ++c) {
      const double x = c == 0 ? v.x : c == 1 ? v.y : v.z;
      lo[c] = std::min(lo[c], x);
      hi[c] = std::max(hi[c], x);
    }
  return MinMax(lo, hi);
}

std::vector<float> Flat(const std::vector<Vec3>& v) {
  std::vector<float> out;
  for (const Vec3& x : v) out.insert(out.end(), {x.x, x.y, x.z});
  return out;
}

std::vector<float> Flat(const std::vector<Vec2>& v) {
  std::vector<float> out;
  for (const Vec2& x : v) out.insert(out.end(), {x.x, x.y});
  return out;
}

void AddMeshAndScene(GltfWriter& w, const std::string& primitive_extra, const std::string& node) {
  w.meshes = {absl::StrCat(R"({"primitives":[{"attributes":{"POSITION":0,"NORMAL":1,)",
                           R"("TEXCOORD_0":2},"indices":3,"mode":4)", primitive_extra, "}]}")};
  w.nodes = {absl::StrCat(R"({"mesh":0)", node, "}")};
  w.scenes = {R"({"nodes":[0]})"};
}

template <typename T>
int16_t Round16(T v) {
  return int16_t(std::lround(v));
}

}  // namespace

VertexStreams CreatureStreams() {
  absl::StatusOr<Mesh> mesh = LoadMesh("builtin:creature");
  EXPECT_TRUE(mesh.ok()) << mesh.status();
  VertexStreams s;
  if (!mesh.ok()) return s;
  ComputeNormals(*mesh);  // one normal per position
  Vec3 lo, hi;
  LabelBounds(*mesh, -1, &lo, &hi);
  s.positions = mesh->positions;
  s.normals = mesh->normals;
  for (const Vec3& p : mesh->positions)
    s.uvs.push_back({(p.x - lo.x) / (hi.x - lo.x), (p.z - lo.z) / (hi.z - lo.z)});
  for (const Tri& t : mesh->faces)
    for (int i : t) s.indices.push_back(uint32_t(i));
  return s;
}

GltfWriter PlainGltf(const VertexStreams& s) {
  GltfWriter w;
  const size_t n = s.positions.size();
  w.AddAccessor(BytesOf(Flat(s.positions)), kFloat, "VEC3", n, 0, PositionBounds(s.positions));
  w.AddAccessor(BytesOf(Flat(s.normals)), kFloat, "VEC3", n);
  w.AddAccessor(BytesOf(Flat(s.uvs)), kFloat, "VEC2", n);
  w.AddAccessor(BytesOf(s.indices), kUnsignedInt, "SCALAR", s.indices.size());
  AddMeshAndScene(w, "", "");
  return w;
}

GltfWriter DracoGltf(const VertexStreams& s, int position_bits, int normal_bits, int uv_bits) {
  const size_t faces = s.indices.size() / 3;
  draco::TriangleSoupMeshBuilder builder;
  builder.Start(int(faces));
  const int pos = builder.AddAttribute(draco::GeometryAttribute::POSITION, 3, draco::DT_FLOAT32);
  const int nrm = builder.AddAttribute(draco::GeometryAttribute::NORMAL, 3, draco::DT_FLOAT32);
  const int uv = builder.AddAttribute(draco::GeometryAttribute::TEX_COORD, 2, draco::DT_FLOAT32);
  for (size_t f = 0; f < faces; ++f) {
    const uint32_t* t = &s.indices[3 * f];
    const draco::FaceIndex face{uint32_t(f)};
    builder.SetAttributeValuesForFace(pos, face, &s.positions[t[0]], &s.positions[t[1]],
                                      &s.positions[t[2]]);
    builder.SetAttributeValuesForFace(nrm, face, &s.normals[t[0]], &s.normals[t[1]],
                                      &s.normals[t[2]]);
    builder.SetAttributeValuesForFace(uv, face, &s.uvs[t[0]], &s.uvs[t[1]], &s.uvs[t[2]]);
  }
  std::unique_ptr<draco::Mesh> mesh = builder.Finalize();
  draco::Encoder encoder;
  encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, position_bits);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, normal_bits);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::TEX_COORD, uv_bits);
  draco::EncoderBuffer encoded;
  const draco::Status status = encoder.EncodeMeshToBuffer(*mesh, &encoded);
  EXPECT_TRUE(status.ok()) << status.error_msg_string();

  GltfWriter w;
  const int view = w.AddBytes(std::string(encoded.data(), encoded.size()));
  const size_t points = mesh->num_points();
  w.accessors = {
      absl::StrCat(R"({"componentType":5126,"count":)", points, R"(,"type":"VEC3")",
                   PositionBounds(s.positions), "}"),
      absl::StrCat(R"({"componentType":5126,"count":)", points, R"(,"type":"VEC3"})"),
      absl::StrCat(R"({"componentType":5126,"count":)", points, R"(,"type":"VEC2"})"),
      absl::StrCat(R"({"componentType":5125,"count":)", faces * 3, R"(,"type":"SCALAR"})")};
  AddMeshAndScene(
      w,
      absl::StrCat(R"(,"extensions":{"KHR_draco_mesh_compression":{"bufferView":)", view,
                   R"(,"attributes":{"POSITION":)", mesh->attribute(pos)->unique_id(),
                   R"(,"NORMAL":)", mesh->attribute(nrm)->unique_id(), R"(,"TEXCOORD_0":)",
                   mesh->attribute(uv)->unique_id(), "}}}"),
      "");
  w.extensions_used = w.extensions_required = {"KHR_draco_mesh_compression"};
  return w;
}

GltfWriter MeshoptGltf(const VertexStreams& s, const MeshoptOptions& options) {
  GltfWriter w;
  size_t fallback_bytes = 0;
  // Compresses one stream into buffer 0; its view lies in the data-less fallback buffer 1.
  const auto add_stream = [&](const std::string& raw, size_t count, size_t stride, bool vertex,
                              const char* mode, const char* filter) {
    std::vector<unsigned char> encoded;
    if (vertex) {
      encoded.resize(meshopt_encodeVertexBufferBound(count, stride));
      encoded.resize(meshopt_encodeVertexBuffer(encoded.data(), encoded.size(), raw.data(),
                                                count, stride));
    } else {
      const auto* indices = reinterpret_cast<const unsigned int*>(raw.data());
      const bool sequence = std::string(mode) == "INDICES";
      encoded.resize(sequence ? meshopt_encodeIndexSequenceBound(count, s.positions.size())
                              : meshopt_encodeIndexBufferBound(count, s.positions.size()));
      encoded.resize(sequence
                         ? meshopt_encodeIndexSequence(encoded.data(), encoded.size(), indices, count)
                         : meshopt_encodeIndexBuffer(encoded.data(), encoded.size(), indices, count));
    }
    EXPECT_GT(encoded.size(), 0u) << mode;
    const size_t offset = w.Append(std::string(encoded.begin(), encoded.end()));
    fallback_bytes = (fallback_bytes + 3) / 4 * 4;
    w.buffer_views.push_back(absl::StrCat(
        R"({"buffer":1,"byteOffset":)", fallback_bytes, R"(,"byteLength":)", count * stride,
        vertex ? absl::StrCat(R"(,"byteStride":)", stride) : "",
        R"(,"extensions":{"EXT_meshopt_compression":{"buffer":0,"byteOffset":)", offset,
        R"(,"byteLength":)", encoded.size(), R"(,"byteStride":)", stride, R"(,"count":)", count,
        R"(,"mode":")", mode, R"(","filter":")", filter, R"("}}})"));
    fallback_bytes += count * stride;
    return int(w.buffer_views.size()) - 1;
  };
  const size_t n = s.positions.size();
  const int positions = add_stream(BytesOf(Flat(s.positions)), n, 12, true, "ATTRIBUTES", "NONE");
  int normals;
  std::string normal_type;
  if (options.octahedral_normals) {
    std::vector<float> quads;
    for (const Vec3& v : s.normals) quads.insert(quads.end(), {v.x, v.y, v.z, 0});
    std::vector<int8_t> packed(n * 4);
    meshopt_encodeFilterOct(packed.data(), n, 4, 8, quads.data());
    normals = add_stream(BytesOf(packed), n, 4, true, "ATTRIBUTES", "OCTAHEDRAL");
    normal_type = R"("componentType":5120,"normalized":true)";
  } else {
    normals = add_stream(BytesOf(Flat(s.normals)), n, 12, true, "ATTRIBUTES", "NONE");
    normal_type = R"("componentType":5126)";
  }
  int uvs;
  if (options.exponential_uvs) {
    std::vector<uint32_t> packed(n * 2);
    meshopt_encodeFilterExp(packed.data(), n, 8, 20, Flat(s.uvs).data());
    uvs = add_stream(BytesOf(packed), n, 8, true, "ATTRIBUTES", "EXPONENTIAL");
  } else {
    uvs = add_stream(BytesOf(Flat(s.uvs)), n, 8, true, "ATTRIBUTES", "NONE");
  }
  const int indices = add_stream(BytesOf(s.indices), s.indices.size(), 4, false,
                                 options.index_sequence ? "INDICES" : "TRIANGLES", "NONE");
  w.accessors = {
      absl::StrCat(R"({"bufferView":)", positions, R"(,"componentType":5126,"count":)", n,
                   R"(,"type":"VEC3")", PositionBounds(s.positions), "}"),
      absl::StrCat(R"({"bufferView":)", normals, ",", normal_type, R"(,"count":)", n,
                   R"(,"type":"VEC3"})"),
      absl::StrCat(R"({"bufferView":)", uvs, R"(,"componentType":5126,"count":)", n,
                   R"(,"type":"VEC2"})"),
      absl::StrCat(R"({"bufferView":)", indices, R"(,"componentType":5125,"count":)",
                   s.indices.size(), R"(,"type":"SCALAR"})")};
  w.extra_buffers = {absl::StrCat(R"({"byteLength":)", fallback_bytes,
                                  R"(,"extensions":{"EXT_meshopt_compression":{"fallback":true}}})")};
  AddMeshAndScene(w, "", "");
  w.extensions_used = w.extensions_required = {"EXT_meshopt_compression"};
  if (options.octahedral_normals) {
    w.extensions_used.push_back("KHR_mesh_quantization");
    w.extensions_required.push_back("KHR_mesh_quantization");
  }
  return w;
}

GltfWriter QuantizedGltf(const VertexStreams& s, bool normalized_positions) {
  const size_t n = s.positions.size();
  Vec3 lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
  for (const Vec3& p : s.positions) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  }
  // Normalized: p = q / 32767 * scale. Not: p = q * step + centre.
  const Vec3 centre = (lo + hi) * 0.5f;
  const float half = std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z}) * 0.5f;
  const float scale = normalized_positions ? std::max({std::fabs(lo.x), std::fabs(lo.y),
                                                       std::fabs(lo.z), std::fabs(hi.x),
                                                       std::fabs(hi.y), std::fabs(hi.z)})
                                           : half / 32000.f;
  std::vector<int16_t> q(n * 4, 0);  // padded to 8 bytes per vertex
  std::vector<double> qlo(3, 1e9), qhi(3, -1e9);
  for (size_t i = 0; i < n; ++i) {
    const Vec3 p = normalized_positions ? s.positions[i] / scale * 32767.f
                                        : (s.positions[i] - centre) / scale;
    const float c[3] = {p.x, p.y, p.z};
    for (int k = 0; k < 3; ++k) {
      q[4 * i + k] = Round16(c[k]);
      qlo[k] = std::min(qlo[k], double(q[4 * i + k]));
      qhi[k] = std::max(qhi[k], double(q[4 * i + k]));
    }
  }
  std::vector<int8_t> normals(n * 4, 0);
  for (size_t i = 0; i < n; ++i) {
    normals[4 * i] = int8_t(std::lround(s.normals[i].x * 127));
    normals[4 * i + 1] = int8_t(std::lround(s.normals[i].y * 127));
    normals[4 * i + 2] = int8_t(std::lround(s.normals[i].z * 127));
  }
  std::vector<uint16_t> uvs(n * 2);
  for (size_t i = 0; i < n; ++i) {
    uvs[2 * i] = uint16_t(std::lround(s.uvs[i].x * 65535));
    uvs[2 * i + 1] = uint16_t(std::lround(s.uvs[i].y * 65535));
  }
  GltfWriter w;
  w.AddAccessor(BytesOf(q), kShort, "VEC3", n, 8,
                absl::StrCat(normalized_positions ? R"(,"normalized":true)" : "", MinMax(qlo, qhi)));
  w.AddAccessor(BytesOf(normals), kByte, "VEC3", n, 4, R"(,"normalized":true)");
  w.AddAccessor(BytesOf(uvs), kUnsignedShort, "VEC2", n, 0, R"(,"normalized":true)");
  w.AddAccessor(BytesOf(s.indices), kUnsignedInt, "SCALAR", s.indices.size());
  const std::string node =
      normalized_positions
          ? absl::StrCat(R"(,"scale":[)", scale, ",", scale, ",", scale, "]")
          : absl::StrCat(R"(,"translation":[)", centre.x, ",", centre.y, ",", centre.z,
                         R"(],"scale":[)", scale, ",", scale, ",", scale, "]");
  AddMeshAndScene(w, "", node);
  w.extensions_used = w.extensions_required = {"KHR_mesh_quantization"};
  return w;
}

void ExpectSameSurface(const Mesh& a, const Mesh& b, float position_tol, float uv_tol,
                       float normal_tol) {
  ASSERT_EQ(a.num_faces(), b.num_faces());
  ASSERT_EQ(a.has_uvs(), b.has_uvs());
  const auto corner = [](const Mesh& m, int f, int k) { return m.positions[m.faces[f][k]]; };
  const auto centroid = [&](const Mesh& m, int f) {
    return (corner(m, f, 0) + corner(m, f, 1) + corner(m, f, 2)) / 3.f;
  };
  const auto near = [](Vec3 x, Vec3 y, float tol) { return Length(x - y) <= tol; };
  // a's faces sorted by centroid x: candidates for a face of b lie within the tolerance.
  std::vector<std::pair<float, int>> by_x;
  for (int f = 0; f < a.num_faces(); ++f) by_x.push_back({centroid(a, f).x, f});
  std::sort(by_x.begin(), by_x.end());
  // The centroid sums its corners in the face's own order: allow for the rounding.
  const float centroid_tol = position_tol + 1e-6f;
  std::vector<bool> used(a.num_faces());
  int unmatched = 0, attribute_mismatches = 0;
  for (int fb = 0; fb < b.num_faces(); ++fb) {
    const Vec3 cb = centroid(b, fb);
    auto it = std::lower_bound(by_x.begin(), by_x.end(), std::make_pair(cb.x - centroid_tol, -1));
    int match = -1, rotation = 0;
    for (; it != by_x.end() && it->first <= cb.x + centroid_tol && match < 0; ++it) {
      const int fa = it->second;
      if (used[fa] || !near(centroid(a, fa), cb, centroid_tol)) continue;
      for (int r = 0; r < 3 && match < 0; ++r)
        if (near(corner(a, fa, r), corner(b, fb, 0), position_tol) &&
            near(corner(a, fa, (r + 1) % 3), corner(b, fb, 1), position_tol) &&
            near(corner(a, fa, (r + 2) % 3), corner(b, fb, 2), position_tol)) {
          match = fa;
          rotation = r;
        }
    }
    if (match < 0) {
      if (++unmatched <= 3) ADD_FAILURE() << "face " << fb << " has no counterpart";
      continue;
    }
    used[match] = true;
    for (int k = 0; k < 3; ++k) {
      const int ka = (k + rotation) % 3;
      bool ok = near(a.normals[a.face_normals[match][ka]], b.normals[b.face_normals[fb][k]],
                     normal_tol);
      if (a.has_uvs()) {
        const Vec2 ua = a.uvs[a.face_uvs[match][ka]], ub = b.uvs[b.face_uvs[fb][k]];
        ok = ok && std::fabs(ua.x - ub.x) <= uv_tol && std::fabs(ua.y - ub.y) <= uv_tol;
      }
      if (!ok && ++attribute_mismatches <= 3)
        ADD_FAILURE() << "face " << fb << " corner " << k << ": UV or normal differs";
    }
  }
  EXPECT_EQ(unmatched, 0);
  EXPECT_EQ(attribute_mismatches, 0);
}

std::string ValidateGltf(const std::string& path, int* errors) {
  *errors = -1;
  int status = 0;
  test_support::RunCommand("command -v node", &status);
  if (status != 0) {
    ADD_FAILURE() << "node is not installed: run tools/setup";
    return "";
  }
  const std::string out = test_support::RunCommand(
      "node '" PB_SOURCE_DIR "/tools/validate_gltf.mjs' '" + path + "'", &status);
  const size_t at = out.find("\"numErrors\":");
  if (status == 2 || at == std::string::npos ||
      !absl::SimpleAtoi(out.substr(at + 12, out.find_first_of(",}", at) - at - 12), errors)) {
    ADD_FAILURE() << "the glTF validator could not run (run tools/setup):\n" << out;
    *errors = -1;
  }
  return out;
}

}  // namespace pb::mesh_test
