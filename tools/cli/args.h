/** @file args.h
 *  @brief A small declarative flag parser for the subcommands: every flag has a help line,
 *  so `paintbrush CMD --help` lists exactly what CMD accepts. */
#pragma once

#include <map>
#include <string>
#include <vector>

#include "common/status.h"

namespace pb::cli {

class Args {
 public:
  Args(std::string command, std::string summary) : command_(std::move(command)), summary_(std::move(summary)) {}

  /// A flag taking a value (`--name V` or `--name=V`).
  Args& Value(const std::string& name, const std::string& metavar, const std::string& help,
              const std::string& fallback = "");
  /// A boolean switch (`--name`).
  Args& Switch(const std::string& name, const std::string& help);
  /// A family of value flags `--prefixN V` for N = 1..max_n (one per cascade stage, say).
  Args& Numbered(const std::string& prefix, int max_n, const std::string& metavar, const std::string& help);

  /// Parses argv[first..]; unknown flags and missing values are errors naming the flag.
  absl::Status Parse(int argc, char** argv, int first = 2);

  bool Has(const std::string& name) const { return given_.count(name) > 0; }
  bool On(const std::string& name) const { return Has(name); }
  std::string Get(const std::string& name) const;
  absl::StatusOr<int> GetInt(const std::string& name) const;
  /// GetInt, and an error naming the flag and the range when outside [lo, hi].
  absl::StatusOr<int> GetInt(const std::string& name, int lo, int hi) const;
  absl::StatusOr<double> GetDouble(const std::string& name) const;
  /// The values given to a Numbered family, by N; an error naming the first missing N when
  /// they do not run 1..K without a gap.
  absl::StatusOr<std::map<int, std::string>> GetNumbered(const std::string& prefix) const;
  bool help() const { return help_; }
  std::string Usage() const;

 private:
  struct Flag {
    std::string metavar, help, fallback;
    bool is_switch = false;
  };
  std::string command_, summary_;
  std::vector<std::string> order_;
  std::map<std::string, Flag> flags_;
  std::map<std::string, int> numbered_;  // prefix -> largest N
  std::map<std::string, std::string> given_;
  bool help_ = false;
};

}  // namespace pb::cli
