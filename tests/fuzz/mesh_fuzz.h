/** @file mesh_fuzz.h
 *  @brief The check both mesh harnesses make: LoadMesh on a file either fails with one of the
 *  loaders' documented codes (mesh_loaders.h) or returns a mesh that satisfies ValidateMesh and
 *  whose base colour is RGB(A) with the data its size needs. */
#pragma once

#include <string>

#include "renderer/mesh.h"
#include "tests/fuzz/fuzz_support.h"

namespace pb::fuzz {

inline void LoadAndCheckMesh(const std::string& path) {
  LoadOptions options;
  options.max_faces = 200'000;  // a small input may still ask for many faces (glTF counts)
  const absl::StatusOr<Mesh> mesh = LoadMesh(path, options);
  if (!mesh.ok()) {
    const absl::StatusCode code = mesh.status().code();
    Require(code == absl::StatusCode::kInvalidArgument || code == absl::StatusCode::kResourceExhausted ||
                code == absl::StatusCode::kNotFound,
            "LoadMesh failed with a code other than InvalidArgument, ResourceExhausted or NotFound");
    Require(!mesh.status().message().empty(), "LoadMesh failed without a message");
    return;
  }
  Require(ValidateMesh(*mesh).ok(), "LoadMesh returned a mesh that ValidateMesh refuses");
  if (mesh->base_color.has_value()) {
    const Image& image = *mesh->base_color;
    Require(image.channels == 3 || image.channels == 4, "base_color is not RGB or RGBA");
    Require(image.data.size() == size_t(image.width) * image.height * image.channels,
            "base_color data does not match its size");
  }
}

}  // namespace pb::fuzz
