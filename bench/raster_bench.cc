// Rasterizer and preview timings. One iteration is one view; the views cycle through four
// sampled training cameras. Args: image size, threads (0 = all cores).
#include <benchmark/benchmark.h>

#include <cstdlib>

#include <cmath>
#include <string>
#include <vector>

#include "common/allocator.h"
#include "renderer/camera.h"
#include "renderer/mesh.h"
#include "renderer/preview.h"
#include "renderer/rasterizer.h"

namespace pb {
namespace {

const std::string kSpotPath = std::string(PB_SHARED_DIR) + "/meshes/spot/spot_triangulated.obj";

// Spot, normalized as the edit pipeline does; an error status when it cannot be loaded.
const absl::StatusOr<Mesh>& Spot() {
  static const absl::StatusOr<Mesh> spot = [] {
    absl::StatusOr<Mesh> mesh = LoadMesh(kSpotPath);
    if (mesh.ok()) NormalizeMesh(*mesh);
    return mesh;
  }();
  return spot;
}

// A UV sphere with about as many faces as Spot (5856), already in the normalized frame.
const Mesh& Sphere() {
  static const Mesh sphere = [] {
    const int rings = 41, segments = 73;
    const float radius = 0.6f, pi = 3.14159265f;
    Mesh mesh;
    for (int j = 0; j <= rings; ++j) {
      for (int i = 0; i < segments; ++i) {
        const float theta = pi * j / rings, phi = 2 * pi * i / segments;
        mesh.positions.push_back({radius * std::sin(theta) * std::cos(phi),
                                  0.25f + radius * std::cos(theta),
                                  radius * std::sin(theta) * std::sin(phi)});
      }
    }
    for (int j = 0; j < rings; ++j) {
      for (int i = 0; i < segments; ++i) {
        const int a = j * segments + i, b = j * segments + (i + 1) % segments;
        if (j > 0) mesh.faces.push_back({a, b, a + segments});
        if (j + 1 < rings) mesh.faces.push_back({b, b + segments, a + segments});
      }
    }
    return mesh;
  }();
  return sphere;
}

const std::vector<Camera>& Views() {
  static const std::vector<Camera> views = SampleCameras(CameraSampling{}, 2024, 4);
  return views;
}

void RunRasterize(benchmark::State& state, const Mesh& mesh) {
  const int size = int(state.range(0));
  RasterOptions options;
  options.threads = int(state.range(1));
  size_t view = 0;
  int64_t covered = 0;
  for (auto _ : state) {
    const RasterBuffers buffers =
        Rasterize(mesh, Views()[view++ % Views().size()], size, size, options);
    covered += buffers.covered;
    benchmark::DoNotOptimize(buffers.face.data());
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["faces"] = double(mesh.num_faces());
  state.counters["covered"] = double(covered) / double(state.iterations());
}

void BM_RasterizeSpot(benchmark::State& state) {
  if (!Spot().ok()) {
    state.SkipWithError(std::string(Spot().status().message()).c_str());
    return;
  }
  RunRasterize(state, *Spot());
}

void BM_RasterizeSphere(benchmark::State& state) { RunRasterize(state, Sphere()); }

void BM_RenderShadedSpot(benchmark::State& state) {
  if (!Spot().ok()) {
    state.SkipWithError(std::string(Spot().status().message()).c_str());
    return;
  }
  const int size = int(state.range(0));
  size_t view = 0;
  for (auto _ : state) {
    const Image image = RenderShaded(*Spot(), Views()[view++ % Views().size()], size);
    benchmark::DoNotOptimize(image.data.data());
  }
  state.SetItemsProcessed(state.iterations());
}

// The floor under Rasterize: allocating and clearing the five output buffers of one view.
void BM_AllocateBuffers(benchmark::State& state) {
  const size_t pixels = size_t(state.range(0)) * size_t(state.range(0));
  for (auto _ : state) {
    RasterBuffers buffers;
    buffers.face.assign(pixels, -1);
    buffers.bary.assign(pixels * 3, 0.f);
    buffers.depth.assign(pixels, 1e30f);
    buffers.point.assign(pixels, Vec3{});
    buffers.normal.assign(pixels, Vec3{});
    benchmark::DoNotOptimize(buffers.face.data());
  }
}

void RasterArgs(benchmark::internal::Benchmark* b) {
  b->ArgNames({"size", "threads"});
  for (int size : {256, 1024})
    for (int threads : {1, 0}) b->Args({size, threads});
  b->Unit(benchmark::kMillisecond)->UseRealTime();
}

BENCHMARK(BM_RasterizeSpot)->Apply(RasterArgs);
BENCHMARK(BM_RasterizeSphere)->Apply(RasterArgs);
BENCHMARK(BM_AllocateBuffers)->Arg(256)->Arg(1024)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_RenderShadedSpot)->Arg(256)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace pb

int main(int argc, char** argv) {
  // As the paintbrush binary: without it every 1024^2 G-buffer is page-faulted in anew.
  if (!std::getenv("PB_DEFAULT_MALLOC")) pb::KeepLargeAllocationsMapped();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
