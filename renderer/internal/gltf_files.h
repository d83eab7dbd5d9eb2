/** @file gltf_files.h
 *  @brief The external files a glTF may make the loader read (internal to the glTF loader).
 *
 *  tinygltf reads a buffer's or image's non-data: URI through its file-system callbacks; these
 *  callbacks are the one place where such a read happens. An uploaded mesh
 *  (LoadOptions::self_contained) has every such URI refused before anything is touched on
 *  disk. Otherwise a URI must name a regular file inside the mesh file's folder: absolute
 *  paths, URI schemes (file:, http:, ...), ".." that climbs out and symbolic links that lead
 *  out are refused. Messages name the field and the URI as written, never a resolved path. */
#pragma once

#include <tiny_gltf.h>

#include <filesystem>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "common/status.h"
#include "renderer/internal/gltf_document.h"
#include "renderer/mesh.h"

namespace pb {

/// Quotes a URI for a message: C-escaped, long ones and data: URIs cut short.
std::string QuoteUri(absl::string_view uri);

/// One load's file-system callbacks for tinygltf.
class GltfFileAccess {
 public:
  /// `uris` (the document's, which must outlive this) name the fields in messages.
  GltfFileAccess(const std::string& mesh_path, const LoadOptions& options,
                 const std::vector<GltfUri>& uris);
  GltfFileAccess(const GltfFileAccess&) = delete;
  GltfFileAccess& operator=(const GltfFileAccess&) = delete;

  /// Hand these to TinyGLTF::SetFsCallbacks, and an empty base_dir to the Load call, so that
  /// the callbacks see each URI exactly as tinygltf decoded it.
  tinygltf::FsCallbacks Callbacks();

  /// The first refused URI, or unreadable buffer; OK when none. It fails the load even where
  /// tinygltf carried on.
  const absl::Status& failure() const { return failure_; }

 private:
  static bool FileExists(const std::string& path, void* self);
  static std::string ExpandFilePath(const std::string& path, void* self);
  static bool ReadWholeFile(std::vector<unsigned char>* out, std::string* err,
                            const std::string& path, void* self);
  static bool WriteWholeFile(std::string* err, const std::string& path,
                             const std::vector<unsigned char>& contents, void* self);

  absl::StatusOr<std::vector<unsigned char>> Read(const GltfUri& entry,
                                                  const std::string& decoded) const;
  const GltfUri* Find(const std::string& decoded) const;

  const LoadOptions options_;
  std::filesystem::path folder_;  // the mesh file's folder, canonical
  const std::vector<GltfUri>& uris_;
  absl::Status failure_;
};

}  // namespace pb
