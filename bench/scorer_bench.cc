// The scorer service on loopback: requests/s and latency (p50/p99) for 1, 4 and 16 concurrent
// clients, with and without dynamic batching, and the per-request cost of gRPC against calling
// the same stage in-process (BM_InProcess vs BM_OverGrpc/clients:1/queue_delay_us:-1).
// queue_delay_us -1 is no batching, 0 batches what is queued, 2000 is the CLI's default.
//
//   scorer_bench [--backend=TYPE] [--stage=N] [--resolution=R] [--lower-resolution=r]
//                [--views=V] [--param=KEY=VALUE ...] [Google Benchmark flags]
//
// The backend is any CreateStage type (default `gaussian`), e.g. the TorchScript stand-in:
//   scorer_bench --backend=torchscript --param=model=DIR/stage1   (tools/make_standin_models.py)
// or the committed tiny prior's stage 2 as an edit step calls it (4 views x 3 branches):
//   scorer_bench --backend=tiny --stage=2 --resolution=64 --lower-resolution=16 --views=12
// Mocks score requests one by one, so batching can only add queueing there; a backend with a
// batched forward pass (torchscript) is what it is for.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/allocator.h"
#include "common/rng.h"
#include "scorer/cascade_stage.h"
#include "scorer/scorer_client.h"
#include "scorer/scorer_server.h"
#include "scorer/tiny_stage.h"
#include "scorer/torchscript_stage.h"

