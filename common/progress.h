/** @file progress.h
 *  @brief A terminal progress bar with rate, ETA and a free-form status (losses). */
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace pb {

class ProgressBar {
 public:
  /// Draws to `out` (stderr by default). On a non-terminal it prints a line every ~5%.
  ProgressBar(std::string label, int total, int start = 0, std::FILE* out = stderr);
  void Update(int done, const std::string& status = "");
  /// Counts `steps` done by an earlier run (a resume) as done but not in this run's rate.
  void AddResumed(int steps);
  void Finish(const std::string& status = "");
  /// Seconds left at the current rate (negative when unknown).
  double EtaSeconds() const;

 private:
  std::string label_;
  int total_, start_, done_;
  std::FILE* out_;
  bool tty_;
  int last_percent_ = -1;
  std::chrono::steady_clock::time_point begin_;
};

std::string FormatDuration(double seconds);

}  // namespace pb
