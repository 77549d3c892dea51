#include "common/command_line.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <sstream>

namespace loflat {

CommandLine::CommandLine(std::string program, std::string synopsis, std::vector<OptionSpec> options)
    : program_(std::move(program)), synopsis_(std::move(synopsis)), options_(std::move(options)) {}

const OptionSpec* CommandLine::Find(const std::string& name) const {
  for (const auto& o : options_) {
    if (o.name == name) return &o;
    for (const auto& alias : o.aliases) {
      if (alias == name) return &o;
    }
  }
  return nullptr;
}

void CommandLine::Parse(int argc, const char* const* argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "-h" || arg == "--help") {
      help_requested_ = true;
      continue;
    }
    if (arg.rfind("--", 0) != 0 || arg.size() == 2) {
      positional_.push_back(arg);
      continue;
    }
    std::string name = arg.substr(2);
    std::string value;
    bool has_inline_value = false;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_inline_value = true;
    }
    const OptionSpec* spec = Find(name);
    if (spec == nullptr) throw UsageError("unknown option --" + name);
    if (spec->value.empty()) {
      if (has_inline_value) throw UsageError("option --" + name + " takes no value");
    } else if (!has_inline_value) {
      if (i + 1 >= argc)
        throw UsageError("option --" + name + " needs a value (" + spec->value + ")");
      value = argv[++i];
    }
    values_[spec->name] = value;
  }
}

bool CommandLine::Has(const std::string& name) const {
  return values_.count(name) > 0;
}

std::string CommandLine::Get(const std::string& name, const std::string& fallback) const {
  const auto it = values_.find(name);
  return it == values_.end() ? fallback : it->second;
}

int CommandLine::GetInt(const std::string& name, int fallback, int min, int max) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return fallback;
  errno = 0;
  char* end = nullptr;
  const long value = std::strtol(it->second.c_str(), &end, 10);
  if (it->second.empty() || *end != '\0' || errno != 0 || value < min || value > max) {
    throw UsageError("--" + name + " must be an integer in [" + std::to_string(min) + ", " +
                     std::to_string(max) + "], got '" + it->second + "'");
  }
  return static_cast<int>(value);
}

double CommandLine::GetDouble(const std::string& name, double fallback, double min,
                              double max) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return fallback;
  char* end = nullptr;
  const double value = std::strtod(it->second.c_str(), &end);
  if (it->second.empty() || *end != '\0' || !std::isfinite(value) || value < min || value > max) {
    std::ostringstream msg;
    msg << "--" << name << " must be a number in [" << min << ", " << max << "], got '"
        << it->second << "'";
    throw UsageError(msg.str());
  }
  return value;
}

std::pair<int, int> CommandLine::GetSize(const std::string& name, std::pair<int, int> fallback,
                                         int min, int max, int multiple) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return fallback;
  int w = 0, h = 0;
  char x = 0, rest = 0;
  if (std::sscanf(it->second.c_str(), "%d%c%d%c", &w, &x, &h, &rest) != 3 || x != 'x' || w < min ||
      h < min || w > max || h > max || w % multiple != 0 || h % multiple != 0) {
    std::ostringstream msg;
    msg << "--" << name << " must be WxH with sides in [" << min << ", " << max << "]";
    if (multiple > 1) msg << ", multiples of " << multiple;
    msg << ", got '" << it->second << "'";
    throw UsageError(msg.str());
  }
  return {w, h};
}

std::string CommandLine::Usage() const {
  std::ostringstream s;
  s << "usage: " << program_ << ' ' << synopsis_ << "\n\noptions:\n";
  for (const auto& o : options_) {
    std::string left = "  --" + o.name + (o.value.empty() ? "" : " " + o.value);
    if (left.size() < 28) left.append(28 - left.size(), ' ');
    s << left << ' ' << o.help << '\n';
  }
  s << "  -h, --help                   show this help\n";
  return s.str();
}

int RunTool(const std::string& program, const CommandLine& command_line,
            const std::function<int()>& body) {
  try {
    return body();
  } catch (const UsageError& e) {
    std::cerr << program << ": error: " << e.what() << "\n\n" << command_line.Usage();
    return 2;
  } catch (const std::exception& e) {
    std::cerr << program << ": error: " << e.what() << '\n';
    return 1;
  }
}

}  // namespace loflat
