// Deterministic random numbers: for a given seed, the same numbers with every
// compiler and standard library (gcc/libstdc++, clang/libc++), on every
// platform with IEEE doubles, and with any thread count.
//
//   Rng noise(StreamSeed(options.seed, kGyroStream));  // one engine per noise source
//   double n = noise.Normal();                         // standard normal
//   double x = noise.Uniform(-1.0, 1.0);               // uniform in [-1, 1)
//   uint64_t i = noise.UniformIndex(points.size());    // uniform in [0, n)
//
//   // Counter-based: one value per pixel from a hash of (seed, pixel), no
//   // state, so any thread may compute any pixel in any order.
//   double dn = sigma * NormalFromHash(SplitMix64(seed ^ SplitMix64(pixel_index)));
//
// Why not <random>'s distributions. std::uniform_real_distribution,
// std::normal_distribution and std::uniform_int_distribution are specified
// by the distribution of their results, not by an algorithm, and libstdc++
// and libc++ return different numbers from the same engine state. The
// engines are fully specified (std::mt19937_64's 10000th output is fixed by
// [rand.predef]), so Rng takes the bits of std::mt19937_64 and does the
// distributions here. (std::shuffle and std::sample are not portable either.)
//
// Methods
// - Mix64 is the splitmix64 finaliser and SplitMix64 one step of the
//   splitmix64 generator, Mix64(z + γ) with the golden gamma
//   γ = 0x9E3779B97F4A7C15 (Steele, Lea & Flood, "Fast splittable
//   pseudorandom number generators", OOPSLA 2014; the mix constants are
//   Stafford's variant 13, as in Java's SplittableRandom). Mix64 is a
//   bijection of 64-bit words with full avalanche: a hash, and a way to
//   derive seeds. StreamSeed(seed, k) is the (k+1)-th output of a splitmix64
//   generator started at `seed`: decorrelated seeds for the independent noise
//   streams of one simulation, so adding or changing one stream never changes
//   the others.
// - Uniform doubles take the top 53 bits k of a word: k·2⁻⁵³ in [0, 1), or
//   (k+1)·2⁻⁵³ in (0, 1] where a logarithm follows. Each is exact (no
//   rounding) and the 2⁵³ values are equally likely.
// - UniformIndex: Lemire, "Fast random integer generation in an interval",
//   ACM TOMACS 29(1), 2019: the high word of the 128-bit product of a random
//   word and n, rejecting the few low words that would bias it; exactly
//   uniform, and a division only when a rejection is possible (probability
//   n/2⁶⁴).
// - Normal deviates: the Box–Muller transform (Box & Muller, "A note on the
//   generation of random normal deviates", Ann. Math. Statist. 29(2), 1958):
//   two independent uniforms u1 in (0, 1], u2 in [0, 1) give two independent
//   standard normals r·cos θ and r·sin θ, r = √(−2 ln u1), θ = 2π u2. Rng
//   returns both (the second on the next call); the counter-based normals
//   return the first.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <utility>