namespace pb {
namespace {

constexpr int kRequestsPerClient = 4;  // per benchmark iteration

struct BenchConfig {
  StageConfig stage;
  int views = 1;
};

BenchConfig& Config() {
  static auto* config = new BenchConfig();
  return *config;
}

// Takes this benchmark's own flags out of argv; false (with a message) on a bad one.
bool ParseFlags(int& argc, char** argv) {
  BenchConfig& config = Config();
  config.stage.type = "gaussian";
  bool resolution_given = false, lower_given = false;
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const size_t eq = arg.find('=');
    const std::string name = arg.substr(0, eq),
                      value = eq == std::string::npos ? "" : arg.substr(eq + 1);
    int number = 0;
    const bool is_int = absl::SimpleAtoi(value, &number);
    if (name == "--backend") {
      config.stage.type = value;
    } else if (name == "--param" && value.find('=') != std::string::npos) {
      config.stage.params[value.substr(0, value.find('='))] = value.substr(value.find('=') + 1);
    } else if (name == "--stage" && is_int) {
      config.stage.stage = number;
    } else if (name == "--resolution" && is_int) {
      config.stage.resolution = number;
      resolution_given = true;
    } else if (name == "--lower-resolution" && is_int) {
      config.stage.lower_resolution = number;
      lower_given = true;
    } else if (name == "--views" && is_int && number >= 1) {
      config.views = number;
    } else if (name == "--backend" || name == "--param" || name == "--stage" ||
               name == "--resolution" || name == "--lower-resolution" || name == "--views") {
      std::fprintf(stderr, "scorer_bench: bad value in %s\n", arg.c_str());
      return false;
    } else {
      argv[kept++] = argv[i];
    }
  }
  argc = kept;
  // DeepFloyd IF's layout, as `paintbrush scorer`.
  if (!resolution_given) config.stage.resolution = config.stage.stage == 1 ? 64 : 256;
  if (!lower_given) config.stage.lower_resolution = config.stage.stage == 1 ? 0 : 64;
  return true;
}

std::unique_ptr<CascadeStage> MakeBenchStage() {
  absl::StatusOr<std::unique_ptr<CascadeStage>> stage = CreateStage(Config().stage);
  if (!stage.ok()) {
    std::fprintf(stderr, "scorer_bench: %s\n", std::string(stage.status().message()).c_str());
    std::exit(2);
  }
  return std::move(*stage);
}

// Renders-like input: a smooth pattern in [0,1].
ScoreRequest BenchRequest(const StageInfo& info, uint64_t seed) {
  const int views = Config().views;
  ScoreRequest request;
  request.stage = info.stage;
  request.images = ImageBatch(views, 3, info.resolution, info.resolution);
  for (size_t i = 0; i < request.images.data.size(); ++i) {
    request.images.data[i] = float(UnitUniform(SplitMix64(seed + i)));
  }
  if (info.stage > 1) {
    request.lower_images = ImageBatch(views, 3, info.lower_resolution, info.lower_resolution, 0.5f);
  }
  request.prompt = "a gray cow with gold chain necklace";
  for (int v = 0; v < views; ++v) {
    request.t.push_back(100 + int(SplitMix64(seed + v) % 800));
    if (info.stage > 1) request.s.push_back(100 + int(SplitMix64(seed + 7 * v) % 800));
    request.noise_seeds.push_back(seed * 31 + v);
  }
  return request;
}

// Sum of the series of `name` in Prometheus text (one stage label here).
double MetricSum(const std::string& text, const std::string& name) {
  double total = 0;
  size_t at = 0;
  while ((at = text.find("\n" + name + "{", at)) != std::string::npos) {
    const size_t end = text.find('\n', at + 1);
    const size_t space = text.rfind(' ', end);
    double value = 0;
    if (absl::SimpleAtod(text.substr(space + 1, end - space - 1), &value)) total += value;
    at = end;
  }
  return total;
}

// Mean seconds per request of a duration histogram between two scrapes.
double MeanMs(const std::string& before, const std::string& after, const std::string& name) {
  const double count = MetricSum(after, name + "_count") - MetricSum(before, name + "_count");
  const double sum = MetricSum(after, name + "_sum") - MetricSum(before, name + "_sum");
  return count > 0 ? 1000 * sum / count : 0;
}

double Percentile(std::vector<double>& values, double p) {
  if (values.empty()) return 0;
  const size_t k = std::min(values.size() - 1, size_t(p * double(values.size())));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

void BM_InProcess(benchmark::State& state) {
  std::unique_ptr<CascadeStage> stage = MakeBenchStage();
  const ScoreRequest request = BenchRequest(stage->info(), 1);
  for (auto _ : state) {
    absl::StatusOr<ImageBatch> residuals = stage->Score(request);
    if (!residuals.ok()) state.SkipWithError(std::string(residuals.status().message()).c_str());
    benchmark::DoNotOptimize(residuals);
  }
  state.SetItemsProcessed(state.iterations());
}

// One server per batching mode, kept across the framework's repeated calls.
struct Served {
  std::unique_ptr<ScorerServer> server;
  std::string target;
};

// queue_delay_us < 0: no batching (one request per forward pass); otherwise batches up to the
// backend's max_batch, waiting at most that long for company (0: take what is queued).
Served& ServerFor(int64_t queue_delay_us) {
  static std::map<int64_t, Served>* servers = new std::map<int64_t, Served>();
  Served& served = (*servers)[queue_delay_us];
  if (served.server != nullptr) return served;
  ScorerServerOptions options;
  options.stage = Config().stage.stage;
  options.batching = queue_delay_us >= 0
                         ? BatcherOptions{0, absl::Microseconds(queue_delay_us), 1024}
                         : BatcherOptions{Config().views, absl::ZeroDuration(), 1024};
  served.server = std::make_unique<ScorerServer>(MakeBenchStage());
  absl::StatusOr<int> port = served.server->Start("127.0.0.1:0", options);
  absl::Status ready = port.ok() ? served.server->WaitUntilReady() : port.status();
  if (!ready.ok()) {
    std::fprintf(stderr, "scorer_bench: %s\n", std::string(ready.message()).c_str());
    std::exit(2);
  }
  served.target = absl::StrCat("127.0.0.1:", *port);
  return served;
}

void BM_OverGrpc(benchmark::State& state) {
  const int clients = int(state.range(0));
  Served& served = ServerFor(state.range(1));
  std::vector<std::unique_ptr<CascadeStage>> stubs;
  for (int c = 0; c < clients; ++c) {
    absl::StatusOr<std::unique_ptr<CascadeStage>> stub = ConnectScorer(served.target, {});
    if (!stub.ok()) {
      state.SkipWithError(std::string(stub.status().message()).c_str());
      return;
    }
    stubs.push_back(std::move(*stub));
  }
  std::vector<ScoreRequest> requests;
  for (int c = 0; c < clients; ++c) requests.push_back(BenchRequest(stubs[c]->info(), c + 1));

  std::vector<double> latencies_ms;
  std::mutex mutex;
  bool failed = false;
  const std::string before = served.server->metrics().Text();
  for (auto _ : state) {
    std::vector<std::thread> threads;
    for (int c = 0; c < clients; ++c) {
      threads.emplace_back([&, c] {
        std::vector<double> mine;
        bool ok = true;
        for (int r = 0; r < kRequestsPerClient; ++r) {
          const absl::Time start = absl::Now();
          ok = ok && stubs[c]->Score(requests[c]).ok();
          mine.push_back(absl::ToDoubleMilliseconds(absl::Now() - start));
        }
        std::lock_guard<std::mutex> lock(mutex);
        latencies_ms.insert(latencies_ms.end(), mine.begin(), mine.end());
        failed = failed || !ok;
      });
    }
    for (std::thread& t : threads) t.join();
  }
  if (failed) state.SkipWithError("a Score call failed");
  state.SetItemsProcessed(state.iterations() * clients * kRequestsPerClient);
  state.counters["p50_ms"] = Percentile(latencies_ms, 0.50);
  state.counters["p99_ms"] = Percentile(latencies_ms, 0.99);
  // Where the time goes, from the server's own histograms.
  const std::string after = served.server->metrics().Text();
  state.counters["queue_ms"] = MeanMs(before, after, "paintbrush_scorer_queue_duration_seconds");
  state.counters["compute_ms"] =
      MeanMs(before, after, "paintbrush_scorer_compute_duration_seconds");
  const double batches = MetricSum(after, "paintbrush_scorer_batch_size_count") -
                         MetricSum(before, "paintbrush_scorer_batch_size_count");
  const double views = MetricSum(after, "paintbrush_scorer_batch_size_sum") -
                       MetricSum(before, "paintbrush_scorer_batch_size_sum");
  state.counters["views_per_pass"] = batches > 0 ? views / batches : 0;
}

BENCHMARK(BM_InProcess)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_OverGrpc)
    ->ArgNames({"clients", "queue_delay_us"})
    ->ArgsProduct({{1, 4, 16}, {-1, 0, 2000}})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace pb

int main(int argc, char** argv) {
  pb::KeepLargeAllocationsMapped();  // as the CLI does: tensors are reallocated every call
  pb::RegisterTorchScriptBackend();
  pb::RegisterTinyBackend();
  if (!pb::ParseFlags(argc, argv)) return 2;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 2;
  std::printf("backend %s, stage %d, %d^2, %d view(s) per request\n",
              pb::Config().stage.type.c_str(), pb::Config().stage.stage,
              pb::Config().stage.resolution, pb::Config().views);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
