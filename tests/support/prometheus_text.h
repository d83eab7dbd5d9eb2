/** @file prometheus_text.h
 *  @brief Reading samples out of a Prometheus text-format scrape in a test. */
#pragma once

#include <map>
#include <string>

namespace pb::test_support {

/// The value of the first sample `name` whose labels include every `labels` pair (other labels
/// may be present); -1 when there is none.
double MetricValue(const std::string& text, const std::string& name,
                   const std::map<std::string, std::string>& labels = {});

}  // namespace pb::test_support
