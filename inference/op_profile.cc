#include "inference/op_profile.h"

#include <torch/csrc/autograd/profiler_legacy.h>
#include <algorithm>
#include <iomanip>
#include <map>
#include <ostream>

namespace loflat {
namespace {

namespace prof = torch::autograd::profiler;

struct Open {
  const prof::LegacyEvent* push;
  double child_us = 0;
};

}  // namespace

OpProfile::OpProfile(bool with_shapes) : with_shapes_(with_shapes) {
  prof::enableProfilerLegacy(torch::profiler::impl::ProfilerConfig(
      torch::profiler::impl::ProfilerState::CPU, /*report_input_shapes=*/with_shapes));
}

OpProfile::~OpProfile() {
  if (active_) prof::disableProfilerLegacy();
}

std::vector<OpTime> OpProfile::Finish() {
  active_ = false;
  const prof::thread_event_lists lists = prof::disableProfilerLegacy();
  std::map<std::string, OpTime> by_name;
  for (const auto& events : lists) {
    // Ranges nest within a thread: a stack pairs each pop with its push, and a child's
    // inclusive time is taken off its parent's self time.
    std::vector<Open> stack;
    for (const prof::LegacyEvent& e : events) {
      if (e.kind() == prof::EventKind::PushRange) {
        stack.push_back({&e});
      } else if (e.kind() == prof::EventKind::PopRange && !stack.empty()) {
        const Open open = stack.back();
        stack.pop_back();
        const double inclusive_us = open.push->cpuElapsedUs(e);
        std::string name = open.push->name();
        if (with_shapes_) {
          for (const auto& shape : open.push->shapes()) {
            name += " [";
            for (size_t d = 0; d < shape.size(); ++d) {
              name += (d ? "," : "") + std::to_string(shape[d]);
            }
            name += "]";
          }
        }
        OpTime& op = by_name[name];
        op.name = name;
        ++op.calls;
        op.self_ms += (inclusive_us - open.child_us) / 1000.0;
        if (!stack.empty()) stack.back().child_us += inclusive_us;
      }
    }
  }
  std::vector<OpTime> ops;
  for (auto& [name, op] : by_name) ops.push_back(std::move(op));
  std::sort(ops.begin(), ops.end(),
            [](const OpTime& a, const OpTime& b) { return a.self_ms > b.self_ms; });
  return ops;
}

void PrintOpTable(std::ostream& out, const std::vector<OpTime>& ops, int top, double wall_ms) {
  double total = 0;
  for (const OpTime& op : ops) total += op.self_ms;
  const double base = wall_ms > 0 ? wall_ms : total;
  const auto row = [&](const std::string& name, int64_t calls, double ms) {
    out << std::left << std::setw(44) << name << std::right << std::setw(8) << calls
        << std::setw(11) << std::fixed << std::setprecision(1) << ms << std::setw(8)
        << std::setprecision(1) << (base > 0 ? 100.0 * ms / base : 0.0) << "%\n";
  };
  out << std::left << std::setw(44) << "operator (self time)" << std::right << std::setw(8)
      << "calls" << std::setw(11) << "ms" << std::setw(9) << "share\n";
  int64_t rest_calls = 0;
  double rest_ms = 0;
  for (size_t i = 0; i < ops.size(); ++i) {
    if (static_cast<int>(i) < top) {
      row(ops[i].name, ops[i].calls, ops[i].self_ms);
    } else {
      rest_calls += ops[i].calls;
      rest_ms += ops[i].self_ms;
    }
  }
  if (rest_calls > 0) row("(other operators)", rest_calls, rest_ms);
  if (wall_ms > 0) row("(outside recorded operators)", 0, std::max(0.0, wall_ms - total));
}

}  // namespace loflat
