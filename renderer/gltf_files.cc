#include "renderer/internal/gltf_files.h"

#include <system_error>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "renderer/internal/mesh_loaders.h"

namespace pb {
namespace {

namespace fs = std::filesystem;

constexpr size_t kLongestShownUri = 160;

// The decoding tinygltf applies to a URI before asking for its file ('+' is a space; '%' with
// two characters after it takes them as hex, a non-hex digit counting as 0), so that the
// callbacks can tell which field a request comes from.
int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return 0;
}

std::string TinygltfDecoded(absl::string_view uri) {
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] == '+') {
      out.push_back(' ');
    } else if (uri[i] == '%' && uri.size() > i + 2) {
      out.push_back(char(HexValue(uri[i + 1]) << 4 | HexValue(uri[i + 2])));
      i += 2;
    } else {
      out.push_back(uri[i]);
    }
  }
  return out;
}

bool HasScheme(absl::string_view uri) {
  // RFC 3986: ALPHA *( ALPHA / DIGIT / "+" / "-" / "." ) ":" (this also catches "C:").
  if (uri.empty() || !absl::ascii_isalpha(uri[0])) return false;
  for (char c : uri.substr(1)) {
    if (c == ':') return true;
    if (!absl::ascii_isalnum(c) && c != '+' && c != '-' && c != '.') return false;
  }
  return false;
}

// The file `uri` (already percent-decoded) names inside `folder` (canonical), or why it is
// refused. Nothing is opened; only the existing part of the path is resolved.
absl::StatusOr<fs::path> FileInFolder(const fs::path& folder, std::string uri) {
  constexpr char kOnlyInside[] = "only relative paths inside the mesh's folder are read";
  for (const char c : uri)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      return absl::InvalidArgumentError("contains a control character");
  if (uri.empty()) return absl::InvalidArgumentError("is empty");
  // Windows exporters write backslashes; read them as the separators they mean.
  absl::StrReplaceAll({{"\\", "/"}}, &uri);
  if (HasScheme(uri)) return absl::InvalidArgumentError(absl::StrCat("has a URI scheme; ", kOnlyInside));
  if (uri[0] == '/')
    return absl::InvalidArgumentError(absl::StrCat("is an absolute path; ", kOnlyInside));
  fs::path relative;
  int depth = 0;
  for (absl::string_view part : absl::StrSplit(uri, '/')) {
    if (part.empty() || part == ".") continue;
    if (part == "..") {
      if (--depth < 0)
        return absl::InvalidArgumentError(absl::StrCat("climbs out of the mesh's folder; ", kOnlyInside));
      relative = relative.parent_path();
    } else {
      ++depth;
      relative /= std::string(part);
    }
  }
  std::error_code ec;
  const fs::path real = fs::weakly_canonical(folder / relative, ec);
  if (ec) return absl::InvalidArgumentError("cannot be resolved");
  const fs::path inside = real.lexically_relative(folder);
  if (inside.empty() || *inside.begin() == "..")
    return absl::InvalidArgumentError(
        absl::StrCat("leads out of the mesh's folder through a symbolic link; ", kOnlyInside));
  return real;
}

}  // namespace

std::string QuoteUri(absl::string_view uri) {
  std::string shown;
  if (absl::StartsWithIgnoreCase(uri, "data:")) {
    shown = ShortenDataUri(uri);
  } else if (uri.size() > kLongestShownUri) {
    shown = absl::StrCat(uri.substr(0, kLongestShownUri), "... (", uri.size(), " bytes)");
  } else {
    shown = std::string(uri);
  }
  return absl::StrCat("\"", absl::CHexEscape(shown), "\"");
}

GltfFileAccess::GltfFileAccess(const std::string& mesh_path, const LoadOptions& options,
                               const std::vector<GltfUri>& uris)
    : options_(options), uris_(uris) {
  if (options_.self_contained) return;  // no folder: nothing outside the file is read
  std::error_code ec;
  fs::path folder = fs::path(mesh_path).parent_path();
  if (folder.empty()) folder = ".";
  folder_ = fs::canonical(folder, ec);
  if (ec) folder_.clear();  // every external URI is then refused
}

