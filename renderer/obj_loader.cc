// Wavefront OBJ + MTL reader: positions, UVs, normals, groups as labels, one diffuse material.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <string>
#include <system_error>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"
#include "common/image_io.h"
#include "renderer/internal/mesh_loaders.h"
#include "renderer/mesh.h"

namespace pb {
namespace {

namespace fs = std::filesystem;

// What the mesh keeps of an MTL material.
struct Material {
  std::string mtl_file;  // for messages
  int64_t line = 0;
  bool has_kd = false;
  Vec3 kd{1, 1, 1};
  std::string map_kd;         // as written
  std::string map_kd_path;    // resolved against the MTL's folder
  std::string map_kd_beside;  // just the file name, in the MTL's folder
};

// Grey for a material whose texture could not be loaded and that gives no Kd.
constexpr Vec3 kMissingTextureGrey{0.5f, 0.5f, 0.5f};

// Whitespace-separated tokens; a token starting with '#' ends the line.
std::vector<absl::string_view> Tokenize(absl::string_view line) {
  std::vector<absl::string_view> tokens;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    if (i >= line.size() || line[i] == '#') break;
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    tokens.push_back(line.substr(i, j - i));
    i = j;
  }
  return tokens;
}

enum class Parsed { kOk, kNotANumber, kOutOfRange };

// std::from_chars over the whole token; a leading '+' is accepted (from_chars takes none),
// but not "+-1".
template <typename T>
Parsed FromChars(absl::string_view s, T* out) {
  if (!s.empty() && s[0] == '+') {
    s.remove_prefix(1);
    if (!s.empty() && (s[0] == '+' || s[0] == '-')) return Parsed::kNotANumber;
  }
  if (s.empty()) return Parsed::kNotANumber;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  if (end != s.data() + s.size()) return Parsed::kNotANumber;
  if (ec == std::errc::result_out_of_range) return Parsed::kOutOfRange;
  return ec == std::errc() ? Parsed::kOk : Parsed::kNotANumber;
}

// A float, read as a double first so that a value beyond float's range is an error rather
// than a silent infinity. NaN and infinity come back as such for the caller to name.
Parsed ParseFloat(absl::string_view s, float* out) {
  double d = 0;
  const Parsed parsed = FromChars(s, &d);
  if (parsed != Parsed::kOk) return parsed;
  if (std::isfinite(d) && std::fabs(d) > double(std::numeric_limits<float>::max()))
    return Parsed::kOutOfRange;
  *out = float(d);
  return Parsed::kOk;
}

Parsed ParseInt(absl::string_view s, int64_t* out) { return FromChars(s, out); }

bool IsFiniteFloat(absl::string_view s, float* out) {
  return ParseFloat(s, out) == Parsed::kOk && std::isfinite(*out);
}

std::string JoinRest(const std::vector<absl::string_view>& tokens, size_t from) {
  std::string out;
  for (size_t i = from; i < tokens.size(); ++i)
    absl::StrAppend(&out, i > from ? " " : "", tokens[i]);
  return out;
}

// Calls `fn(line_number, line)` for every logical line ('\' continues a line).
template <typename Fn>
absl::Status ForEachLine(absl::string_view text, Fn fn) {
  std::string joined;
  int64_t line_no = 0, start_line = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == absl::string_view::npos) end = text.size();
    absl::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (joined.empty()) start_line = line_no;
    if (!line.empty() && line.back() == '\\') {
      joined.append(line.data(), line.size() - 1).push_back(' ');
      continue;
    }
    if (!joined.empty()) {
      joined.append(line.data(), line.size());
      RETURN_IF_ERROR(fn(start_line, absl::string_view(joined)));
      joined.clear();
    } else {
      RETURN_IF_ERROR(fn(line_no, line));
    }
  }
  if (!joined.empty()) RETURN_IF_ERROR(fn(start_line, absl::string_view(joined)));
  return absl::OkStatus();
}

