// Wall-clock seconds since a moment, for the tools' timing columns.
#pragma once

#include <chrono>

namespace loflat {

using SteadyClock = std::chrono::steady_clock;

inline double SecondsSince(SteadyClock::time_point start) {
  return std::chrono::duration<double>(SteadyClock::now() - start).count();
}

}  // namespace loflat
