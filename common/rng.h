/** @file rng.h
 *  @brief Counter-based random numbers: a value depends only on (key, stream, index), so any
 *  process can redraw exactly the same noise for a request (scoring is a pure function). */
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

namespace pb {

inline uint64_t SplitMix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// Order-sensitive combination of seed words, e.g. NoiseKey(seed, step, stage, view).
inline uint64_t HashCombine(uint64_t h, uint64_t v) { return SplitMix64(h ^ SplitMix64(v + 0x632BE59BD9B4E019ull)); }
inline uint64_t NoiseKey(uint64_t seed, uint64_t step, uint64_t stage, uint64_t view) {
  return HashCombine(HashCombine(HashCombine(SplitMix64(seed), step), stage), view);
}

/// Uniform in (0, 1) from 53 random bits; never 0, so log() is safe.
inline double UnitUniform(uint64_t bits) { return ((bits >> 11) + 0.5) * (1.0 / 9007199254740992.0); }

/// n standard normals for (key, stream): element i is a pure function of (key, stream, i).
inline void FillNormal(uint64_t key, uint64_t stream, float* out, size_t n) {
  const uint64_t base = HashCombine(key, stream);
  for (size_t i = 0; i < n; i += 2) {
    const uint64_t pair = i / 2;
    const double u1 = UnitUniform(SplitMix64(base ^ (2 * pair + 1) * 0xD1B54A32D192ED03ull));
    const double u2 = UnitUniform(SplitMix64(base ^ (2 * pair + 2) * 0xABC98388FB8FAC03ull));
    const double r = std::sqrt(-2.0 * std::log(u1));
    out[i] = float(r * std::cos(6.283185307179586 * u2));
    if (i + 1 < n) out[i + 1] = float(r * std::sin(6.283185307179586 * u2));
  }
}

/// Small sequential generator for host-side sampling (cameras, timesteps).
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(SplitMix64(seed)) {}
  uint64_t Next() { return SplitMix64(state_++); }
  double Uniform() { return UnitUniform(Next()); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  /// Integer uniform in [lo, hi], inclusive.
  int UniformInt(int lo, int hi) { return lo + int(Next() % uint64_t(hi - lo + 1)); }

 private:
  uint64_t state_;
};

}  // namespace pb