// map_Kd may carry options before the file name ("-s 1 1 1 -bm 0.5 tex.png").
std::string TextureFileName(const std::vector<absl::string_view>& tokens) {
  static const std::map<absl::string_view, int> kMaxArgs = {
      {"-blendu", 1},  {"-blendv", 1}, {"-boost", 1}, {"-cc", 1}, {"-clamp", 1},
      {"-imfchan", 1}, {"-mm", 2},     {"-o", 3},     {"-s", 3},  {"-t", 3},
      {"-texres", 1},  {"-type", 1},   {"-bm", 1}};
  size_t i = 1;
  while (i < tokens.size()) {
    const auto it = kMaxArgs.find(tokens[i]);
    if (it == kMaxArgs.end()) break;
    ++i;
    // Numeric options take up to N numbers; the others exactly one word.
    float ignored;
    for (int a = 0; a < it->second && i < tokens.size(); ++a) {
      if (a > 0 && ParseFloat(tokens[i], &ignored) != Parsed::kOk) break;
      ++i;
    }
  }
  std::string name = JoinRest(tokens, i);
  for (char& c : name)
    if (c == '\\') c = '/';
  return name;
}

// Reads an MTL file into `materials`; problems only produce warnings (the geometry is fine).
void ReadMtl(const std::string& path, const LoadOptions& options,
             std::map<std::string, Material>* materials, std::vector<std::string>* warnings) {
  absl::StatusOr<std::string> text = ReadMeshFile(path, options.max_file_bytes);
  if (!text.ok()) {
    warnings->push_back(absl::StrCat(text.status().message(), "; materials ignored"));
    return;
  }
  const fs::path dir = fs::path(path).parent_path();
  Material* current = nullptr;
  const absl::Status parsed = ForEachLine(*text, [&](int64_t line, absl::string_view raw) {
    const std::vector<absl::string_view> t = Tokenize(raw);
    if (t.empty()) return absl::OkStatus();
    if (t[0] == "newmtl") {
      const std::string name = JoinRest(t, 1);
      current = &(*materials)[name];
      *current = Material();
      current->mtl_file = path;
      current->line = line;
    } else if (current == nullptr) {
      // Statements before the first newmtl have nothing to apply to.
    } else if (t[0] == "Kd") {
      float rgb[3];
      bool ok = t.size() >= 2;
      for (size_t i = 0; ok && i < 3; ++i) {
        // "Kd r" alone means grey r.
        ok = IsFiniteFloat(t[std::min(i + 1, t.size() - 1)], &rgb[i]);
      }
      if (ok) {
        current->has_kd = true;
        current->kd = {rgb[0], rgb[1], rgb[2]};
      } else {
        warnings->push_back(absl::StrCat(path, ":", line, ": unsupported Kd '", raw, "' ignored"));
      }
    } else if (t[0] == "map_Kd") {
      current->map_kd = TextureFileName(t);
      const fs::path tex(current->map_kd);
      current->map_kd_path = (tex.is_absolute() ? tex : dir / tex).string();
      current->map_kd_beside = (dir / tex.filename()).string();
      current->line = line;
    }
    // Every other keyword (Ka, Ks, Ns, illum, nvdiffrec's "bsdf", ...) does not apply here.
    return absl::OkStatus();
  });
  if (!parsed.ok()) warnings->push_back(std::string(parsed.message()));
}

class ObjParser {
 public:
  ObjParser(std::string path, const LoadOptions& options)
      : path_(std::move(path)), options_(options) {}

  absl::StatusOr<Mesh> Parse(absl::string_view text) {
    mesh_.source = path_;
    RETURN_IF_ERROR(ForEachLine(text, [this](int64_t line, absl::string_view raw) {
      line_ = line;
      return ParseLine(Tokenize(raw));
    }));
    line_ = 0;
    if (mesh_.faces.empty())
      return absl::InvalidArgumentError(absl::StrCat(path_, ": no faces (no 'f' lines)"));
    RETURN_IF_ERROR(CheckIndices());
    FinishAttributes();
    RemoveDegenerateFaces(mesh_);
    if (mesh_.faces.empty())
      return absl::InvalidArgumentError(
          absl::StrCat(path_, ": all ", mesh_.degenerate_skipped, " faces are degenerate"));
    if (mesh_.degenerate_skipped > 0)
      mesh_.warnings.push_back(
          absl::StrCat(path_, ": skipped ", mesh_.degenerate_skipped, " degenerate faces"));
    ApplyMaterial();
    return std::move(mesh_);
  }

 private:
  absl::Status Error(absl::string_view message) const {
    return absl::InvalidArgumentError(absl::StrCat(path_, ":", line_, ": ", message));
  }

