// A small command-line parser for the project's tools: `--name value`, `--name=value`,
// boolean `--flag`s and positional arguments, with usage text and range-checked numbers.
#pragma once

#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace loflat {

class UsageError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

struct OptionSpec {
  std::string name;   // without the leading dashes
  std::string value;  // placeholder shown in the usage ("N", "PATH"); empty for a flag
  std::string help;
  std::vector<std::string> aliases = {};  // other spellings, e.g. "database_path"
};

class CommandLine {
 public:
  CommandLine(std::string program, std::string synopsis, std::vector<OptionSpec> options);

  // Throws UsageError for unknown options, missing values and misplaced flags.
  void Parse(int argc, const char* const* argv);

  bool help_requested() const { return help_requested_; }
  const std::vector<std::string>& positional() const { return positional_; }
  bool Has(const std::string& name) const;
  std::string Get(const std::string& name, const std::string& fallback = "") const;
  int GetInt(const std::string& name, int fallback, int min, int max) const;
  double GetDouble(const std::string& name, double fallback, double min, double max) const;
  // "WxH" with both sides in [min, max] and multiples of `multiple`; returns {W, H}.
  std::pair<int, int> GetSize(const std::string& name, std::pair<int, int> fallback, int min,
                              int max, int multiple = 1) const;
  std::string Usage() const;

 private:
  const OptionSpec* Find(const std::string& name) const;

  std::string program_, synopsis_;
  std::vector<OptionSpec> options_;
  std::map<std::string, std::string> values_;  // canonical name -> value ("" for flags)
  std::vector<std::string> positional_;
  bool help_requested_ = false;
};

// Runs `body` and maps errors to exit codes: UsageError -> 2 (with the usage text), any other
// exception -> 1, each printed to stderr as "<program>: error: <message>".
int RunTool(const std::string& program, const CommandLine& command_line,
            const std::function<int()>& body);

}  // namespace loflat
