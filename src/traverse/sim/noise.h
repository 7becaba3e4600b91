// Deterministic procedural noise for the simulator: integer hashing, 2D
// gradient noise with its analytic gradient, fractional Brownian motion
// (fBm) with rigorous bounds, and cellular (Worley) noise.
//
// Everything is a pure function of the coordinates and a 64-bit seed: no
// permutation tables, no state, no global random engine, so results are
// identical across runs, platforms with IEEE doubles, and thread counts.
//
//   Fbm relief({.wavelength_m = 0.06, .octaves = 3, .amplitude = 0.002}, seed);
//   double z = relief.Value(x, y);                     // metres
//   NoiseSample s = relief.ValueAndGradient(x, y);     // z and dz/dx, dz/dy
//   double max_slope = relief.SlopeBound();            // |∇z| <= this everywhere
//
// Methods
// - Hash: the splitmix64 finaliser Mix64 (util/random.h; Steele, Lea &
//   Flood, "Fast splittable pseudorandom number generators", OOPSLA 2014),
//   applied to the seed and the lattice coordinates.
// - Gradient noise: Perlin's "improved noise" (SIGGRAPH 2002): random unit
//   gradients on the integer lattice, blended with the quintic fade
//   6t⁵ − 15t⁴ + 10t³, so the noise is C² and zero on the lattice. Gradients
//   are chosen by hash from 32 evenly spaced directions.
// - fBm: a sum of octaves of gradient noise, each `lacunarity` times finer and
//   `gain` times weaker (Musgrave, in Ebert et al., "Texturing and Modeling",
//   1994); every octave is rotated by a different angle so lattice axes of
//   different octaves do not line up.
// - Cellular noise: Worley, "A cellular texture basis function" (SIGGRAPH
//   1996), with one jittered feature point per lattice cell.
// - Rows of a grid (the baked renderer's tiles): the row functions hash a
//   lattice cell once for each run of the row's points in it and blend the
//   run's points in a branch-free loop the compiler vectorises (SSE2, no
//   FMA: the same operations in the same order), so they give the point
//   functions' bits.
//
// Bounds. Ray casting against a height field built from this noise needs
// guaranteed bounds on its value, slope and curvature (terrain.h). Unit-
// gradient noise is n(p) = Σ_c W_c(p) g_c·(p − c) over the four cell corners
// c, with W_c the products of fade weights; each corner's term is linear in
// its unit gradient g_c, so
//   |n|    <= max_p Σ_c max_|g|=1 |W_c g·(p−c)|                          = √2/2
//   |∇n|   <= max_p Σ_c max_|g|=1 |∇W_c (g·(p−c)) + W_c g|               = 2.75
//   ‖∇²n‖₂ <= max_p Σ_c max_|g|=1 ‖∇²W_c (g·(p−c)) + ∇W_c gᵀ + g ∇W_cᵀ‖₂ = 12.33
// over the unit cell (evaluated on a 501² grid of p and 360 directions g;
// the observed maxima over random noise are 0.69, 2.05 and 9.2). The
// constants below round these up; terrain_test.cc re-evaluates the bound
// functions at random points and checks random noise against the constants.
#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>

#include "traverse/util/random.h"

