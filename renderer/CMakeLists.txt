# Geometry half of the renderer (no torch): meshes, atlas, texel map, cameras, rasterizer, export.
add_library(pb_geometry STATIC
  mesh.cc
  obj_loader.cc
  gltf_loader.cc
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
target_link_libraries(pb_geometry PUBLIC pb_common PRIVATE TinyGLTF::TinyGLTF PkgConfig::STB Threads::Threads)

# Neural half (LibTorch): the three fields, branch renders, Apply, checkpoints, texture export.
add_library(pb_model STATIC
  neural_field.cc
  edit_model.cc
)
target_link_libraries(pb_model PUBLIC pb_geometry PRIVATE torch OpenEXR::OpenEXR)

# The renderer as a gRPC service holding several edits, and its client (no torch in either:
# the model comes in through edit_model.h).
add_library(pb_renderer_service STATIC
  renderer_service.cc
  renderer_metrics.cc
  renderer_client.cc
)
target_link_libraries(pb_renderer_service PUBLIC pb_model pb_coordinator pb_scorer_service pb_proto
  gRPC::grpc++ PRIVATE prometheus-cpp::pull prometheus-cpp::core)
# paintbrush_build_info{version,git_sha}, as the scorer's (the sha is the one at configure time).
execute_process(COMMAND git rev-parse --short=12 HEAD
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
  OUTPUT_VARIABLE pb_renderer_git_sha OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT pb_renderer_git_sha)
  set(pb_renderer_git_sha unknown)
endif()
set_source_files_properties(renderer_metrics.cc PROPERTIES COMPILE_DEFINITIONS
  "PB_VERSION=\"${PROJECT_VERSION}\";PB_GIT_SHA=\"${pb_renderer_git_sha}\"")
