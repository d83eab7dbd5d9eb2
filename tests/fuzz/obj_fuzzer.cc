// LoadMesh on an OBJ file. A line "#mtl" splits the input: what follows is written next to the
// OBJ as mesh.mtl, which an "mtllib mesh.mtl" line before it loads.
#include "tests/fuzz/fuzz_support.h"
#include "tests/fuzz/mesh_fuzz.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string input = pb::fuzz::AsString(data, size);
  const std::string marker = "\n#mtl\n";
  const size_t split = input.find(marker);
  const std::string obj = split == std::string::npos ? input : input.substr(0, split);
  const std::string mtl = split == std::string::npos ? "" : input.substr(split + marker.size());
  pb::fuzz::WriteScratchFile("mesh.mtl", mtl);
  pb::fuzz::LoadAndCheckMesh(pb::fuzz::WriteScratchFile("mesh.obj", obj));
  return 0;
}
