#include "renderer/mesh.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "renderer/internal/mesh_loaders.h"

namespace pb {
namespace {

constexpr char kBuiltinPrefix[] = "builtin:";

std::string SourceName(const Mesh& mesh) { return mesh.source.empty() ? "mesh" : mesh.source; }

bool IndexOk(int i, size_t n) { return i >= 0 && size_t(i) < n; }

Vec3 Corner(const Mesh& mesh, int f, int k) { return mesh.positions[mesh.faces[f][k]]; }

bool FaceIndicesOk(const Mesh& mesh, int f) {
  if (!IndexOk(f, mesh.faces.size())) return false;
  for (int i : mesh.faces[f])
    if (!IndexOk(i, mesh.positions.size())) return false;
  return true;
}

// Twice the triangle area, in double: float inputs make the edge differences exact, so a
// collinear triangle really gives ~0 here.
double TwiceArea(Vec3 a, Vec3 b, Vec3 c) {
  const double ux = double(b.x) - a.x, uy = double(b.y) - a.y, uz = double(b.z) - a.z;
  const double vx = double(c.x) - a.x, vy = double(c.y) - a.y, vz = double(c.z) - a.z;
  const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
  return std::sqrt(cx * cx + cy * cy + cz * cz);
}

double SquaredDistance(Vec3 a, Vec3 b) {
  const double dx = double(a.x) - b.x, dy = double(a.y) - b.y, dz = double(a.z) - b.z;
  return dx * dx + dy * dy + dz * dz;
}

bool IsDegenerate(const Mesh& mesh, const Tri& t) {
  if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return true;
  const Vec3 a = mesh.positions[t[0]], b = mesh.positions[t[1]], c = mesh.positions[t[2]];
  const double longest2 =
      std::max({SquaredDistance(a, b), SquaredDistance(b, c), SquaredDistance(c, a)});
  // Height below 1e-7 of the longest edge: the float coordinates cannot resolve it.
  const double area2 = TwiceArea(a, b, c);
  return longest2 == 0 || area2 <= 1e-7 * longest2;
}

absl::Status CheckTriangles(const std::string& source, const char* field,
                            const std::vector<Tri>& tris, size_t count, const char* target) {
  for (size_t f = 0; f < tris.size(); ++f)
    for (int k = 0; k < 3; ++k)
      if (!IndexOk(tris[f][k], count))
        return absl::InvalidArgumentError(absl::StrCat(source, ": ", field, "[", f, "][", k,
                                                       "] = ", tris[f][k], " is out of range (",
                                                       count, " ", target, ")"));
  return absl::OkStatus();
}

std::string LowerExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  return ext;
}

}  // namespace

absl::StatusOr<std::string> ReadMeshFile(const std::string& path, int64_t max_bytes) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (status.type() == fs::file_type::not_found)
    return absl::NotFoundError(absl::StrCat(path, ": mesh file not found"));
  if (ec) return absl::NotFoundError(absl::StrCat(path, ": cannot stat: ", ec.message()));
  if (fs::is_directory(status))
    return absl::InvalidArgumentError(absl::StrCat(path, ": is a directory, not a mesh file"));
  if (!fs::is_regular_file(status))
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is not a regular file (a device, pipe or socket)"));
  const uintmax_t size = fs::file_size(path, ec);
  if (ec) return absl::NotFoundError(absl::StrCat(path, ": cannot stat: ", ec.message()));
  const uintmax_t limit = uintmax_t(std::max<int64_t>(max_bytes, 0));
  if (size > limit)
    return absl::ResourceExhaustedError(absl::StrCat(path, ": file is ", size,
                                                     " bytes, over the limit of ", max_bytes,
                                                     " (LoadOptions.max_file_bytes)"));
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot be opened"));
  std::string bytes(size_t(size), '\0');
  in.read(bytes.data(), std::streamsize(size));
  bytes.resize(size_t(in.gcount()));
  // A file that grows meanwhile is read on, but only up to the limit.
  char chunk[1 << 16];
  while (in && bytes.size() <= limit) {
    in.read(chunk, sizeof chunk);
    bytes.append(chunk, size_t(in.gcount()));
  }
  if (bytes.size() > limit)
    return absl::ResourceExhaustedError(absl::StrCat(path, ": file grew past the limit of ",
                                                     max_bytes, " bytes while being read "
                                                     "(LoadOptions.max_file_bytes)"));
  if (in.bad()) return absl::DataLossError(absl::StrCat(path, ": read error"));
  return bytes;
}