namespace traverse {

// The golden gamma of splitmix64: ⌊2⁶⁴/φ⌋, an odd number.
inline constexpr uint64_t kGoldenGamma = 0x9E3779B97F4A7C15ULL;

// The splitmix64 finaliser: a bijective 64-bit mix with full avalanche.
constexpr uint64_t Mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// One splitmix64 step: the finaliser of z + γ (the output of a splitmix64
// generator whose state was z). SplitMix64(0) = 0xE220A8397B1DCDAF.
constexpr uint64_t SplitMix64(uint64_t z) { return Mix64(z + kGoldenGamma); }

// Seed of the stream-th independent stream of `seed` (stream = 0, 1, ...):
// Mix64(seed + (stream + 1)·γ).
constexpr uint64_t StreamSeed(uint64_t seed, uint64_t stream) { return Mix64(seed + kGoldenGamma * (stream + 1)); }

// Uniform in [0, 1) from the top 53 bits of a word: k·2⁻⁵³.
constexpr double UniformFromBits(uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }
// Uniform in (0, 1] from the top 53 bits of a word: (k+1)·2⁻⁵³ (never 0, for logarithms).
constexpr double UniformNonzeroFromBits(uint64_t bits) { return (static_cast<double>(bits >> 11) + 1.0) * 0x1.0p-53; }

// Uniform integer in [0, n), n >= 1, from std::mt19937_64 (Lemire 2019);
// one engine draw, rarely more.
inline uint64_t UniformIndex(std::mt19937_64& engine, uint64_t n) {
  unsigned __int128 m = static_cast<unsigned __int128>(engine()) * n;
  uint64_t low = static_cast<uint64_t>(m);
  if (low < n) {
    const uint64_t threshold = (0 - n) % n;
    while (low < threshold) {
      m = static_cast<unsigned __int128>(engine()) * n;
      low = static_cast<uint64_t>(m);
    }
  }
  return static_cast<uint64_t>(m >> 64);
}

// Box–Muller: two independent standard normals {r cos θ, r sin θ} from
// u1 in (0, 1] and u2 in [0, 1), r = √(−2 ln u1), θ = 2π u2.
inline std::pair<double, double> BoxMuller(double u1, double u2) {
  const double r = std::sqrt(-2.0 * std::log(u1));
  const double theta = 2.0 * std::numbers::pi * u2;
  return {r * std::cos(theta), r * std::sin(theta)};
}

// Standard normal from one 64-bit hash h (counter-based: no state): Box–Muller
// on u1 = (k+1)·2⁻⁵³ from h and u2 from SplitMix64(h). Pass a well-mixed
// hash, e.g. SplitMix64(seed ^ SplitMix64(index)).
inline double NormalFromHash(uint64_t h) {
  return BoxMuller(UniformNonzeroFromBits(h), UniformFromBits(SplitMix64(h))).first;
}

// Variant: standard normal from one hash split into two 32-bit uniforms,
// u1 = (high + 1)·2⁻³² in (0, 1] and u2 = low·2⁻³² in [0, 1). Coarser (its
// tails end at 6.7σ instead of 8.6σ) and not the same realisation as
// NormalFromHash; the terrain (rock counts and albedos) and the renderer's
// sensor noise are built on it.
inline double NormalFromHash32(uint64_t h) {
  const double u1 = (static_cast<double>(h >> 32) + 1.0) * 0x1.0p-32;
  const double u2 = static_cast<double>(h & 0xFFFFFFFFULL) * 0x1.0p-32;
  return BoxMuller(u1, u2).first;
}

// A seeded random source on std::mt19937_64 with the distributions done
// here, so its sequences are the same with every standard library.
//
//   Rng rng(seed);
//   const double angle = rng.Uniform(0.0, 2.0 * std::numbers::pi);
//   const double noise = sigma * rng.Normal();
//
// Normal() makes two deviates per Box–Muller transform and keeps the second
// for the next call; Uniform() and UniformIndex() draw from the same engine
// and leave a kept deviate in place. Not thread-safe: one Rng per stream
// (StreamSeed) or per work item.
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}

  // The engine's next 64 random bits.
  uint64_t Bits() { return engine_(); }
  // Uniform in [0, 1), a multiple of 2⁻⁵³.
  double Uniform() { return UniformFromBits(engine_()); }
  // Uniform in [lo, hi): lo + (hi − lo)·Uniform().
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform integer in [0, n), n >= 1 (Lemire 2019).
  uint64_t UniformIndex(uint64_t n) { return traverse::UniformIndex(engine_, n); }
  // Standard normal (Box–Muller; u1 is drawn before u2).
  double Normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = UniformNonzeroFromBits(engine_());
    const double u2 = UniformFromBits(engine_());
    const auto [first, second] = BoxMuller(u1, u2);
    spare_ = second;
    has_spare_ = true;
    return first;
  }

 private:
  std::mt19937_64 engine_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace traverse
