#include "common/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>

namespace loflat {

ProgressLine::ProgressLine(std::string label, int64_t total, std::string unit, std::ostream& out,
                           double log_interval_s)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      out_(out),
      log_interval_s_(log_interval_s),
      terminal_(&out == &std::cerr && ::isatty(STDERR_FILENO)),
      start_(std::chrono::steady_clock::now()),
      last_print_(start_) {}

ProgressLine::~ProgressLine() {
  if (!finished_ && printed_ && terminal_) out_ << "\n";
}

std::string ProgressLine::FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const auto s = static_cast<int64_t>(std::llround(seconds));
  char text[32];
  if (s >= 3600) {
    std::snprintf(text, sizeof(text), "%lld:%02lld:%02lld", static_cast<long long>(s / 3600),
                  static_cast<long long>(s / 60 % 60), static_cast<long long>(s % 60));
  } else {
    std::snprintf(text, sizeof(text), "%lld:%02lld", static_cast<long long>(s / 60),
                  static_cast<long long>(s % 60));
  }
  return text;
}

std::string ProgressLine::Render(int64_t done, int64_t skipped, double elapsed_s,
                                 const std::string& extra) const {
  std::ostringstream line;
  line << label_ << "  " << done + skipped << "/" << total_ << " " << unit_;
  if (skipped > 0) line << " (" << skipped << " from an earlier run)";
  const double rate = elapsed_s > 0 ? done / elapsed_s : 0.0;
  char rate_text[32];
  std::snprintf(rate_text, sizeof(rate_text), "%.2f", rate);
  line << "  " << rate_text << " " << unit_ << "/s";
  const int64_t left = total_ - done - skipped;
  line << "  ETA " << (rate > 0 ? FormatDuration(left / rate) : std::string("?"));
  if (!extra.empty()) line << "  " << extra;
  return line.str();
}

void ProgressLine::Update(int64_t done, const std::string& extra, int64_t skipped) {
  last_done_ = done;
  last_skipped_ = skipped;
  const auto now = std::chrono::steady_clock::now();
  const double since_print = std::chrono::duration<double>(now - last_print_).count();
  if (printed_ && since_print < (terminal_ ? 0.25 : log_interval_s_)) return;
  last_print_ = now;
  Print(Render(done, skipped, std::chrono::duration<double>(now - start_).count(), extra), false);
}

void ProgressLine::Finish(const std::string& extra) {
  if (finished_) return;
  finished_ = true;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  Print(Render(last_done_, last_skipped_, elapsed, extra) + "  (" + FormatDuration(elapsed) + ")",
        true);
}

void ProgressLine::Print(const std::string& line, bool final_line) {
  printed_ = true;
  if (terminal_) {
    out_ << "\r\033[K" << line;
    if (final_line) out_ << "\n";
  } else {
    out_ << line << "\n";
  }
  out_.flush();
}

}  // namespace loflat
