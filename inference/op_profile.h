// Where the time of a LibTorch workload goes: ATen operators (forward ops and autograd backward
// nodes alike) recorded by LibTorch's profiler, summed by name into self time (time not spent
// in a nested recorded op), over every thread that recorded events.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

namespace loflat {

struct OpTime {
  std::string name;
  int64_t calls = 0;
  double self_ms = 0;
};

// Records while alive; the destructor stops a recording that was never Finish()ed.
// One at a time per process.
class OpProfile {
 public:
  // with_shapes: operators are told apart by their input shapes too ("aten::mm [96,128] [128,64]").
  explicit OpProfile(bool with_shapes = false);
  ~OpProfile();
  OpProfile(const OpProfile&) = delete;
  OpProfile& operator=(const OpProfile&) = delete;

  // Stops recording; operators by self time, largest first.
  std::vector<OpTime> Finish();

 private:
  bool active_ = true;
  bool with_shapes_;
};

// "name  calls  self ms  share" rows for the `top` largest, the rest summed into one row,
// shares relative to `wall_ms` (the workload's wall time) when positive, else to the total.
void PrintOpTable(std::ostream& out, const std::vector<OpTime>& ops, int top, double wall_ms);

}  // namespace loflat
