/** @file prometheus_text.h
 *  @brief Reading samples out of a Prometheus text-format scrape in a test. */
#pragma once

#include <functional>
#include <map>
#include <string>

#include "absl/time/time.h"

namespace pb::test_support {

/// The value of the first sample `name` whose labels include every `labels` pair (other labels
/// may be present); -1 when there is none.
double MetricValue(const std::string& text, const std::string& name,
                   const std::map<std::string, std::string>& labels = {});
/// MetricValue of one scrape of http://127.0.0.1:`port`/metrics (-1 also when the GET fails).
double ScrapeMetric(int port, const std::string& name,
                    const std::map<std::string, std::string>& labels = {});
/// The Score calls the `paintbrush scorer` whose /metrics is on `port` answered OK for `stage`
/// (paintbrush_scorer_requests_total); 0 before its first, -1 when the scrape fails.
double ScorerCallsServed(int port, int stage);
/// Scrapes until `done(value)` or `timeout`; returns the last value.
double AwaitMetric(int port, const std::string& name,
                   const std::map<std::string, std::string>& labels,
                   const std::function<bool(double)>& done, absl::Duration timeout);

}  // namespace pb::test_support
