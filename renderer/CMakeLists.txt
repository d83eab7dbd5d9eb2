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
  prior_dataset.cc
)
target_link_libraries(pb_geometry PUBLIC pb_common PRIVATE TinyGLTF::TinyGLTF PkgConfig::STB Threads::Threads)

# Neural half (LibTorch): the three fields, branch renders, Apply, checkpoints, texture export.
add_library(pb_model STATIC
  neural_field.cc
  edit_model.cc
  edit_memory.cc
)
target_link_libraries(pb_model PUBLIC pb_geometry PRIVATE torch OpenEXR::OpenEXR)

# The renderer as a gRPC service holding several edits, and its client (no torch in either:
# the model comes in through edit_model.h).
add_library(pb_renderer_service STATIC
  renderer_service.cc
  renderer_requests.cc
  renderer_metrics.cc
  renderer_client.cc
)
target_link_libraries(pb_renderer_service PUBLIC pb_model pb_coordinator pb_scorer_service pb_proto
  gRPC::grpc++ PRIVATE pb_metrics prometheus-cpp::core)
