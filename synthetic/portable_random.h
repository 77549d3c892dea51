// Portable random draws for the synthetic data: std:: distributions are implementation-defined,
// these are not, so one std::mt19937 seed gives the same pairs with any standard library.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>

namespace loflat {

// Uniform in [0, 1) with 53 random bits (two draws).
inline double Uniform01(std::mt19937& rng) {
  const uint64_t hi = rng() >> 5;  // 27 bits
  const uint64_t lo = rng() >> 6;  // 26 bits
  return (static_cast<double>(hi) * 67108864.0 + static_cast<double>(lo)) / 9007199254740992.0;
}

inline double Uniform(std::mt19937& rng, double lo, double hi) {
  return lo + (hi - lo) * Uniform01(rng);
}

inline double LogUniform(std::mt19937& rng, double lo, double hi) {
  return std::exp(Uniform(rng, std::log(lo), std::log(hi)));
}

// Uniform integer in [lo, hi], both inclusive.
inline int UniformInt(std::mt19937& rng, int lo, int hi) {
  const int value = lo + static_cast<int>(std::floor(Uniform01(rng) * (hi - lo + 1.0)));
  return std::min(value, hi);
}

inline bool Bernoulli(std::mt19937& rng, double probability) {
  return Uniform01(rng) < probability;
}

// 64 random bits (two draws), e.g. a seed for a nested generator.
inline uint64_t Next64(std::mt19937& rng) {
  const uint64_t hi = rng();
  return (hi << 32) | rng();
}

}  // namespace loflat