std::string ShortenDataUri(absl::string_view uri) {
  constexpr size_t kLongestHeader = 100;
  const size_t comma = uri.find(',');
  const absl::string_view header = uri.substr(0, std::min(comma, kLongestHeader));
  return absl::StrCat(header, comma <= kLongestHeader ? ",..." : "...", " (", uri.size(),
                      " bytes)");
}

std::string ShortenDataUris(absl::string_view text) {
  // A URI ends at whitespace, a quote or a bracket (how messages delimit it).
  const auto ends_uri = [](char c) {
    return static_cast<unsigned char>(c) <= ' ' || c == '"' || c == '\'' || c == '<' ||
           c == '>' || c == '(' || c == ')' || c == '[' || c == ']' || c == '`';
  };
  std::string out;
  size_t done = 0;
  for (size_t at = text.find("data:"); at != absl::string_view::npos;
       at = text.find("data:", done)) {
    size_t end = at;
    while (end < text.size() && !ends_uri(text[end])) ++end;
    const absl::string_view uri = text.substr(at, end - at);
    // "data: URIs" in prose has no payload; "...," is one already shortened.
    const size_t comma = uri.find(',');
    const bool keep = comma == absl::string_view::npos || uri.substr(comma + 1) == "...";
    absl::StrAppend(&out, text.substr(done, at - done), keep ? uri : ShortenDataUri(uri));
    done = end;
  }
  absl::StrAppend(&out, text.substr(done));
  return out;
}

void RemoveDegenerateFaces(Mesh& mesh) {
  const bool uvs = mesh.face_uvs.size() == mesh.faces.size();
  const bool normals = mesh.face_normals.size() == mesh.faces.size();
  const bool labels = mesh.face_labels.size() == mesh.faces.size();
  size_t kept = 0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    // Faces with bad indices are kept so that ValidateMesh reports them.
    if (FaceIndicesOk(mesh, int(f)) && IsDegenerate(mesh, mesh.faces[f])) continue;
    mesh.faces[kept] = mesh.faces[f];
    if (uvs) mesh.face_uvs[kept] = mesh.face_uvs[f];
    if (normals) mesh.face_normals[kept] = mesh.face_normals[f];
    if (labels) mesh.face_labels[kept] = mesh.face_labels[f];
    ++kept;
  }
  mesh.degenerate_skipped += int(mesh.faces.size() - kept);
  mesh.faces.resize(kept);
  if (uvs) mesh.face_uvs.resize(kept);
  if (normals) mesh.face_normals.resize(kept);
  if (labels) mesh.face_labels.resize(kept);
}

void AdoptFaceAttributes(Mesh& mesh, std::vector<Tri> uv_faces, std::vector<Tri> normal_faces,
                         const std::string& source, const std::string& uv_name) {
  const auto count_with = [](const std::vector<Tri>& tris) {
    return size_t(std::count_if(tris.begin(), tris.end(), [](const Tri& t) { return t[0] >= 0; }));
  };
  const size_t with_uv = count_with(uv_faces);
  if (with_uv == 0) {
    mesh.uvs.clear();
  } else {
    if (with_uv < uv_faces.size()) {
      // A shared (0,0) UV keeps the UV index list complete for the faces that lack one.
      const int fallback = int(mesh.uvs.size());
      mesh.uvs.push_back({0, 0});
      for (Tri& t : uv_faces)
        if (t[0] < 0) t = {fallback, fallback, fallback};
      mesh.warnings.push_back(
          absl::StrCat(source, ": ", uv_faces.size() - with_uv, " faces have no ", uv_name, "; they get (0,0)"));
    }
    mesh.face_uvs = std::move(uv_faces);
  }
  const size_t with_normal = count_with(normal_faces);
  if (with_normal == normal_faces.size()) {
    mesh.face_normals = std::move(normal_faces);
  } else {
    if (with_normal > 0)
      mesh.warnings.push_back(absl::StrCat(source, ": only some faces have normals; normals are recomputed"));
    mesh.normals.clear();
  }
}

