#include "sfm/step_runner.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <ostream>
#include <stdexcept>

#include "common/progress.h"
#include "common/subprocess.h"

namespace loflat {

namespace {

std::streamoff FileSize(const std::string& path) {
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  return error ? 0 : static_cast<std::streamoff>(size);
}

// Last non-empty line written to a log file after byte `from`, at most 100 characters.
std::string LastLogLine(const std::string& path, std::streamoff from) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "";
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  const std::streamoff start = std::max(from, size > 4096 ? size - 4096 : std::streamoff{0});
  if (start >= size) return "";
  in.seekg(start);
  std::string tail((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!tail.empty() && (tail.back() == '\n' || tail.back() == '\r' || tail.back() == ' ')) {
    tail.pop_back();
  }
  const size_t newline = tail.find_last_of("\r\n");
  std::string line = newline == std::string::npos ? tail : tail.substr(newline + 1);
  if (line.size() > 100) line = line.substr(0, 97) + "...";
  return line;
}

}  // namespace

StageTime RunStep(const std::string& label, const std::string& name,
                  const std::vector<std::string>& argv, const std::string& log_path,
                  std::ostream& progress, double heartbeat_s) {
  using Clock = std::chrono::steady_clock;
  progress << "[" << label << "] " << name << " ...  (log: " << log_path << ")" << std::endl;
  if (!ProgramExists(argv.at(0))) {
    throw std::runtime_error("cannot run '" + argv[0] + "' for " + name + ": not found");
  }
  // Heartbeats quote only this step's output (the log is shared by the steps).
  const std::streamoff log_start = FileSize(log_path);
  const Clock::time_point start = Clock::now();
  std::future<ProcessResult> running =
      std::async(std::launch::async, [&argv, &log_path] { return RunProcess(argv, log_path); });
  const auto interval = std::chrono::duration<double>(heartbeat_s > 0 ? heartbeat_s : 1e9);
  while (running.wait_for(interval) != std::future_status::ready) {
    const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    const std::string last = LastLogLine(log_path, log_start);
    progress << "[" << label << "] " << name << "  " << ProgressLine::FormatDuration(elapsed)
             << " elapsed" << (last.empty() ? "" : "  | " + last) << std::endl;
  }
  const ProcessResult result = running.get();  // rethrows a failed start
  StageTime stage;
  stage.name = name;
  stage.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  stage.exit_code = result.exit_code;
  progress << "[" << label << "] " << name << " "
           << (result.exit_code == 0 ? "done"
                                     : "failed (exit " + std::to_string(result.exit_code) + ")")
           << " in " << ProgressLine::FormatDuration(stage.seconds) << std::endl;
  return stage;
}

}  // namespace loflat
