#include "common/progress.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace pb {
namespace {

// Everything written to `f` so far.
std::string Contents(std::FILE* f) {
  std::fflush(f);
  std::rewind(f);
  std::string out;
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, f)) > 0;) out.append(buf, n);
  return out;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

TEST(FormatDurationTest, FormatsMinutesAndHours) {
  EXPECT_EQ(FormatDuration(0), "00:00");
  EXPECT_EQ(FormatDuration(59.4), "00:59");
  EXPECT_EQ(FormatDuration(59.6), "01:00");
  EXPECT_EQ(FormatDuration(61), "01:01");
  EXPECT_EQ(FormatDuration(3599), "59:59");
  EXPECT_EQ(FormatDuration(3600), "1:00:00");
  EXPECT_EQ(FormatDuration(2 * 3600 + 3 * 60 + 5), "2:03:05");
}

TEST(FormatDurationTest, UnknownDurationsShowPlaceholders) {
  EXPECT_EQ(FormatDuration(-1), "--:--");
  EXPECT_EQ(FormatDuration(std::numeric_limits<double>::quiet_NaN()), "--:--");
  EXPECT_EQ(FormatDuration(std::numeric_limits<double>::infinity()), "--:--");
  // Far beyond any real run (and beyond `long`): must not overflow.
  EXPECT_EQ(FormatDuration(1e300), "--:--");
}

TEST(ProgressBarTest, EtaIsUnknownBeforeProgressAndPositiveAfter) {
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  ProgressBar bar("train", 100, /*start=*/10, out);
  EXPECT_LT(bar.EtaSeconds(), 0);
  bar.Update(10);  // resuming at the start step is still no progress
  EXPECT_LT(bar.EtaSeconds(), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(2));
  bar.Update(20);
  const double eta = bar.EtaSeconds();
  EXPECT_GT(eta, 0);
  EXPECT_TRUE(std::isfinite(eta));
  bar.Finish();
  EXPECT_EQ(bar.EtaSeconds(), 0);
  std::fclose(out);
}

// A trainer learns its resumed step only after the bar exists: those steps are not this run's rate.
TEST(ProgressBarTest, ResumedStepsCountAsDoneButNotInTheRate) {
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  ProgressBar bar("train", 1000, 0, out);
  bar.AddResumed(900);
  bar.Update(900);  // nothing done yet by this run
  EXPECT_LT(bar.EtaSeconds(), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  bar.Update(950);
  // 50 steps in >= 20 ms, 50 left: about as long again, not 900/950 of that.
  EXPECT_GE(bar.EtaSeconds(), 0.015);
  std::fclose(out);
}

TEST(ProgressBarTest, NonTerminalOutputPrintsBoundedPlainLines) {
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  constexpr int kTotal = 1000;
  {
    ProgressBar bar("paint", kTotal, 0, out);
    for (int i = 1; i <= kTotal; ++i) bar.Update(i, "loss 0.123");
    bar.Finish("done");
  }
  const std::string text = Contents(out);
  std::fclose(out);
  EXPECT_EQ(text.find('\r'), std::string::npos) << "carriage returns are for terminals only";
  EXPECT_EQ(text.find('\x1b'), std::string::npos) << "no escape codes in logs";
  const std::vector<std::string> lines = Lines(text);
  // About one line per 5%: a log gets tens of lines, not one per step.
  EXPECT_GE(lines.size(), 20u);
  EXPECT_LE(lines.size(), 23u);
  for (const std::string& line : lines) {
    EXPECT_EQ(line.rfind("paint ", 0), 0u) << line;
    EXPECT_LT(line.size(), 120u) << line;
  }
  EXPECT_NE(lines.front().find("loss 0.123"), std::string::npos);
  EXPECT_NE(lines.back().find("100%"), std::string::npos) << lines.back();
  EXPECT_NE(lines.back().find("done"), std::string::npos) << lines.back();
}

TEST(ProgressBarTest, FirstUpdateIsShownAtOnce) {
  // A slow stage must show it started, not stay silent for its first 5%.
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  ProgressBar bar("slow", 1000, 0, out);
  bar.Update(1);
  EXPECT_EQ(Lines(Contents(out)).size(), 1u);
  std::fclose(out);
}

TEST(ProgressBarTest, DegenerateTotalsAndNoOutputAreSafe) {
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  ProgressBar empty("empty", 0, 0, out);
  empty.Update(5);  // beyond the total: clamped
  empty.Finish();
  EXPECT_EQ(empty.EtaSeconds(), 0);
  EXPECT_FALSE(Contents(out).empty());
  std::fclose(out);

  ProgressBar silent("silent", 10, 0, nullptr);
  silent.Update(3);
  silent.Finish();
  EXPECT_EQ(silent.EtaSeconds(), 0);
}

}  // namespace
}  // namespace pb
