// Running external programs (the `colmap` CLI) without a shell: arguments are passed as they
// are, so paths with spaces or quotes need no escaping.
#pragma once

#include <string>
#include <vector>

namespace loflat {

struct ProcessResult {
  int exit_code = -1;  // the program's exit status, or 128 + signal if it was killed
  std::string output;  // stdout and stderr interleaved
};

// Runs argv[0] (looked up on PATH) with the given arguments, waits for it and returns its exit
// status and output. If `log_path` is not empty the output is also appended to that file. The
// program is killed (SIGKILL) when the calling thread's process dies, so that no child outlives
// a killed tool.
// Throws std::runtime_error if the program cannot be started (e.g. not installed).
ProcessResult RunProcess(const std::vector<std::string>& argv, const std::string& log_path = "");

// True if `program` is found on PATH (or is an executable path).
bool ProgramExists(const std::string& program);

// "colmap mapper --database_path 'a b.db'": for logs and error messages.
std::string CommandString(const std::vector<std::string>& argv);

}  // namespace loflat