  absl::Status ParseLine(const std::vector<absl::string_view>& t) {
    if (t.empty()) return absl::OkStatus();
    const absl::string_view key = t[0];
    float x[3];
    // Indices are ints: no list may outgrow them.
    if ((key == "v" || key == "vt" || key == "vn") &&
        std::max({mesh_.positions.size(), mesh_.uvs.size(), mesh_.normals.size()}) >=
            size_t(std::numeric_limits<int>::max()))
      return Error(absl::StrCat("more than ", std::numeric_limits<int>::max(), " '", key,
                                "' elements"));
    if (key == "v") {
      RETURN_IF_ERROR(ParseNumbers(t, 3, 3, x));
      mesh_.positions.push_back({x[0], x[1], x[2]});
    } else if (key == "vt") {
      RETURN_IF_ERROR(ParseNumbers(t, 1, 2, x));  // "vt u [v [w]]"
      mesh_.uvs.push_back({x[0], x[1]});
    } else if (key == "vn") {
      RETURN_IF_ERROR(ParseNumbers(t, 3, 3, x));
      mesh_.normals.push_back({x[0], x[1], x[2]});
    } else if (key == "f") {
      return ParseFace(t);
    } else if (key == "g") {
      group_ = t.size() > 1 ? JoinRest(t, 1) : "default";
      saw_group_ = true;
    } else if (key == "o") {
      object_ = JoinRest(t, 1);
      group_.clear();
      saw_group_ = true;
    } else if (key == "usemtl") {
      material_ = JoinRest(t, 1);
    } else if (key == "mtllib") {
      ReadMtlLib(t);
    }
    // Other statements (s, l, p, vp, curves, vendor extensions) carry nothing we keep.
    return absl::OkStatus();
  }

  // Parses `wanted` numbers from t[1..]; at least `required` must be present. Extra values
  // (vertex w or colours) are ignored.
  absl::Status ParseNumbers(const std::vector<absl::string_view>& t, size_t required, size_t wanted,
                            float* out) {
    if (t.size() < required + 1)
      return Error(absl::StrCat("'", t[0], "' needs ", required, " numbers, got ", t.size() - 1));
    for (size_t i = 0; i < wanted; ++i) {
      out[i] = 0;
      if (i + 1 >= t.size()) continue;
      switch (ParseFloat(t[i + 1], &out[i])) {
        case Parsed::kOk:
          break;
        case Parsed::kNotANumber:
          return Error(absl::StrCat("'", t[i + 1], "' is not a number"));
        case Parsed::kOutOfRange:
          return Error(absl::StrCat("'", t[i + 1], "' in '", t[0],
                                    "' is out of range for a 32-bit float"));
      }
      if (!std::isfinite(out[i]))
        return Error(absl::StrCat("non-finite value '", t[i + 1], "' in '", t[0], "'"));
    }
    return absl::OkStatus();
  }

  // One OBJ index (1-based, or negative = relative to the elements read so far) to 0-based.
  // Positive indices may point forward; CheckIndices validates them at the end.
  absl::Status ResolveIndex(absl::string_view s, size_t count, const char* what, int* out) {
    int64_t v = 0;
    switch (ParseInt(s, &v)) {
      case Parsed::kOk:
        break;
      case Parsed::kNotANumber:
        return Error(absl::StrCat("bad ", what, " index '", s, "'"));
      case Parsed::kOutOfRange:
        return Error(absl::StrCat(what, " index ", s, " is out of range"));
    }
    if (v == 0) return Error(absl::StrCat(what, " index 0 is invalid (OBJ indices start at 1)"));
    if (v < 0) {
      // How far back, as an unsigned magnitude: negating INT64_MIN would overflow.
      const uint64_t back = uint64_t(-(v + 1)) + 1;
      if (back > count)
        return Error(absl::StrCat("relative ", what, " index ", v, " reaches before the first ",
                                  what, " (", count, " defined so far)"));
      *out = int(count - back);  // count < INT_MAX (ParseLine caps the lists)
    } else {
      if (v > std::numeric_limits<int>::max())
        return Error(absl::StrCat(what, " index ", v, " is out of range"));
      *out = int(v - 1);
    }
    return absl::OkStatus();
  }

