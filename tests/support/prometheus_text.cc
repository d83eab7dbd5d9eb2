#include "tests/support/prometheus_text.h"

#include <algorithm>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/time/clock.h"
#include "tests/support/loopback.h"

namespace pb::test_support {
namespace {

// One sample line of the text format: `name{k="v",...} value`; false for comments and
// anything it cannot read.
bool ParseSample(absl::string_view line, std::string* name,
                 std::map<std::string, std::string>* labels, double* value) {
  if (line.empty() || line[0] == '#') return false;
  const size_t end = line.find_first_of("{ ");
  if (end == absl::string_view::npos) return false;
  *name = std::string(line.substr(0, end));
  labels->clear();
  size_t i = end;
  if (line[i] == '{') {
    ++i;
    while (i < line.size() && line[i] != '}') {
      const size_t eq = line.find("=\"", i);
      if (eq == absl::string_view::npos) return false;
      const std::string key(line.substr(i, eq - i));
      std::string text;
      for (i = eq + 2; i < line.size() && line[i] != '"'; ++i) {
        if (line[i] == '\\' && i + 1 < line.size()) ++i;
        text.push_back(line[i]);
      }
      (*labels)[key] = text;
      ++i;  // the closing quote
      if (i < line.size() && line[i] == ',') ++i;
    }
    ++i;  // the closing brace
  }
  const std::vector<absl::string_view> rest =
      absl::StrSplit(line.substr(std::min(i, line.size())), ' ', absl::SkipEmpty());
  return !rest.empty() && absl::SimpleAtod(rest[0], value);
}

bool Includes(const std::map<std::string, std::string>& labels,
              const std::map<std::string, std::string>& wanted) {
  return std::all_of(wanted.begin(), wanted.end(), [&](const auto& pair) {
    const auto it = labels.find(pair.first);
    return it != labels.end() && it->second == pair.second;
  });
}

}  // namespace

double MetricValue(const std::string& text, const std::string& name,
                   const std::map<std::string, std::string>& labels) {
  std::string sample_name;
  std::map<std::string, std::string> sample_labels;
  double value = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    if (ParseSample(line, &sample_name, &sample_labels, &value) && sample_name == name &&
        Includes(sample_labels, labels)) {
      return value;
    }
  }
  return -1;
}

double ScrapeMetric(int port, const std::string& name,
                    const std::map<std::string, std::string>& labels) {
  return MetricValue(HttpGet(port, "/metrics"), name, labels);
}

double ScorerCallsServed(int port, int stage) {
  const std::string text = HttpGet(port, "/metrics");
  if (text.empty()) return -1;
  return std::max(0.0, MetricValue(text, "paintbrush_scorer_requests_total",
                                   {{"code", "OK"}, {"stage", std::to_string(stage)}}));
}

double AwaitMetric(int port, const std::string& name,
                   const std::map<std::string, std::string>& labels,
                   const std::function<bool(double)>& done, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  double value = ScrapeMetric(port, name, labels);
  while (!done(value) && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
    value = ScrapeMetric(port, name, labels);
  }
  return value;
}

}  // namespace pb::test_support