Image ToRgbOrRgba(Image image) {
  if (image.channels != 1 && image.channels != 2) return image;
  const bool alpha = image.channels == 2;
  Image out(image.width, image.height, alpha ? 4 : 3);
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) {
      for (int c = 0; c < 3; ++c) out.at(x, y, c) = image.at(x, y, 0);
      if (alpha) out.at(x, y, 3) = image.at(x, y, 1);
    }
  return out;
}

namespace {

absl::StatusOr<Mesh> LoadMeshUnfiltered(const std::string& spec, const LoadOptions& options) {
  Mesh mesh;
  if (absl::StartsWith(spec, kBuiltinPrefix)) {
    ASSIGN_OR_RETURN(mesh, MakeBuiltinMesh(spec, options));
  } else {
    const std::string ext = LowerExtension(spec);
    if (ext == ".obj") {
      ASSIGN_OR_RETURN(mesh, LoadObj(spec, options));
    } else if (ext == ".gltf" || ext == ".glb") {
      ASSIGN_OR_RETURN(mesh, LoadGltf(spec, options));
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat(spec, ": unknown mesh format '", ext,
                       "'; expected a .obj, .gltf or .glb file or builtin:NAME (",
                       absl::StrJoin(BuiltinMeshNames(), ", "), ")"));
    }
  }
  if (int64_t(mesh.faces.size()) > options.max_faces)
    return absl::ResourceExhaustedError(
        absl::StrCat(spec, ": ", mesh.faces.size(), " faces, over the limit of ", options.max_faces,
                     " (LoadOptions.max_faces)"));
  if (mesh.normals.empty()) ComputeNormals(mesh);
  RETURN_IF_ERROR(ValidateMesh(mesh));
  return mesh;
}

}  // namespace

absl::StatusOr<Mesh> LoadMesh(const std::string& spec, const LoadOptions& options) {
  absl::StatusOr<Mesh> mesh = LoadMeshUnfiltered(spec, options);
  if (!mesh.ok())
    return absl::Status(mesh.status().code(), ShortenDataUris(mesh.status().message()));
  for (std::string& warning : mesh->warnings) warning = ShortenDataUris(warning);
  return mesh;
}

void ComputeNormals(Mesh& mesh) {
  std::vector<Vec3> sum(mesh.positions.size());
  for (int f = 0; f < mesh.num_faces(); ++f) {
    if (!FaceIndicesOk(mesh, f)) continue;
    // The cross product's length is twice the area: that is the area weighting.
    const Vec3 a = Corner(mesh, f, 0);
    const Vec3 n = Cross(Corner(mesh, f, 1) - a, Corner(mesh, f, 2) - a);
    for (int i : mesh.faces[f]) sum[i] += n;
  }
  mesh.normals.resize(sum.size());
  for (size_t i = 0; i < sum.size(); ++i) {
    const Vec3 n = Normalize(sum[i]);
    // Unreferenced vertices (or exactly cancelling fans) still get a unit normal.
    mesh.normals[i] = Length(n) > 0 ? n : Vec3{0, 0, 1};
  }
  mesh.face_normals = mesh.faces;
}

Vec3 FaceNormal(const Mesh& mesh, int f) {
  if (!FaceIndicesOk(mesh, f)) return {0, 0, 0};
  const Vec3 a = Corner(mesh, f, 0);
  return Normalize(Cross(Corner(mesh, f, 1) - a, Corner(mesh, f, 2) - a));
}

float FaceArea(const Mesh& mesh, int f) {
  if (!FaceIndicesOk(mesh, f)) return 0;
  return float(0.5 * TwiceArea(Corner(mesh, f, 0), Corner(mesh, f, 1), Corner(mesh, f, 2)));
}