tinygltf::FsCallbacks GltfFileAccess::Callbacks() {
  tinygltf::FsCallbacks callbacks;
  callbacks.FileExists = &GltfFileAccess::FileExists;
  callbacks.ExpandFilePath = &GltfFileAccess::ExpandFilePath;
  callbacks.ReadWholeFile = &GltfFileAccess::ReadWholeFile;
  callbacks.WriteWholeFile = &GltfFileAccess::WriteWholeFile;
  callbacks.user_data = this;
  return callbacks;
}

// tinygltf asks FileExists first and, on "no", tries the process's working folder too; saying
// "yes" without looking leaves the one decision (and the one open) to ReadWholeFile.
bool GltfFileAccess::FileExists(const std::string&, void*) { return true; }

// tinygltf's own version once ran wordexp; a URI is never expanded.
std::string GltfFileAccess::ExpandFilePath(const std::string& path, void*) { return path; }

bool GltfFileAccess::WriteWholeFile(std::string* err, const std::string&,
                                    const std::vector<unsigned char>&, void*) {
  if (err) *err += "the mesh loader writes no files\n";
  return false;
}

const GltfUri* GltfFileAccess::Find(const std::string& decoded) const {
  for (const GltfUri& entry : uris_)
    if (TinygltfDecoded(entry.uri) == decoded) return &entry;
  return nullptr;
}

bool GltfFileAccess::ReadWholeFile(std::vector<unsigned char>* out, std::string* err,
                                   const std::string& path, void* user_data) {
  auto* self = static_cast<GltfFileAccess*>(user_data);
  GltfUri unknown{"uri", path};
  const GltfUri* entry = self->Find(path);
  if (entry == nullptr) entry = &unknown;
  absl::StatusOr<std::vector<unsigned char>> bytes = self->Read(*entry, path);
  if (bytes.ok()) {
    *out = *std::move(bytes);
    return true;
  }
  // A missing image only costs the texture (tinygltf warns); anything refused fails the load.
  const bool fatal = !entry->image || bytes.status().code() != absl::StatusCode::kNotFound;
  if (fatal && self->failure_.ok()) self->failure_ = bytes.status();
  if (err) absl::StrAppend(err, bytes.status().message(), "\n");
  return false;
}

absl::StatusOr<std::vector<unsigned char>> GltfFileAccess::Read(const GltfUri& entry,
                                                                const std::string& decoded) const {
  const std::string what = absl::StrCat(entry.field, " ", QuoteUri(entry.uri));
  if (options_.self_contained)
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": an uploaded mesh must be self-contained (GLB, or data: URIs)"));
  if (folder_.empty())
    return absl::InvalidArgumentError(absl::StrCat(what, ": the mesh's folder cannot be resolved"));
  absl::StatusOr<fs::path> file = FileInFolder(folder_, decoded);
  if (!file.ok()) return absl::InvalidArgumentError(absl::StrCat(what, ": ", file.status().message()));
  // Textures off: one placeholder byte, which the image callback drops, instead of the file.
  if (entry.image && !options_.load_textures) return std::vector<unsigned char>(1, 0);

  std::error_code ec;
  const fs::file_status status = fs::status(*file, ec);
  if (fs::is_directory(status))
    return absl::InvalidArgumentError(absl::StrCat(what, ": is a directory"));
  if (!fs::exists(status))
    return absl::NotFoundError(absl::StrCat(what, ": not found in the mesh's folder"));
  if (!fs::is_regular_file(status))
    return absl::InvalidArgumentError(absl::StrCat(what, ": is not a regular file"));
  if (entry.byte_length >= 0) {
    const uintmax_t size = fs::file_size(*file, ec);
    if (!ec && size != uintmax_t(entry.byte_length))
      return absl::InvalidArgumentError(
          absl::StrCat(what, ": the file is ", size, " bytes, but ",
                       absl::StripSuffix(entry.field, ".uri"), ".byteLength is ",
                       entry.byte_length));
  }
  absl::StatusOr<std::string> bytes = ReadMeshFile(file->string(), options_.max_file_bytes);
  if (!bytes.ok())
    return absl::Status(bytes.status().code(),
                        absl::StrReplaceAll(bytes.status().message(), {{file->string(), what}}));
  return std::vector<unsigned char>(bytes->begin(), bytes->end());
}

}  // namespace pb
