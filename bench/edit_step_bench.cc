// Time per edit step, split into render (rasterize + field forward + compositing), scoring per
// stage and apply (backward + Adam), at the authors' settings (Fourier fields), the same with
// hash-grid fields and the fast CPU preset; and one field forward+backward in each sampling mode.
//   build/bench/edit_step_bench --benchmark_counters_tabular=true
// Peak memory per configuration needs a process each: bench/field_table.sh.
#include <benchmark/benchmark.h>

#include <cstdlib>

#include "common/allocator.h"
#include "coordinator/edit_loop.h"

namespace pb {
namespace {

const std::string kSpot = std::string(PB_SHARED_DIR) + "/meshes/spot/spot_triangulated.obj";

EditConfig Config(const std::string& preset, SamplingMode sampling) {
  EditConfig c;
  (void)ApplyPreset(preset, c);
  c.mesh = kSpot;
  c.prompt.object = "cow";
  c.prompt.edit = "necklace";
  c.prompt.style = "gold chain";
  c.prompt.prefix = "a";
  c.model.sampling = sampling;
  c.steps = 1000;
  c.lambdas = {{1, 1}, {0.8, 0.8}};  // score both stages every step
  // PB_BENCH_THREADS=N: torch and rasterizer threads (default: every core). On a loaded machine
  // one thread gives comparable numbers; spinning OpenMP workers do not.
  if (const char* t = std::getenv("PB_BENCH_THREADS")) c.model.threads = std::atoi(t);
  return c;
}

void RunSteps(benchmark::State& state, const EditConfig& c) {
  auto stages = CreateLocalStages(c);
  auto loop = EditLoop::Create(c, std::move(stages).value());
  if (!loop.ok()) {
    state.SkipWithError(std::string(loop.status().message()).c_str());
    return;
  }
  (void)(*loop)->Step();  // warm-up
  const EditTimings before = (*loop)->timings();
  const ModelTimings mb = (*loop)->local_model()->timings();
  int steps = 0;
  for (auto _ : state) {
    auto r = (*loop)->Step();
    if (!r.ok()) state.SkipWithError(std::string(r.status().message()).c_str());
    ++steps;
  }
  const EditTimings& t = (*loop)->timings();
  const ModelTimings& mt = (*loop)->local_model()->timings();
  state.counters["raster_s"] = (mt.rasterize - mb.rasterize) / steps;
  state.counters["fwd_s"] = (mt.forward - mb.forward) / steps;
  state.counters["bwd_s"] = (mt.backward - mb.backward) / steps;
  state.counters["adam_s"] = (mt.adam - mb.adam) / steps;
  state.counters["stage1_s"] = (t.stage[0] - before.stage[0]) / steps;
  state.counters["stage2_s"] = (t.stage[1] - before.stage[1]) / steps;
  state.counters["params"] = double((*loop)->local_model()->num_parameters());
  int64_t points = 0;
  for (int v : (*loop)->local_model()->last_coverage()) points += v;
  state.counters["visible_px"] = double(points);
}

void BM_EditStep_Paper_Surface(benchmark::State& s) { RunSteps(s, Config("paper", SamplingMode::kSurface)); }
void BM_EditStep_Paper_Texel(benchmark::State& s) { RunSteps(s, Config("paper", SamplingMode::kTexel)); }
void BM_EditStep_PaperHashGrid_Surface(benchmark::State& s) {
  RunSteps(s, Config("paper-hashgrid", SamplingMode::kSurface));
}
void BM_EditStep_PaperHashGrid_Texel(benchmark::State& s) { RunSteps(s, Config("paper-hashgrid", SamplingMode::kTexel)); }
void BM_EditStep_Fast_Surface(benchmark::State& s) { RunSteps(s, Config("fast", SamplingMode::kSurface)); }
void BM_EditStep_Fast_Texel(benchmark::State& s) { RunSteps(s, Config("fast", SamplingMode::kTexel)); }

// One Render + Backward of the three fields (no scoring) at a given width (Fourier) or with
// hash-grid fields (width 0), per sampling mode.
void FieldStep(benchmark::State& state, SamplingMode sampling) {
  EditConfig c = Config(state.range(0) == 0 ? "paper-hashgrid" : "paper", sampling);
  for (FieldConfig* f : {&c.model.localization, &c.model.texture, &c.model.background})
    if (state.range(0) > 0) f->width = int(state.range(0));
  if (state.range(1) > 0) c.model.threads = int(state.range(1));
  if (state.range(2) > 0)
    for (FieldConfig* f : {&c.model.localization, &c.model.texture, &c.model.background})
      f->hashgrid.log2_table_size = int(state.range(2));
  if (state.range(3) > 0) c.model.chunk_points = int(state.range(3));
  c.model.texture_resolution = 512;
  auto mesh = LoadMesh(kSpot);
  ModelConfig mc = c.model;
  mc.stage_resolutions = {64, 256};
  auto model = EditModel::Create(*mesh, mc);
  if (!model.ok()) {
    state.SkipWithError(std::string(model.status().message()).c_str());
    return;
  }
  const std::vector<Camera> cams = SampleCameras(c.cameras, 1, 4);
  int64_t points = 0;
  for (auto _ : state) {
    auto r = (*model)->Render(cams);
    BranchImages g = *r;
    benchmark::DoNotOptimize((*model)->Backward(g));
    points = 0;
    for (int v : (*model)->last_coverage()) points += v;
  }
  state.counters["visible_px"] = double(points);
  state.counters["params"] = double((*model)->num_parameters());
}
void BM_FieldFwdBwd_Surface(benchmark::State& s) { FieldStep(s, SamplingMode::kSurface); }
void BM_FieldFwdBwd_Texel(benchmark::State& s) { FieldStep(s, SamplingMode::kTexel); }

BENCHMARK(BM_EditStep_Paper_Surface)->Unit(benchmark::kSecond)->Iterations(2);
BENCHMARK(BM_EditStep_Paper_Texel)->Unit(benchmark::kSecond)->Iterations(2);
BENCHMARK(BM_EditStep_PaperHashGrid_Surface)->Unit(benchmark::kMillisecond)->Iterations(5);
BENCHMARK(BM_EditStep_PaperHashGrid_Texel)->Unit(benchmark::kMillisecond)->Iterations(5);
BENCHMARK(BM_EditStep_Fast_Surface)->Unit(benchmark::kMillisecond)->Iterations(10);
BENCHMARK(BM_EditStep_Fast_Texel)->Unit(benchmark::kMillisecond)->Iterations(10);
// Args: width (0 = hash grid), threads (0 = all), hash-grid log2 table size and chunk points
// (0 = the preset's).
BENCHMARK(BM_FieldFwdBwd_Surface)->Args({256, 0, 0, 0})->Args({32, 0, 0, 0})->Args({0, 0, 0, 0})->Args({0, 1, 0, 0})
    ->Args({0, 0, 0, 16384})->Args({0, 0, 14, 0})
    ->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_FieldFwdBwd_Texel)->Args({256, 0, 0, 0})->Args({32, 0, 0, 0})->Args({0, 0, 0, 0})
    ->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
}  // namespace pb

int main(int argc, char** argv) {
  pb::KeepLargeAllocationsMapped();  // as the paintbrush binary does
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