absl::Status ValidateMesh(const Mesh& mesh) {
  const std::string src = SourceName(mesh);
  if (mesh.faces.empty())
    return absl::InvalidArgumentError(absl::StrCat(src, ": mesh has no faces"));
  RETURN_IF_ERROR(CheckTriangles(src, "faces", mesh.faces, mesh.positions.size(), "positions"));
  for (size_t i = 0; i < mesh.positions.size(); ++i)
    if (!IsFinite(mesh.positions[i]))
      return absl::InvalidArgumentError(absl::StrCat(src, ": positions[", i, "] is not finite"));

  if (!mesh.face_uvs.empty()) {
    if (mesh.face_uvs.size() != mesh.faces.size())
      return absl::InvalidArgumentError(absl::StrCat(src, ": face_uvs has ", mesh.face_uvs.size(),
                                                     " entries for ", mesh.faces.size(), " faces"));
    RETURN_IF_ERROR(CheckTriangles(src, "face_uvs", mesh.face_uvs, mesh.uvs.size(), "uvs"));
  }
  for (size_t i = 0; i < mesh.uvs.size(); ++i)
    if (!std::isfinite(mesh.uvs[i].x) || !std::isfinite(mesh.uvs[i].y))
      return absl::InvalidArgumentError(absl::StrCat(src, ": uvs[", i, "] is not finite"));

  if (!mesh.face_normals.empty()) {
    if (mesh.face_normals.size() != mesh.faces.size())
      return absl::InvalidArgumentError(absl::StrCat(src, ": face_normals has ",
                                                     mesh.face_normals.size(), " entries for ",
                                                     mesh.faces.size(), " faces"));
    RETURN_IF_ERROR(
        CheckTriangles(src, "face_normals", mesh.face_normals, mesh.normals.size(), "normals"));
  }
  for (size_t i = 0; i < mesh.normals.size(); ++i)
    if (!IsFinite(mesh.normals[i]))
      return absl::InvalidArgumentError(absl::StrCat(src, ": normals[", i, "] is not finite"));

  if (!mesh.face_labels.empty()) {
    if (mesh.face_labels.size() != mesh.faces.size())
      return absl::InvalidArgumentError(absl::StrCat(src, ": face_labels has ",
                                                     mesh.face_labels.size(), " entries for ",
                                                     mesh.faces.size(), " faces"));
    for (size_t f = 0; f < mesh.face_labels.size(); ++f)
      if (!IndexOk(mesh.face_labels[f], mesh.label_names.size()))
        return absl::InvalidArgumentError(
            absl::StrCat(src, ": face_labels[", f, "] = ", mesh.face_labels[f], " but there are ",
                         mesh.label_names.size(), " label_names"));
  }

  if (mesh.base_color) {
    const Image& img = *mesh.base_color;
    if ((img.channels != 3 && img.channels != 4) || img.width <= 0 || img.height <= 0 ||
        img.data.size() != size_t(img.width) * img.height * img.channels)
      return absl::InvalidArgumentError(
          absl::StrCat(src, ": base_color is not a valid RGB(A) image (", img.width, "x",
                       img.height, "x", img.channels, ")"));
  }
  return absl::OkStatus();
}

Similarity NormalizeMesh(Mesh& mesh, const NormalizeOptions& options) {
  Similarity sim;
  if (!options.enabled || mesh.positions.empty()) return sim;
  double mx = 0, my = 0, mz = 0;
  for (const Vec3& p : mesh.positions) {
    mx += p.x;
    my += p.y;
    mz += p.z;
  }
  const double n = double(mesh.positions.size());
  const Vec3 mean{float(mx / n), float(my / n), float(mz / n)};
  double max_norm2 = 0;
  for (const Vec3& p : mesh.positions) max_norm2 = std::max(max_norm2, SquaredDistance(p, mean));
  // A single point (or all coincident) has no extent to normalize: only move it.
  const double max_norm = std::sqrt(max_norm2);
  sim.scale = float(max_norm > 0 ? options.scale / max_norm : options.scale);
  sim.translate = options.offset - mean * sim.scale;
  for (Vec3& p : mesh.positions) p = (p - mean) * sim.scale + options.offset;
  return sim;
}

}  // namespace pb
