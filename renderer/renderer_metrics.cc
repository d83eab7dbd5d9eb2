#include "renderer/renderer_metrics.h"

#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/metric_family.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>
#include <sys/resource.h>
#include <unistd.h>

#include <array>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>
#include <system_error>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

#ifndef PB_VERSION
#define PB_VERSION "unknown"
#endif
#ifndef PB_GIT_SHA
#define PB_GIT_SHA "unknown"
#endif

namespace pb {
namespace {

// absl status codes 0..16 are the gRPC codes; anything else is reported as UNKNOWN.
constexpr int kNumCodes = 17;

constexpr std::array<const char*, kNumRendererMethods> kMethodNames = {
    "Open", "Render", "Apply", "Checkpoint", "Export", "Close"};

// From a Checkpoint of a tiny model (~1 ms) to an Open or Export of a large mesh on CPU.
const prometheus::Histogram::BucketBoundaries& DurationBuckets() {
  static const auto* buckets = new prometheus::Histogram::BucketBoundaries{
      0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300};
  return *buckets;
}

prometheus::MetricFamily GaugeFamily(const char* name, const char* help, double value) {
  prometheus::MetricFamily family{name, help, prometheus::MetricType::Gauge, {}};
  family.metric.emplace_back().gauge.value = value;
  return family;
}

// The fields of /proc/self/stat after the command name (which may hold spaces and parens);
// fields()[0] is field 3 of proc(5), the state.
std::vector<std::string> ProcStatFields() {
  std::ifstream in("/proc/self/stat");
  const std::string line((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t paren = line.rfind(')');
  if (paren == std::string::npos) return {};
  return absl::StrSplit(line.substr(paren + 1), ' ', absl::SkipEmpty());
}

// Seconds since the epoch at boot, from /proc/stat's btime line; 0 when unknown.
double BootTimeSeconds() {
  std::ifstream in("/proc/stat");
  std::string line;
  while (std::getline(in, line)) {
    absl::string_view rest = line;
    double seconds = 0;
    if (absl::ConsumePrefix(&rest, "btime ") && absl::SimpleAtod(rest, &seconds)) return seconds;
  }
  return 0;
}

// The process_* metrics every Prometheus client library exports, read from /proc at scrape
// time (prometheus-cpp has none); a family that cannot be read is left out.
class ProcessCollector final : public prometheus::Collectable {
 public:
  std::vector<prometheus::MetricFamily> Collect() const override {
    std::vector<prometheus::MetricFamily> families;
    const std::vector<std::string> stat = ProcStatFields();
    const double ticks = double(sysconf(_SC_CLK_TCK));
    const double page = double(sysconf(_SC_PAGESIZE));
    auto field = [&](int proc_field, double* value) {
      const size_t index = size_t(proc_field - 3);
      return index < stat.size() && absl::SimpleAtod(stat[index], value);
    };
    double utime = 0, stime = 0, start = 0, vsize = 0, rss = 0;
    if (ticks > 0 && field(14, &utime) && field(15, &stime)) {
      prometheus::MetricFamily cpu{"process_cpu_seconds_total",
                                   "User and system CPU time spent, in seconds.",
                                   prometheus::MetricType::Counter,
                                   {}};
      cpu.metric.emplace_back().counter.value = (utime + stime) / ticks;
      families.push_back(std::move(cpu));
    }
    if (field(23, &vsize)) {
      families.push_back(
          GaugeFamily("process_virtual_memory_bytes", "Virtual memory size in bytes.", vsize));
    }
    if (page > 0 && field(24, &rss)) {
      families.push_back(GaugeFamily("process_resident_memory_bytes",
                                     "Resident memory size in bytes.", rss * page));
    }
    if (ticks > 0 && boot_time_ > 0 && field(22, &start)) {
      families.push_back(GaugeFamily("process_start_time_seconds",
                                     "Start time of the process since unix epoch in seconds.",
                                     boot_time_ + start / ticks));
    }
    std::error_code error;
    std::filesystem::directory_iterator fds("/proc/self/fd", error);
    if (!error) {
      const auto open = std::distance(fds, std::filesystem::directory_iterator());
      families.push_back(
          GaugeFamily("process_open_fds", "Number of open file descriptors.", double(open)));
    }
    rlimit limit{};
    if (getrlimit(RLIMIT_NOFILE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY) {
      families.push_back(GaugeFamily("process_max_fds", "Maximum number of open file descriptors.",
                                     double(limit.rlim_cur)));
    }
    return families;
  }

 private:
  const double boot_time_ = BootTimeSeconds();
};

}  // namespace

const char* RendererMethodName(RendererMethod method) {
  const int index = int(method);
  return index >= 0 && index < kNumRendererMethods ? kMethodNames[size_t(index)] : "unknown";
}

bool ParseRendererMethod(absl::string_view path, RendererMethod* method) {
  if (!absl::ConsumePrefix(&path, "/paintbrush.v1.Renderer/")) return false;
  for (int i = 0; i < kNumRendererMethods; ++i) {
    if (path == kMethodNames[size_t(i)]) {
      *method = RendererMethod(i);
      return true;
    }
  }
  return false;
}

struct RendererMetrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  std::shared_ptr<ProcessCollector> process = std::make_shared<ProcessCollector>();
  std::array<std::array<prometheus::Counter*, kNumCodes>, kNumRendererMethods> requests{};
  std::array<prometheus::Histogram*, kNumRendererMethods> durations{};
  prometheus::Gauge* in_flight = nullptr;
  prometheus::Gauge* edits = nullptr;
  prometheus::Gauge* charged = nullptr;
  std::mutex exposer_mutex;
  std::unique_ptr<prometheus::Exposer> exposer;
};

RendererMetrics::RendererMetrics(int64_t memory_budget_bytes) : impl_(std::make_unique<Impl>()) {
  prometheus::Registry& registry = *impl_->registry;
  auto& requests = prometheus::BuildCounter()
                       .Name("paintbrush_renderer_requests_total")
                       .Help("Renderer calls answered, by method and gRPC status code.")
                       .Register(registry);
  auto& durations = prometheus::BuildHistogram()
                        .Name("paintbrush_renderer_request_duration_seconds")
                        .Help("Renderer calls from arrival to the answer sent, by method.")
                        .Register(registry);
  // Every series exists up front, so rate() over an error code is 0 rather than absent.
  for (int m = 0; m < kNumRendererMethods; ++m) {
    const std::string method = kMethodNames[size_t(m)];
    for (int code = 0; code < kNumCodes; ++code) {
      impl_->requests[size_t(m)][size_t(code)] = &requests.Add(
          {{"method", method}, {"code", absl::StatusCodeToString(absl::StatusCode(code))}});
    }
    impl_->durations[size_t(m)] = &durations.Add({{"method", method}}, DurationBuckets());
  }
  const auto gauge = [&](const char* name, const char* help) {
    return &prometheus::BuildGauge().Name(name).Help(help).Register(registry).Add({});
  };
  impl_->in_flight = gauge("paintbrush_renderer_in_flight_requests",
                           "Renderer calls arrived and not yet answered.");
  impl_->edits = gauge("paintbrush_renderer_edits", "Edits open on this renderer.");
  impl_->charged = gauge("paintbrush_renderer_memory_charged_bytes",
                         "Estimated memory of the open edits, charged against the budget.");
  gauge("paintbrush_renderer_memory_budget_bytes",
        "Estimated memory all open edits may take together.")
      ->Set(double(memory_budget_bytes));
  prometheus::BuildGauge()
      .Name("paintbrush_build_info")
      .Help("Build of this binary; the value is always 1.")
      .Register(registry)
      .Add({{"version", PB_VERSION}, {"git_sha", PB_GIT_SHA}})
      .Set(1);
}

RendererMetrics::~RendererMetrics() { StopExposer(); }

absl::StatusOr<int> RendererMetrics::Expose(const std::string& address) {
  std::lock_guard<std::mutex> lock(impl_->exposer_mutex);
  if (impl_->exposer != nullptr) {
    return absl::FailedPreconditionError("metrics: already exposed");
  }
  // civetweb reports a bind failure by throwing from the Exposer's constructor.
  try {
    impl_->exposer = std::make_unique<prometheus::Exposer>(address, /*num_threads=*/2);
  } catch (const std::exception& e) {
    return absl::UnavailableError(
        absl::StrCat("metrics: cannot serve on ", address, ": ", e.what()));
  }
  impl_->exposer->RegisterCollectable(impl_->registry);
  impl_->exposer->RegisterCollectable(impl_->process);
  const std::vector<int> ports = impl_->exposer->GetListeningPorts();
  if (ports.empty()) {
    impl_->exposer.reset();
    return absl::InternalError(absl::StrCat("metrics: no port bound on ", address));
  }
  return ports.front();
}

void RendererMetrics::StopExposer() {
  std::unique_ptr<prometheus::Exposer> exposer;
  {
    std::lock_guard<std::mutex> lock(impl_->exposer_mutex);
    exposer = std::move(impl_->exposer);
  }
}

void RendererMetrics::RecordRequest(RendererMethod method, absl::StatusCode code,
                                    absl::Duration duration) {
  const int m = int(method);
  if (m < 0 || m >= kNumRendererMethods) return;
  const int c =
      int(code) >= 0 && int(code) < kNumCodes ? int(code) : int(absl::StatusCode::kUnknown);
  impl_->requests[size_t(m)][size_t(c)]->Increment();
  impl_->durations[size_t(m)]->Observe(absl::ToDoubleSeconds(duration));
}

void RendererMetrics::AddInFlight(int delta) { impl_->in_flight->Increment(delta); }

void RendererMetrics::SetEdits(int edits, int64_t charged_bytes) {
  impl_->edits->Set(edits);
  impl_->charged->Set(double(charged_bytes));
}

std::string RendererMetrics::Text() const {
  std::vector<prometheus::MetricFamily> families = impl_->registry->Collect();
  for (prometheus::MetricFamily& family : impl_->process->Collect()) {
    families.push_back(std::move(family));
  }
  return prometheus::TextSerializer().Serialize(families);
}

}  // namespace pb