  absl::Status ParseFace(const std::vector<absl::string_view>& t) {
    const size_t n = t.size() - 1;
    if (n < 3) return Error(absl::StrCat("a face needs at least 3 vertices, got ", n));
    if (int64_t(mesh_.faces.size() + n - 2) > options_.max_faces)
      return absl::ResourceExhaustedError(absl::StrCat(
          path_, ":", line_, ": more than ", options_.max_faces, " faces (LoadOptions.max_faces)"));
    std::vector<int> v(n), vt(n, -1), vn(n, -1);
    for (size_t i = 0; i < n; ++i) {
      const absl::string_view corner = t[i + 1];
      const size_t s1 = corner.find('/');
      const size_t s2 = s1 == absl::string_view::npos ? s1 : corner.find('/', s1 + 1);
      RETURN_IF_ERROR(ResolveIndex(corner.substr(0, s1), mesh_.positions.size(), "vertex", &v[i]));
      if (s1 != absl::string_view::npos) {
        const absl::string_view uv =
            corner.substr(s1 + 1, s2 == absl::string_view::npos ? s2 : s2 - s1 - 1);
        if (!uv.empty()) RETURN_IF_ERROR(ResolveIndex(uv, mesh_.uvs.size(), "texcoord", &vt[i]));
      }
      if (s2 != absl::string_view::npos) {
        const absl::string_view nrm = corner.substr(s2 + 1);
        if (!nrm.empty())
          RETURN_IF_ERROR(ResolveIndex(nrm, mesh_.normals.size(), "normal", &vn[i]));
      }
    }
    const auto all_or_none = [&](const std::vector<int>& idx, const char* what) {
      const size_t have = std::count_if(idx.begin(), idx.end(), [](int i) { return i >= 0; });
      return have == 0 || have == n
                 ? absl::OkStatus()
                 : Error(absl::StrCat("face mixes corners with and without ", what, " indices"));
    };
    RETURN_IF_ERROR(all_or_none(vt, "texcoord"));
    RETURN_IF_ERROR(all_or_none(vn, "normal"));

    const int label = LabelForNewFace();
    if (!material_.empty() && std::find(used_materials_.begin(), used_materials_.end(),
                                        material_) == used_materials_.end())
      used_materials_.push_back(material_);
    // Fan triangulation, as every OBJ reader does for convex polygons.
    for (size_t i = 1; i + 1 < n; ++i) {
      mesh_.faces.push_back({v[0], v[i], v[i + 1]});
      uv_faces_.push_back({vt[0], vt[i], vt[i + 1]});
      normal_faces_.push_back({vn[0], vn[i], vn[i + 1]});
      mesh_.face_labels.push_back(label);
      face_lines_.push_back(line_);
    }
    return absl::OkStatus();
  }

  int LabelForNewFace() {
    const std::string name = !group_.empty() ? group_ : (!object_.empty() ? object_ : "default");
    const auto [it, inserted] = label_ids_.emplace(name, int(mesh_.label_names.size()));
    if (inserted) mesh_.label_names.push_back(name);
    return it->second;
  }

  absl::Status CheckIndices() {
    const auto check = [this](const std::vector<Tri>& tris, size_t count, const char* what,
                              const char* plural) {
      for (size_t f = 0; f < tris.size(); ++f)
        for (int i : tris[f])
          if (i >= int(count)) {
            line_ = face_lines_[f];
            return Error(absl::StrCat(what, " index ", i + 1, " is out of range (", count, " ",
                                      plural, " in the file)"));
          }
      return absl::OkStatus();
    };
    RETURN_IF_ERROR(check(mesh_.faces, mesh_.positions.size(), "vertex", "vertices"));
    RETURN_IF_ERROR(check(uv_faces_, mesh_.uvs.size(), "texcoord", "texcoords"));
    RETURN_IF_ERROR(check(normal_faces_, mesh_.normals.size(), "normal", "normals"));
    return absl::OkStatus();
  }

  void FinishAttributes() {
    AdoptFaceAttributes(mesh_, std::move(uv_faces_), std::move(normal_faces_), path_, "texture coordinates");
    if (!saw_group_) {
      mesh_.face_labels.clear();
      mesh_.label_names.clear();
    }
  }

