#include <cstdio>

#include "renderer/mesh.h"
#include "renderer/preview.h"
#include "tools/cli/args.h"
#include "tools/cli/commands.h"

namespace pb::cli {

int PreviewCommand(int argc, char** argv) {
  Args args("preview", "Renders turntable views of a mesh with its own texture into one PNG.");
  args.Value("mesh", "PATH", "OBJ, glTF/GLB file or builtin:NAME", "builtin:creature")
      .Value("out", "PNG", "where to write the contact sheet", "preview.png")
      .Value("views", "N", "number of turntable views", "8")
      .Value("size", "PX", "pixels per view", "256")
      .Value("elevation", "DEG", "camera elevation", "30")
      .Value("before", "PATH", "a second mesh shown in a row above --mesh (before and after an edit)");
  if (absl::Status st = args.Parse(argc, argv); !st.ok()) {
    std::fprintf(stderr, "paintbrush preview: %s\n", std::string(st.message()).c_str());
    return 2;
  }
  if (args.help()) {
    std::printf("%s", args.Usage().c_str());
    return 0;
  }
  auto views = args.GetInt("views"), size = args.GetInt("size");
  auto elevation = args.GetDouble("elevation");
  for (const absl::Status& st : {views.status(), size.status(), elevation.status()})
    if (!st.ok()) {
      std::fprintf(stderr, "paintbrush preview: %s\n", std::string(st.message()).c_str());
      return 2;
    }
  if (*views < 1 || *views > 64 || *size < 16 || *size > 2048) {
    std::fprintf(stderr, "paintbrush preview: --views must be in [1, 64] and --size in [16, 2048]\n");
    return 2;
  }
  absl::StatusOr<Mesh> mesh = LoadMesh(args.Get("mesh"));
  if (!mesh.ok()) {
    std::fprintf(stderr, "paintbrush preview: %s\n", std::string(mesh.status().message()).c_str());
    return 1;
  }
  for (const std::string& w : mesh->warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  NormalizeMesh(*mesh);
  if (args.Has("before")) {
    absl::StatusOr<Mesh> before = LoadMesh(args.Get("before"));
    if (!before.ok()) {
      std::fprintf(stderr, "paintbrush preview: --before: %s\n", std::string(before.status().message()).c_str());
      return 1;
    }
    NormalizeMesh(*before);
    if (absl::Status st = WriteBeforeAfterPreview(*before, *mesh, args.Get("out"), *views, *size, float(*elevation));
        !st.ok()) {
      std::fprintf(stderr, "paintbrush preview: %s\n", std::string(st.message()).c_str());
      return 1;
    }
    std::printf("wrote %s (before: %s, after: %s, %d views each)\n", args.Get("out").c_str(), args.Get("before").c_str(),
                args.Get("mesh").c_str(), *views);
    return 0;
  }
  if (absl::Status st = WriteTurntablePreview(*mesh, args.Get("out"), *views, *size, float(*elevation)); !st.ok()) {
    std::fprintf(stderr, "paintbrush preview: %s\n", std::string(st.message()).c_str());
    return 1;
  }
  std::printf("wrote %s (%d views of %s: %zu vertices, %d faces)\n", args.Get("out").c_str(), *views,
              args.Get("mesh").c_str(), mesh->positions.size(), mesh->num_faces());
  return 0;
}

}  // namespace pb::cli
