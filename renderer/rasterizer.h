/** @file rasterizer.h
 *  @brief Multi-threaded CPU triangle rasterizer producing per-pixel surface attributes. */
#pragma once

#include <vector>

#include "renderer/camera.h"
#include "renderer/mesh.h"

namespace pb {

/// Per-pixel G-buffer of one view, row 0 at the top. face == -1 marks background.
struct RasterBuffers {
  int width = 0, height = 0;
  std::vector<int> face;      // H*W
  std::vector<float> bary;    // H*W*3, perspective-correct, sum to 1
  std::vector<float> depth;   // H*W, camera-space distance along -z (inf for background)
  std::vector<Vec3> point;    // H*W, world-space surface point
  std::vector<Vec3> normal;   // H*W, camera-space unit face normal facing the camera
  int covered = 0;            // number of pixels with face >= 0
  bool mask(int x, int y) const { return face[size_t(y) * width + x] >= 0; }
};

struct RasterOptions {
  int threads = 0;  // 0 = std::thread::hardware_concurrency()
  bool cull_backfaces = false;  // the authors do not cull
};

/// Rasterizes with pixel centres at (x + 0.5, y + 0.5), nearest-depth wins.
RasterBuffers Rasterize(const Mesh& mesh, const Camera& camera, int width, int height,
                        const RasterOptions& options = {});

}  // namespace pb