namespace traverse::sim {

inline constexpr double kGradientNoiseValueBound = 0.70711;
inline constexpr double kGradientNoiseSlopeBound = 2.80;
inline constexpr double kGradientNoiseCurvatureBound = 12.6;

// Hash of a seed and up to three integer coordinates.
inline uint64_t HashCoords(uint64_t seed, int64_t i) { return Mix64(seed ^ SplitMix64(static_cast<uint64_t>(i))); }
inline uint64_t HashCoords(uint64_t seed, int64_t i, int64_t j) {
  return Mix64(HashCoords(seed, i) ^ (static_cast<uint64_t>(j) * 0xd1b54a32d192ed03ULL));
}
inline uint64_t HashCoords(uint64_t seed, int64_t i, int64_t j, int64_t k) {
  return Mix64(HashCoords(seed, i, j) ^ (static_cast<uint64_t>(k) * 0xaef17502108ef2d9ULL));
}

// Uniform in [0, 1) from the top 53 bits of a hash.
inline double UnitFromHash(uint64_t h) { return UniformFromBits(h); }
// The k-th uniform [0, 1) drawn from one hash (k = 0, 1, 2, ...), for several
// independent values per lattice cell.
inline double UnitFromHash(uint64_t h, int k) {
  return UniformFromBits(Mix64(h + 0x632be59bd9b4e019ULL * static_cast<uint64_t>(k + 1)));
}
// Standard normals from a hash: NormalFromHash32 (util/random.h), one hash
// split into two 32-bit uniforms; the terrain and the renderer use it.

// Value and gradient (d/dx, d/dy) of a scalar field.
struct NoiseSample {
  double value = 0.0;
  Eigen::Vector2d gradient = Eigen::Vector2d::Zero();
};

// 2D gradient noise with unit gradients on the integer lattice; zero on the
// lattice, |value| <= kGradientNoiseValueBound.
double GradientNoise(double x, double y, uint64_t seed);
NoiseSample GradientNoiseWithGradient(double x, double y, uint64_t seed);

struct FbmOptions {
  // Wavelength of the coarsest octave (its lattice spacing) [m], > 0.
  double wavelength_m = 1.0;
  // Number of octaves, in [1, 24].
  int octaves = 4;
  // Frequency ratio between consecutive octaves, in (1, 8].
  double lacunarity = 2.0;
  // Amplitude ratio between consecutive octaves, in (0, 1].
  double gain = 0.5;
  // Amplitude of the coarsest octave (multiplies unit noise) [field units], >= 0.
  double amplitude = 1.0;
  // Throws traverse::Error naming the field ("FbmOptions.<field>") if out of range.
  void Check() const;
};

// Fractional Brownian motion: Σ_k amplitude·gain^k · n(R_k p / (wavelength·lacunarity^-k) + o_k),
// with a rotation R_k and offset o_k per octave derived from the seed.
class Fbm {
 public:
  Fbm() = default;  // a zero field
  Fbm(const FbmOptions& options, uint64_t seed);

  double Value(double x, double y) const;
  NoiseSample ValueAndGradient(double x, double y) const;
  // The field low-pass filtered to a footprint of `footprint_m`: octaves with
  // wavelength below ~footprint are faded out smoothly (their mean is 0), the
  // "clamping" antialiasing of Norton, Rockwood & Skolmoski (SIGGRAPH 1982).
  double FilteredValue(double x, double y, double footprint_m) const;
  // Value, ValueAndGradient and FilteredValue at the points (x[i], y),
  // i < n, of a row of a grid, bit for bit: each octave's lattice corners
  // are hashed once for every run of points in one cell (often the whole row
  // for the coarse octaves), and the loops over a run's points vectorise.
  void ValueRow(const double* x, double y, int n, double* value) const;
  void ValueAndGradientRow(const double* x, double y, int n, double* value, double* dx, double* dy) const;
  void FilteredValueRow(const double* x, double y, int n, double footprint_m, double* value) const;

  // Guaranteed bounds over the whole plane: |value|, |gradient| and the
  // spectral norm of the Hessian.
  double ValueBound() const { return value_bound_; }
  double SlopeBound() const { return slope_bound_; }
  double CurvatureBound() const { return curvature_bound_; }
  const FbmOptions& options() const { return options_; }

 private:
  struct Octave {
    double frequency = 1.0;  // 1 / lattice spacing [1/m]
    double amplitude = 0.0;
    double cos_a = 1.0, sin_a = 0.0;  // rotation
    double ox = 0.0, oy = 0.0;        // offset in lattice units
    uint64_t seed = 0;
  };
  FbmOptions options_{.amplitude = 0.0};
  int num_octaves_ = 0;
  Octave octaves_[24];
  double value_bound_ = 0.0;
  double slope_bound_ = 0.0;
  double curvature_bound_ = 0.0;

  // The three row functions; footprint_m = 0: unfiltered.
  template <bool kGradient>
  void Row(const double* x, double y, int n, double footprint_m, double* value, double* dx, double* dy) const;
};

// Worley noise: distances (in lattice units) from p to the nearest and
// second-nearest feature point of a jittered lattice (one point per unit
// cell, jitter in [0, 1]), and a hash identifying the nearest point's cell.
// f2 − f1 is 0 on the boundary between two cells and grows inside them.
struct CellularSample {
  double f1 = 0.0;
  double f2 = 0.0;
  uint64_t id = 0;
};
CellularSample Cellular(double x, double y, uint64_t seed, double jitter = 0.9);
// out[i] = Cellular(x[i], y, seed, jitter) for the points of a row, i < n,
// bit for bit: the 3 × 3 feature points are made once for every run of
// points in one cell, and the distances of a run's points are computed in a
// loop that vectorises.
void CellularRow(const double* x, double y, int n, uint64_t seed, CellularSample* out, double jitter = 0.9);

}  // namespace traverse::sim
