/** @file remote_renderer.h
 *  @brief One edit on a remote renderer process (paintbrush.v1.Renderer), as an EditRenderer;
 *  the client keeps the step so every Render and Apply names it. */
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "common/grpc_security.h"
#include "common/status.h"
#include "renderer/camera.h"
#include "renderer/edit_model.h"
#include "renderer/edit_renderer.h"

namespace pb {

struct RendererClientOptions {
  /// Deadline of Open (mesh load, atlas, field creation, checkpoint load).
  absl::Duration open_timeout = absl::Seconds(120);
  /// Deadline of Render, Apply, Checkpoint and Close.
  absl::Duration timeout = absl::Seconds(60);
  /// Deadline of Export (map baking at full resolution, PNG/EXR/GLB encoding).
  absl::Duration export_timeout = absl::Seconds(300);
  /// Largest message sent or received; match the server's (RendererServerOptions).
  int max_message_bytes = 256 << 20;
  /// CA that verifies the renderer (empty: plaintext), and this client's own certificate and
  /// key for renderers that require mutual TLS. The files are read at each Open.
  TlsOptions tls;
};

/// What Open sends: the EditConfig JSON and, optionally, the mesh file and a checkpoint.
struct RemoteEditSpec {
  std::string edit_id;
  std::string config_json;             // EditConfigToJson
  std::string mesh_bytes;              // empty = the config's mesh spec
  std::string mesh_name;               // with mesh_bytes: ".obj", ".glb" or ".gltf" file name
  std::string checkpoint;              // empty = fresh fields
  std::vector<int> stage_resolutions;  // empty = the config's
  /// Close an edit of the same id that is already open there, instead of ALREADY_EXISTS
  /// (a restarted coordinator re-opening its edits).
  bool replace = false;
};

/// What Open answered about the edit, as an in-process EditModel would report it: the
/// normalized, atlased mesh the fields live on and the model's size.
struct RemoteEditInfo {
  int64_t num_parameters = 0;
  int atlas_charts = 0;
  double atlas_utilization = 0;
  std::string mesh_source;
  int64_t vertices = 0, faces = 0, degenerate_skipped = 0;
  int step = 0;  // optimizer steps taken; kept current by Apply
};

struct RemoteExportOptions {
  int resolution = 1024;
  ExportOptions files;
};

/// Writes Export's files into `out_dir`, each atomically (the names are plain file names).
absl::Status WriteExportedFiles(const std::string& out_dir,
                                const std::map<std::string, std::string>& files);

class RemoteRenderer final : public EditRenderer {
 public:
  /// Opens `spec.edit_id` on the renderer at `target` ("host:port", ...). Errors of every call
  /// carry the server's status code, and a message naming the target, the call and the edit.
  static absl::StatusOr<std::unique_ptr<RemoteRenderer>> Connect(const std::string& target,
                                                                 const RemoteEditSpec& spec,
                                                                 const RendererClientOptions& options);
  ~RemoteRenderer() override;

  absl::StatusOr<BranchImages> Render(const std::vector<Camera>& cameras) override;
  absl::StatusOr<ApplyStats> Apply(const BranchImages& gradients,
                                   const ApplyOptions& options = {}) override;
  absl::StatusOr<std::string> SaveCheckpoint() override;
  /// Opens the edit again from `bytes` (Open with replace), then goes on with it.
  absl::Status LoadCheckpoint(const std::string& bytes) override;
  /// File name -> bytes (localization.exr, texture.png, ..., result.glb).
  absl::StatusOr<std::map<std::string, std::string>> Export(const RemoteExportOptions& options);
  /// Export's files written into `out_dir`.
  absl::Status Export(const std::string& out_dir, int resolution,
                      const ExportOptions& options) override;
  /// Frees the edit on the server; later calls answer NOT_FOUND.
  absl::Status Close();

  const RemoteEditInfo& info() const;
  int step() const override;
  RendererFacts facts() const override;
  int64_t num_parameters() const;
  int atlas_charts() const;

 private:
  struct Impl;
  explicit RemoteRenderer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace pb
