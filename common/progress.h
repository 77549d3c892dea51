// A progress line for long loops: "label  12/45 pairs  0.83 pairs/s  ETA 0:40  <extra>".
// On a terminal it redraws one line; otherwise (logs, CI) it prints a new line at most every
// `log_interval_s` seconds so that logs stay short.
#pragma once

#include <chrono>
#include <cstdint>
#include <iosfwd>
#include <string>

namespace loflat {

class ProgressLine {
 public:
  ProgressLine(std::string label, int64_t total, std::string unit, std::ostream& out,
               double log_interval_s = 10.0);
  ProgressLine(const ProgressLine&) = delete;
  ProgressLine& operator=(const ProgressLine&) = delete;
  ~ProgressLine();

  // `done` counts items finished in this run (rate and ETA use it); `skipped` items (already
  // done in an earlier run) count towards the total but not the rate.
  void Update(int64_t done, const std::string& extra = "", int64_t skipped = 0);
  void Finish(const std::string& extra = "");

  // "1:02:03" / "4:05" from seconds; "?" if not finite.
  static std::string FormatDuration(double seconds);
  std::string Render(int64_t done, int64_t skipped, double elapsed_s,
                     const std::string& extra) const;

 private:
  void Print(const std::string& line, bool final_line);

  std::string label_, unit_;
  int64_t total_;
  std::ostream& out_;
  double log_interval_s_;
  bool terminal_;
  bool finished_ = false;
  int64_t last_done_ = 0, last_skipped_ = 0;
  std::chrono::steady_clock::time_point start_, last_print_;
  bool printed_ = false;
};

}  // namespace loflat
