# Geometry half of the renderer (no torch): meshes, atlas, texel map, cameras, rasterizer, export.
add_library(pb_geometry STATIC
  mesh.cc
  obj_loader.cc
  gltf_loader.cc
  gltf_document.cc
  gltf_files.cc
  gltf_compression.cc
  builtin_meshes.cc
  uv_atlas.cc
  atlas_packing.cc
  texel_map.cc
  camera.cc
  rasterizer.cc
  preview.cc
  glb_writer.cc
  texture_export.cc
)
# Debian's libdraco also holds its own, different tinygltf and stb_image (its glTF I/O, which
# the decoder does not use), and exports them: a link that takes them (an stb symbol is
# enough) binds tinygltf calls to a class of another layout, and every glTF load corrupts
# memory. So the executables link a copy of libdraco.a without those members; should the
# decoder ever need them, the link fails instead.
set(pb_draco_archive ${CMAKE_CURRENT_BINARY_DIR}/libpb_draco_codec.a)
add_custom_command(OUTPUT ${pb_draco_archive}
  COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:draco::draco_static> ${pb_draco_archive}
  COMMAND ${CMAKE_AR} d ${pb_draco_archive} tiny_gltf_utils.cc.o gltf_decoder.cc.o
    gltf_encoder.cc.o mesh_io.cc.o scene_io.cc.o
  DEPENDS $<TARGET_FILE:draco::draco_static>
  COMMENT "libdraco.a without its tinygltf and stb_image"
  VERBATIM)
add_custom_target(pb_draco_codec_archive DEPENDS ${pb_draco_archive})
add_library(pb_draco_codec STATIC IMPORTED GLOBAL)
set_target_properties(pb_draco_codec PROPERTIES IMPORTED_LOCATION ${pb_draco_archive})
add_dependencies(pb_geometry pb_draco_codec_archive)
target_link_libraries(pb_geometry PUBLIC pb_common PRIVATE TinyGLTF::TinyGLTF PkgConfig::STB Threads::Threads
  nlohmann_json::nlohmann_json meshoptimizer::meshoptimizer pb_draco_codec)

# Neural half (LibTorch): the three fields, branch renders, Apply, checkpoints, texture export.
add_library(pb_model STATIC
  neural_field.cc
  hash_grid.cc
  hash_grid_layout.cc
  edit_model.cc
  edit_memory.cc
  edit_renderer.cc
)
target_link_libraries(pb_model PUBLIC pb_geometry PRIVATE torch OpenEXR::OpenEXR)

# The renderer as a gRPC service holding several edits, and its client (no torch in either:
# the model comes in through edit_model.h). Only common/ and proto/ below it: the config's
# schema comes in as a ModelSpecDecoder.
add_library(pb_renderer_service STATIC
  renderer_main.cc
  renderer_server.cc
  renderer_requests.cc
  renderer_metrics.cc
  remote_renderer.cc
)
target_link_libraries(pb_renderer_service PUBLIC pb_model pb_proto pb_tensor_codec pb_grpc_server
  gRPC::grpc++ PRIVATE pb_metrics prometheus-cpp::core)
