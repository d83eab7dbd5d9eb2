#include "common/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace pb {

std::string FormatDuration(double seconds) {
  // Beyond ~30 years is "unknown"; it also keeps the cast to long defined.
  if (!(seconds >= 0) || !(seconds < 1e9)) return "--:--";
  const long s = long(seconds + 0.5);
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", s / 3600, (s / 60) % 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%02ld:%02ld", s / 60, s % 60);
  return buf;
}

ProgressBar::ProgressBar(std::string label, int total, int start, std::FILE* out)
    : label_(std::move(label)),
      total_(std::max(total, 1)),
      start_(start),
      done_(start),
      out_(out),
      tty_(out && isatty(fileno(out))),
      begin_(std::chrono::steady_clock::now()) {}

double ProgressBar::EtaSeconds() const {
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - begin_).count();
  const int progressed = done_ - start_;
  if (progressed <= 0) return -1;
  return elapsed / progressed * (total_ - done_);
}

void ProgressBar::AddResumed(int steps) {
  start_ += steps;
  done_ = std::min(done_ + steps, total_);
}

void ProgressBar::Update(int done, const std::string& status) {
  done_ = std::min(done, total_);
  if (!out_) return;
  const int percent = int(100.0 * done_ / total_);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - begin_).count();
  const double rate = elapsed > 0 ? (done_ - start_) / elapsed : 0;
  if (tty_) {
    constexpr int kWidth = 30;
    const int filled = kWidth * done_ / total_;
    std::string bar(filled, '#');
    bar.resize(kWidth, '.');
    std::fprintf(out_, "\r%s [%s] %3d%% %d/%d %.2f it/s ETA %s %s\x1b[K", label_.c_str(),
                 bar.c_str(), percent, done_, total_, rate, FormatDuration(EtaSeconds()).c_str(),
                 status.c_str());
  } else if (last_percent_ < 0 || percent / 5 != last_percent_ / 5 || done_ == total_) {
    // The first update prints at once, so a slow stage shows it has started.
    std::fprintf(out_, "%s %3d%% %d/%d %.2f it/s ETA %s %s\n", label_.c_str(), percent, done_,
                 total_, rate, FormatDuration(EtaSeconds()).c_str(), status.c_str());
  }
  last_percent_ = percent;
  std::fflush(out_);
}

void ProgressBar::Finish(const std::string& status) {
  Update(total_, status);
  if (out_ && tty_) std::fprintf(out_, "\n");
}

}  // namespace pb
