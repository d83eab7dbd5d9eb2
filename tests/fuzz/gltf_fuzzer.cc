// LoadMesh on a glTF file: an input that starts with the GLB magic "glTF" is written as
// mesh.glb, any other as mesh.gltf (JSON; buffers and images as data: URIs).
#include "tests/fuzz/fuzz_support.h"
#include "tests/fuzz/mesh_fuzz.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string input = pb::fuzz::AsString(data, size);
  const bool binary = input.compare(0, 4, "glTF") == 0;
  pb::fuzz::LoadAndCheckMesh(pb::fuzz::WriteScratchFile(binary ? "mesh.glb" : "mesh.gltf", input));
  return 0;
}
