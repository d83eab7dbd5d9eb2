#include "common/metrics_endpoint.h"

#include <prometheus/collectable.h>
#include <prometheus/exposer.h>
#include <prometheus/gauge.h>
#include <prometheus/metric_family.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>
#include <sys/resource.h>
#include <unistd.h>

#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"

#ifndef PB_VERSION
#define PB_VERSION "unknown"
#endif
#ifndef PB_GIT_SHA
#define PB_GIT_SHA "unknown"
#endif

namespace pb {
namespace {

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

// One per process: the Exposer keeps only a weak pointer, and the boot time is read once.
const std::shared_ptr<ProcessCollector>& Process() {
  static const auto* process = new std::shared_ptr<ProcessCollector>(new ProcessCollector);
  return *process;
}

}  // namespace

struct MetricsEndpoint::Impl {
  std::mutex mutex;
  std::unique_ptr<prometheus::Exposer> exposer;
  std::shared_ptr<prometheus::Registry> registry;  // kept alive while served
};

MetricsEndpoint::MetricsEndpoint() : impl_(std::make_unique<Impl>()) {}

MetricsEndpoint::~MetricsEndpoint() { Stop(); }

absl::StatusOr<int> MetricsEndpoint::Expose(const std::string& address,
                                            std::shared_ptr<prometheus::Registry> registry) {
  if (registry == nullptr) return absl::InvalidArgumentError("metrics: no registry to serve");
  std::lock_guard<std::mutex> lock(impl_->mutex);
  if (impl_->exposer != nullptr) return absl::FailedPreconditionError("metrics: already exposed");
  // civetweb reports a bind failure by throwing from the Exposer's constructor.
  try {
    impl_->exposer = std::make_unique<prometheus::Exposer>(address, /*num_threads=*/2);
  } catch (const std::exception& e) {
    return absl::UnavailableError(
        absl::StrCat("metrics: cannot serve on ", address, ": ", e.what()));
  }
  const std::vector<int> ports = impl_->exposer->GetListeningPorts();
  if (ports.empty()) {
    impl_->exposer.reset();
    return absl::InternalError(absl::StrCat("metrics: no port bound on ", address));
  }
  impl_->registry = std::move(registry);
  impl_->exposer->RegisterCollectable(impl_->registry);
  impl_->exposer->RegisterCollectable(Process());
  return ports.front();
}

void MetricsEndpoint::Stop() {
  std::unique_ptr<prometheus::Exposer> exposer;
  std::shared_ptr<prometheus::Registry> registry;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    exposer = std::move(impl_->exposer);
    registry = std::move(impl_->registry);
  }
  // Joined here, outside the lock, before the registry may go.
  exposer.reset();
}

std::string MetricsText(const prometheus::Registry& registry) {
  std::vector<prometheus::MetricFamily> families = registry.Collect();
  for (prometheus::MetricFamily& family : Process()->Collect()) {
    families.push_back(std::move(family));
  }
  return prometheus::TextSerializer().Serialize(families);
}

void RegisterBuildInfo(prometheus::Registry& registry) {
  prometheus::BuildGauge()
      .Name("paintbrush_build_info")
      .Help("Build of this binary; the value is always 1.")
      .Register(registry)
      .Add({{"version", PB_VERSION}, {"git_sha", PB_GIT_SHA}})
      .Set(1);
}

}  // namespace pb