  void ReadMtlLib(const std::vector<absl::string_view>& t) {
    if (options_.self_contained) {
      // An upload is the OBJ alone: its MTL (and the MTL's textures) are never opened.
      if (!mtllib_ignored_)
        mesh_.warnings.push_back(absl::StrCat(path_, ":", line_, ": mtllib '", JoinRest(t, 1),
                                              "' ignored: an uploaded mesh must be "
                                              "self-contained (materials are not read)"));
      mtllib_ignored_ = true;
      return;
    }
    const fs::path dir = fs::path(path_).parent_path();
    // Usually one file; names with spaces only work when they are the only name.
    std::vector<std::string> names = {JoinRest(t, 1)};
    std::error_code ec;
    if (t.size() > 2 && !fs::exists(dir / names[0], ec)) {
      names.clear();
      for (size_t i = 1; i < t.size(); ++i) names.emplace_back(t[i]);
    }
    for (const std::string& name : names) {
      const fs::path file(name);
      ReadMtl((file.is_absolute() ? file : dir / file).string(), options_, &materials_,
              &mesh_.warnings);
    }
  }

  void ApplyMaterial() {
    const Material* mat = nullptr;
    std::string name;
    if (mtllib_ignored_) return;  // its usemtl names were never going to resolve
    for (const std::string& used : used_materials_) {
      const auto it = materials_.find(used);
      if (it == materials_.end()) {
        mesh_.warnings.push_back(absl::StrCat(path_, ": usemtl '", used, "' is not defined"));
      } else if (mat == nullptr) {
        mat = &it->second;
        name = used;
      }
    }
    // Files with a single material but no usemtl still mean that material.
    if (mat == nullptr && used_materials_.empty() && materials_.size() == 1) {
      mat = &materials_.begin()->second;
      name = materials_.begin()->first;
    }
    if (used_materials_.size() > 1)
      mesh_.warnings.push_back(absl::StrCat(path_, ": ", used_materials_.size(),
                                            " materials used; only '", name,
                                            "' is kept (one base colour per mesh)"));
    if (mat == nullptr) return;
    if (mat->map_kd.empty()) {
      if (mat->has_kd) mesh_.base_color_factor = mat->kd;
      return;
    }
    if (!options_.load_textures) return;
    absl::StatusOr<Image> image = ReadTexture(*mat);
    if (image.ok()) {
      // With a texture the map is the colour (as Blender and nvdiffrec read it); Kd is often
      // a stale 0.8 grey that would only darken it.
      mesh_.base_color = ToRgbOrRgba(*std::move(image));
      return;
    }
    mesh_.warnings.push_back(absl::StrCat(mat->mtl_file, ":", mat->line, ": map_Kd '", mat->map_kd,
                                          "': ", image.status().message(),
                                          "; continuing without texture"));
    mesh_.base_color_factor = mat->has_kd ? mat->kd : kMissingTextureGrey;
  }

  absl::StatusOr<Image> ReadTexture(const Material& mat) const {
    std::error_code ec;
    // Exporters often write paths from another machine; the bare name beside the MTL is the
    // usual place such textures end up.
    std::string path = mat.map_kd_path;
    if (!fs::is_regular_file(path, ec)) path = mat.map_kd_beside;
    if (!fs::is_regular_file(path, ec))
      return absl::NotFoundError(absl::StrCat("file ", mat.map_kd_path, " not found"));
    const uintmax_t size = fs::file_size(path, ec);
    if (ec || size > uintmax_t(options_.max_file_bytes))
      return absl::ResourceExhaustedError(
          absl::StrCat("file ", path, " is over LoadOptions.max_file_bytes"));
    return ReadImage(path);
  }

  const std::string path_;
  const LoadOptions& options_;
  Mesh mesh_;
  int64_t line_ = 0;
  // Per triangle, parallel to mesh_.faces; -1 where the corner has no such index.
  std::vector<Tri> uv_faces_, normal_faces_;
  std::vector<int64_t> face_lines_;
  std::string group_, object_, material_;
  bool saw_group_ = false;
  bool mtllib_ignored_ = false;
  std::map<std::string, int> label_ids_;
  std::vector<std::string> used_materials_;
  std::map<std::string, Material> materials_;
};

}  // namespace

absl::StatusOr<Mesh> LoadObj(const std::string& path, const LoadOptions& options) {
  ASSIGN_OR_RETURN(const std::string text, ReadMeshFile(path, options.max_file_bytes));
  return ObjParser(path, options).Parse(text);
}

}  // namespace pb
