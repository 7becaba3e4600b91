#include "traverse/features/surf.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <numbers>
#include <type_traits>

#include <Eigen/Core>
#include <Eigen/LU>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"
#include "traverse/util/thread_pool.h"

namespace traverse {

// ----------------------------------------------------------------------------
// Options

void SurfOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "SurfOptions");
  b.Add("surf-hessian-threshold", &hessian_threshold, "hessian_threshold",
        "SURF: minimum scale-normalised Hessian determinant, intensities in [0, 1]");
  b.Add("surf-octaves", &num_octaves, "num_octaves", "SURF: octaves of box-filter sizes (1..6)");
  b.Add("surf-layers", &num_layers, "num_layers", "SURF: filter sizes per octave (3..8)");
  b.Add("surf-initial-step", &initial_step, "initial_step", "SURF: sampling step of the first octave [px] (1..4)");
  b.Add("surf-max-features", &max_features, "max_features", "SURF: keep the strongest this many keypoints (0 = all)");
  b.AddFlag("surf-upright", &upright, "upright", "SURF: upright U-SURF, no orientation");
  b.Add("surf-threads", &num_threads, "num_threads", "SURF: threads (<= 0: all cores)");
}

void SurfOptions::Check() const {
  constexpr const char* kOwner = "SurfOptions";
  if (!(std::isfinite(hessian_threshold) && hessian_threshold >= 0.0)) {
    throw OptionError(kOwner, "hessian_threshold", fmt::format("a non-negative number, got {}", hessian_threshold));
  }
  if (num_octaves < 1 || num_octaves > 6) {
    throw OptionError(kOwner, "num_octaves", fmt::format("1 to 6 octaves, got {}", num_octaves));
  }
  if (num_layers < 3 || num_layers > 8) {
    throw OptionError(kOwner, "num_layers", fmt::format("3 to 8 layers per octave, got {}", num_layers));
  }
  if (initial_step < 1 || initial_step > 4) {
    throw OptionError(kOwner, "initial_step", fmt::format("a step of 1 to 4 pixels, got {}", initial_step));
  }
  if (max_features < 0) {
    throw OptionError(kOwner, "max_features", fmt::format("a non-negative count (0 = all), got {}", max_features));
  }
}

int SurfFilterSize(int octave, int layer) { return 3 * ((2 << octave) * (layer + 1) + 1); }

namespace {

constexpr float kPi = std::numbers::pi_v<float>;
constexpr float kTwoPi = 2.0f * kPi;

// ----------------------------------------------------------------------------
// Box sums from precomputed corner offsets.

// Offsets of the four table entries of a box relative to the entry of the
// filter's centre pixel: sum = p[br] - p[tr] - p[bl] + p[tl].
struct Box {
  ptrdiff_t tl, tr, bl, br;
};

// Box over rows [y + r0, y + r1) × cols [x + c0, x + c1) of the centre (x, y).
Box MakeBox(ptrdiff_t stride, int r0, int c0, int r1, int c1) {
  return {r0 * stride + c0, r0 * stride + c1, r1 * stride + c0, r1 * stride + c1};
}

template <typename T>
inline T BoxAt(const T* p, const Box& b) {
  return p[b.br] - p[b.tr] - p[b.bl] + p[b.tl];
}

// A signed combination of box sums as float. uint32 sums are exact modulo
// 2^32 (image/integral.h); the true value is far below 2^31 in magnitude, so
// the two's-complement reading is exact.
template <typename T>
inline float AsFloat(T v) {
  if constexpr (std::is_same_v<T, uint32_t>) {
    return static_cast<float>(static_cast<int32_t>(v));
  } else {
    return static_cast<float>(v);
  }
}

// The eight boxes of Dxx, Dyy, Dxy for a filter side L = 3 l (Bay et al.
// 2008, Fig. 1 and 4): Dyy = outer - 3 inner, where outer spans the three
// lobes (3 l rows × 2 l - 1 columns) and inner is the middle lobe; Dxx is its
// transpose; Dxy = TL + BR - TR - BL with l × l lobes around a 1-px cross.
struct HessianKernel {
  Box xx_outer, xx_inner, yy_outer, yy_inner, xy_tl, xy_tr, xy_bl, xy_br;
  float norm = 0.0f;  // value_scale / L²
  int half = 0;       // (L - 1) / 2: the filter covers [x - half, x + half]
};

HessianKernel MakeHessianKernel(int filter_size, ptrdiff_t stride, float value_scale) {
  const int l = filter_size / 3;
  const int h = (filter_size - 1) / 2;
  const int m = (l - 1) / 2;
  HessianKernel k;
  k.yy_outer = MakeBox(stride, -h, -(l - 1), h + 1, l);
  k.yy_inner = MakeBox(stride, -m, -(l - 1), m + 1, l);
  k.xx_outer = MakeBox(stride, -(l - 1), -h, l, h + 1);
  k.xx_inner = MakeBox(stride, -(l - 1), -m, l, m + 1);
  k.xy_tl = MakeBox(stride, -l, -l, 0, 0);
  k.xy_tr = MakeBox(stride, -l, 1, 0, l + 1);
  k.xy_bl = MakeBox(stride, 1, -l, l + 1, 0);
  k.xy_br = MakeBox(stride, 1, 1, l + 1, l + 1);
  k.norm = value_scale / static_cast<float>(filter_size * filter_size);
  k.half = h;
  return k;
}

template <typename T>
inline SurfBoxHessian EvalHessian(const T* p, const HessianKernel& k) {
  const T xx = BoxAt(p, k.xx_outer) - T(3) * BoxAt(p, k.xx_inner);
  const T yy = BoxAt(p, k.yy_outer) - T(3) * BoxAt(p, k.yy_inner);
  const T xy = BoxAt(p, k.xy_tl) + BoxAt(p, k.xy_br) - BoxAt(p, k.xy_tr) - BoxAt(p, k.xy_bl);
  return {AsFloat(xx) * k.norm, AsFloat(yy) * k.norm, AsFloat(xy) * k.norm};
}

// det H along one row of samples. kStep > 0 fixes the sampling step at
// compile time (step 1 has unit-stride loads the compiler vectorises);
// kStep == 0 takes it at run time.
template <typename T, int kStep>
__attribute__((always_inline)) inline void DetRowImpl(const T* p, int step, const HessianKernel& k, int n, float* out) {
  const int s = kStep > 0 ? kStep : step;
  const HessianKernel kk = k;  // locals: no aliasing with `out`
  for (int i = 0; i < n; ++i) {
    const T* q = p + static_cast<ptrdiff_t>(i) * s;
    const T xx = BoxAt(q, kk.xx_outer) - T(3) * BoxAt(q, kk.xx_inner);
    const T yy = BoxAt(q, kk.yy_outer) - T(3) * BoxAt(q, kk.yy_inner);
    const T xy = BoxAt(q, kk.xy_tl) + BoxAt(q, kk.xy_br) - BoxAt(q, kk.xy_tr) - BoxAt(q, kk.xy_bl);
    const float dxx = AsFloat(xx) * kk.norm;
    const float dyy = AsFloat(yy) * kk.norm;
    const float dxy = AsFloat(xy) * kk.norm;
    out[i] = dxx * dyy - 0.81f * dxy * dxy;
  }
}

using DetRowFn = void (*)(const uint32_t*, int, const HessianKernel&, int, float*);

// The uint32 rows at steps 1 and 2, which make up the detector's work, are
// also compiled for AVX2 (8 responses per instruction instead of 4) and
// chosen at run time where the CPU has it, as OpenCV dispatches its kernels.
// Both produce identical results (the same integer arithmetic and float
// operations, no FMA contraction across them).
#if defined(__x86_64__) && defined(__GNUC__)
#define TRV_SURF_AVX2 1
template <int kStep>
__attribute__((target("avx2"))) void DetRowAvx2(const uint32_t* p, int step, const HessianKernel& k, int n,
                                                 float* out) {
  DetRowImpl<uint32_t, kStep>(p, step, k, n, out);
}
#endif

template <int kStep>
void DetRowDefault(const uint32_t* p, int step, const HessianKernel& k, int n, float* out) {
  DetRowImpl<uint32_t, kStep>(p, step, k, n, out);
}

template <int kStep>
DetRowFn SelectDetRow() {
#ifdef TRV_SURF_AVX2
  if (__builtin_cpu_supports("avx2")) return DetRowAvx2<kStep>;
#endif
  return DetRowDefault<kStep>;
}

template <typename T, int kStep>
void DetRow(const T* p, int step, const HessianKernel& k, int n, float* out) {
  if constexpr (std::is_same_v<T, uint32_t> && kStep > 0) {
    static const DetRowFn fn = SelectDetRow<kStep>();
    fn(p, step, k, n, out);
  } else {
    DetRowImpl<T, kStep>(p, step, k, n, out);
  }
}

// ----------------------------------------------------------------------------
// Scale space

struct Layer {
  int filter_size = 0;
  HessianKernel kernel;
  // Samples where the whole filter lies inside the image (inclusive ranges;
  // empty if lo > hi). det is only defined there.
  int r_lo = 0, r_hi = -1, c_lo = 0, c_hi = -1;
  float* det = nullptr;  // octave grid, row-major (LayerBuffer storage)
};

struct Octave {
  int step = 1;
  int rows = 0, cols = 0;  // sample grid: pixel (r step, c step)
  std::vector<Layer> layers;
  // Layer taken from layer (2 i + 1) of the previous octave, or -1.
  std::vector<int> reuse_from;
};

// Storage for layer `index`, kept per thread between calls (a few MB at
// VGA), so that extracting frame after frame does not fault in and clear
// fresh pages each time. Valid until the next call on the same thread.
float* LayerBuffer(size_t index, size_t size) {
  thread_local std::vector<std::vector<float>> pool;
  if (pool.size() <= index) pool.resize(index + 1);  // moves keep the buffers in place
  if (pool[index].size() < size) pool[index].resize(size);
  return pool[index].data();
}

// First / last sample index whose pixel keeps a filter of half size h inside [0, n).
int FirstValid(int h, int step) { return (h + step - 1) / step; }
int LastValid(int h, int step, int n) { return n - 1 - h < 0 ? -1 : (n - 1 - h) / step; }

template <typename T>
std::vector<Octave> BuildScaleSpace(const SummedAreaTable<T>& sat, const SurfOptions& o, float value_scale) {
  std::vector<Octave> octaves;
  for (int oi = 0; oi < o.num_octaves; ++oi) {
    Octave oct;
    oct.step = o.initial_step << oi;
    oct.rows = (sat.rows() - 1) / oct.step + 1;
    oct.cols = (sat.cols() - 1) / oct.step + 1;
    // The largest filter must leave a 3 × 3 neighbourhood of samples.
    const int largest = SurfFilterSize(oi, o.num_layers - 1);
    const int h = (largest - 1) / 2;
    if (LastValid(h, oct.step, sat.rows()) - FirstValid(h, oct.step) < 2 ||
        LastValid(h, oct.step, sat.cols()) - FirstValid(h, oct.step) < 2) {
      break;
    }
    for (int li = 0; li < o.num_layers; ++li) {
      Layer layer;
      layer.filter_size = SurfFilterSize(oi, li);
      layer.kernel = MakeHessianKernel(layer.filter_size, sat.stride(), value_scale);
      const int lh = layer.kernel.half;
      layer.r_lo = FirstValid(lh, oct.step);
      layer.r_hi = LastValid(lh, oct.step, sat.rows());
      layer.c_lo = FirstValid(lh, oct.step);
      layer.c_hi = LastValid(lh, oct.step, sat.cols());
      layer.det = LayerBuffer(static_cast<size_t>(oi * o.num_layers + li), static_cast<size_t>(oct.rows) * oct.cols);
      oct.layers.push_back(layer);
      // Octave o + 1 layer j has the filter of octave o layer 2 j + 1 and twice its step.
      const bool reuse = oi > 0 && 2 * li + 1 < o.num_layers &&
                         o.initial_step << oi == 2 * octaves.back().step &&
                         octaves.back().layers[2 * li + 1].filter_size == oct.layers.back().filter_size;
      oct.reuse_from.push_back(reuse ? 2 * li + 1 : -1);
    }
    octaves.push_back(std::move(oct));
  }

  // Work items: bands of rows of every layer that is computed, not reused,
  // so the threads get similar amounts of work.
  struct Band {
    int octave, layer, r0, r1;
  };
  std::vector<Band> bands;
  constexpr int kBandRows = 32;
  for (int oi = 0; oi < static_cast<int>(octaves.size()); ++oi) {
    const Octave& oct = octaves[oi];
    for (int li = 0; li < static_cast<int>(oct.layers.size()); ++li) {
      if (oct.reuse_from[li] >= 0) continue;
      const Layer& layer = oct.layers[li];
      for (int r = layer.r_lo; r <= layer.r_hi; r += kBandRows) {
        bands.push_back({oi, li, r, std::min(r + kBandRows - 1, layer.r_hi)});
      }
    }
  }
  ParallelFor(0, static_cast<int64_t>(bands.size()), o.num_threads, [&](int64_t bi) {
    const Band& band = bands[static_cast<size_t>(bi)];
    Octave& oct = octaves[band.octave];
    Layer& layer = oct.layers[band.layer];
    const int n = layer.c_hi - layer.c_lo + 1;
    if (n <= 0) return;
    for (int r = band.r0; r <= band.r1; ++r) {
      const T* p = sat.data() + static_cast<ptrdiff_t>(r) * oct.step * sat.stride() +
                   static_cast<ptrdiff_t>(layer.c_lo) * oct.step;
      float* out = layer.det + static_cast<ptrdiff_t>(r) * oct.cols + layer.c_lo;
      switch (oct.step) {
        case 1: DetRow<T, 1>(p, 1, layer.kernel, n, out); break;
        case 2: DetRow<T, 2>(p, 2, layer.kernel, n, out); break;
        default: DetRow<T, 0>(p, oct.step, layer.kernel, n, out); break;
      }
    }
  });

  // Shared layers: every second sample of the previous octave's layer.
  for (size_t oi = 1; oi < octaves.size(); ++oi) {
    Octave& oct = octaves[oi];
    const Octave& prev = octaves[oi - 1];
    for (size_t li = 0; li < oct.layers.size(); ++li) {
      if (oct.reuse_from[li] < 0) continue;
      Layer& layer = oct.layers[li];
      const Layer& src = prev.layers[static_cast<size_t>(oct.reuse_from[li])];
      for (int r = layer.r_lo; r <= layer.r_hi; ++r) {
        const float* in = src.det + static_cast<ptrdiff_t>(2 * r) * prev.cols;
        float* out = layer.det + static_cast<ptrdiff_t>(r) * oct.cols;
        for (int c = layer.c_lo; c <= layer.c_hi; ++c) out[c] = in[2 * c];
      }
    }
  }
  return octaves;
}

// ----------------------------------------------------------------------------
// Maxima and their interpolation

// The region of layer li whose 3 × 3 × 3 neighbourhood is defined: the valid
// samples of the largest filter involved (layer li + 1) shrunk by one.
struct Region {
  int r_lo, r_hi, c_lo, c_hi;
  bool Contains(int r, int c) const { return r >= r_lo && r <= r_hi && c >= c_lo && c <= c_hi; }
};

Region SearchRegion(const Octave& oct, int li) {
  const Layer& big = oct.layers[static_cast<size_t>(li) + 1];
  return {big.r_lo + 1, big.r_hi - 1, big.c_lo + 1, big.c_hi - 1};
}

// v beats the 26 neighbours: strictly those before it in (layer, row,
// column) raster order, or equal to those after it, so that a plateau of
// equal values yields exactly one maximum. The caller has already checked
// the left and right neighbours (RowCandidates).
bool IsMaximum(const Octave& oct, int li, int r, int c, float v) {
  const ptrdiff_t cols = oct.cols;
  const ptrdiff_t at = static_cast<ptrdiff_t>(r) * cols + c;
  const float* mid = oct.layers[static_cast<size_t>(li)].det + at;
  for (int dc = -1; dc <= 1; ++dc) {
    if (!(v > mid[dc - cols] && v >= mid[dc + cols])) return false;
  }
  const float* below = oct.layers[static_cast<size_t>(li - 1)].det + at;
  const float* above = oct.layers[static_cast<size_t>(li + 1)].det + at;
  for (ptrdiff_t dr = -cols; dr <= cols; dr += cols) {
    for (int dc = -1; dc <= 1; ++dc) {
      if (!(v > below[dr + dc] && v >= above[dr + dc])) return false;
    }
  }
  return true;
}

// flags[i] = 1 where row[c0 + i] is at least the threshold and a maximum of
// its row neighbours (strictly over the left one): a branch-free pass the
// compiler vectorises, which discards most samples before IsMaximum.
void RowCandidates(const float* row, int c0, int n, float threshold, uint8_t* flags) {
  for (int i = 0; i < n; ++i) {
    const float v = row[c0 + i];
    flags[i] = static_cast<uint8_t>((v >= threshold) & (v > row[c0 + i - 1]) & (v >= row[c0 + i + 1]));
  }
}

struct Refined {
  int layer, r, c;  // sample the fit settled on
  double dx, dy;      // offsets in samples, each within ±0.5
  double filter_size; // interpolated filter side L
  double value;       // interpolated det H
};

// Vertex of the 3D quadratic through the 3 × 3 × 3 block (Brown & Lowe 2002):
// x̂ = -H⁻¹ ∇ from central differences. Moves to the neighbour an offset
// points to (beyond half a sample) at most twice; false if it never settles,
// leaves the search region, or the block is degenerate.
bool Refine(const Octave& oct, int li, int r, int c, Refined* out) {
  const int cols = oct.cols;
  const int top_layer = static_cast<int>(oct.layers.size()) - 2;
  for (int iter = 0; iter < 3; ++iter) {
    const float* d0 = oct.layers[static_cast<size_t>(li - 1)].det;
    const float* d1 = oct.layers[static_cast<size_t>(li)].det;
    const float* d2 = oct.layers[static_cast<size_t>(li + 1)].det;
    const auto at = [cols, r, c](const float* d, int dr, int dc) -> double {
      return d[static_cast<ptrdiff_t>(r + dr) * cols + c + dc];
    };
    const double v = at(d1, 0, 0);
    const Eigen::Vector3d g(0.5 * (at(d1, 0, 1) - at(d1, 0, -1)), 0.5 * (at(d1, 1, 0) - at(d1, -1, 0)),
                            0.5 * (at(d2, 0, 0) - at(d0, 0, 0)));
    const double hxx = at(d1, 0, 1) + at(d1, 0, -1) - 2.0 * v;
    const double hyy = at(d1, 1, 0) + at(d1, -1, 0) - 2.0 * v;
    const double hss = at(d2, 0, 0) + at(d0, 0, 0) - 2.0 * v;
    const double hxy = 0.25 * (at(d1, 1, 1) - at(d1, 1, -1) - at(d1, -1, 1) + at(d1, -1, -1));
    const double hxs = 0.25 * (at(d2, 0, 1) - at(d2, 0, -1) - at(d0, 0, 1) + at(d0, 0, -1));
    const double hys = 0.25 * (at(d2, 1, 0) - at(d2, -1, 0) - at(d0, 1, 0) + at(d0, -1, 0));
    Eigen::Matrix3d hessian;
    hessian << hxx, hxy, hxs, hxy, hyy, hys, hxs, hys, hss;
    Eigen::Matrix3d inverse;
    bool invertible = false;
    hessian.computeInverseWithCheck(inverse, invertible, 1e-12 * hessian.cwiseAbs().maxCoeff());
    if (!invertible) return false;
    const Eigen::Vector3d offset = -inverse * g;
    if (!offset.allFinite()) return false;
    if (offset.cwiseAbs().maxCoeff() <= 0.5) {
      // Filter sides are evenly spaced within an octave: L = L_i + ds (L_{i+1} - L_i).
      const double l1 = oct.layers[static_cast<size_t>(li)].filter_size;
      const double l2 = oct.layers[static_cast<size_t>(li) + 1].filter_size;
      *out = {li, r, c, offset.x(), offset.y(), l1 + offset.z() * (l2 - l1), v + 0.5 * g.dot(offset)};
      return true;
    }
    const auto move = [](double o) { return o > 0.5 ? 1 : (o < -0.5 ? -1 : 0); };
    c += move(offset.x());
    r += move(offset.y());
    li += move(offset.z());
    if (li < 1 || li > top_layer || !SearchRegion(oct, li).Contains(r, c)) return false;
  }
  return false;
}

template <typename T>
void DetectInLayer(const Octave& oct, int octave_index, int li, const SummedAreaTable<T>& sat, float threshold,
                   std::vector<Keypoint>* out) {
  const Region region = SearchRegion(oct, li);
  const float* det = oct.layers[static_cast<size_t>(li)].det;
  // Positive determinants only: saddles (det < 0) are not blobs.
  const float thr = std::max(threshold, std::numeric_limits<float>::min());
  const int n = region.c_hi - region.c_lo + 1;
  std::vector<uint8_t> flags(static_cast<size_t>(std::max(n, 0)) + 8, 0);
  for (int r = region.r_lo; r <= region.r_hi && n > 0; ++r) {
    const float* row = det + static_cast<ptrdiff_t>(r) * oct.cols;
    RowCandidates(row, region.c_lo, n, thr, flags.data());
    for (int i = 0; i < n; i += 8) {
      uint64_t word;
      std::memcpy(&word, flags.data() + i, 8);  // 8 flags at once; the padding is 0
      if (word == 0) continue;
      for (int b = i; b < std::min(i + 8, n); ++b) {
        if (!flags[static_cast<size_t>(b)]) continue;
        const int c = region.c_lo + b;
        const float v = row[c];
        if (!IsMaximum(oct, li, r, c, v)) continue;
        Refined f;
        if (!Refine(oct, li, r, c, &f) || f.value < threshold) continue;
        const Layer& layer = oct.layers[static_cast<size_t>(f.layer)];
        Keypoint kp;
        kp.pt = cv::Point2f(static_cast<float>((f.c + f.dx) * oct.step), static_cast<float>((f.r + f.dy) * oct.step));
        kp.scale = SurfFilterScale(static_cast<float>(f.filter_size));
        kp.response = static_cast<float>(f.value);
        kp.octave = octave_index;
        const T* p = sat.data() + static_cast<ptrdiff_t>(f.r) * oct.step * sat.stride() +
                     static_cast<ptrdiff_t>(f.c) * oct.step;
        kp.laplacian_sign = EvalHessian(p, layer.kernel).Trace() >= 0.0f ? 1 : -1;
        out->push_back(kp);
      }
    }
  }
}

// Strongest first; ties by position and scale, so the order never depends on
// thread scheduling or sort internals.
bool StrongerKeypoint(const Keypoint& a, const Keypoint& b) {
  if (a.response != b.response) return a.response > b.response;
  if (a.pt.y != b.pt.y) return a.pt.y < b.pt.y;
  if (a.pt.x != b.pt.x) return a.pt.x < b.pt.x;
  return a.scale < b.scale;
}

bool MaskAllows(const cv::Mat& mask, const cv::Point2f& pt) {
  if (mask.empty()) return true;
  const int x = std::clamp(static_cast<int>(std::lround(pt.x)), 0, mask.cols - 1);
  const int y = std::clamp(static_cast<int>(std::lround(pt.y)), 0, mask.rows - 1);
  return mask.at<uint8_t>(y, x) != 0;
}

template <typename T>
std::vector<Keypoint> DetectKeypoints(const SummedAreaTable<T>& sat, float value_scale, const SurfOptions& o,
                                      const cv::Mat& mask) {
  const std::vector<Octave> octaves = BuildScaleSpace(sat, o, value_scale);
  struct Job {
    int octave, layer;
  };
  std::vector<Job> jobs;
  for (int oi = 0; oi < static_cast<int>(octaves.size()); ++oi) {
    for (int li = 1; li + 1 < static_cast<int>(octaves[oi].layers.size()); ++li) jobs.push_back({oi, li});
  }
  std::vector<std::vector<Keypoint>> found(jobs.size());
  const float threshold = static_cast<float>(o.hessian_threshold);
  ParallelFor(0, static_cast<int64_t>(jobs.size()), o.num_threads, [&](int64_t j) {
    const Job& job = jobs[static_cast<size_t>(j)];
    DetectInLayer(octaves[job.octave], job.octave, job.layer, sat, threshold, &found[static_cast<size_t>(j)]);
  });
  std::vector<Keypoint> keypoints;
  for (const std::vector<Keypoint>& f : found) {
    for (const Keypoint& kp : f) {
      if (MaskAllows(mask, kp.pt)) keypoints.push_back(kp);
    }
  }
  if (o.max_features > 0 && static_cast<int>(keypoints.size()) > o.max_features) {
    std::nth_element(keypoints.begin(), keypoints.begin() + o.max_features, keypoints.end(), StrongerKeypoint);
    keypoints.resize(static_cast<size_t>(o.max_features));
  }
  std::sort(keypoints.begin(), keypoints.end(), StrongerKeypoint);
  return keypoints;
}

// ----------------------------------------------------------------------------
// Sub-pixel sampling of the integral image
//
// The integral of a piecewise-constant image is bilinear inside each pixel,
// so bilinear interpolation of the table gives the exact sum over a box with
// fractional corners. Positions are fixed-point with kBits fractional bits
// (1/16 px), which keeps uint32 tables exact by modular arithmetic: a box sum
// comes out scaled by 2^(2 kBits) = 256 and stays exact while that product
// stays below 2^31 (for the largest boxes used, 4s × 2s, up to s = 64;
// larger scales use 1/4 px, where the difference is negligible).

template <typename T, int kBits>
struct Sampler {
  static constexpr int kOne = 1 << kBits;
  const T* table;
  ptrdiff_t stride;
  int rows, cols;

  explicit Sampler(const SummedAreaTable<T>& sat)
      : table(sat.data()), stride(sat.stride()), rows(sat.rows()), cols(sat.cols()) {}

  // Fixed-point table coordinate of an image coordinate (table = image + 0.5).
  static int Fixed(float image_coord) {
    return static_cast<int>(std::floor((image_coord + 0.5f) * static_cast<float>(kOne) + 0.5f));
  }

  // Table value at fixed-point (xf, yf), times kOne²; requires
  // 0 <= xf < cols · kOne and 0 <= yf < rows · kOne (unchecked).
  T At(int xf, int yf) const {
    const T* r0 = table + static_cast<ptrdiff_t>(yf >> kBits) * stride + (xf >> kBits);
    const T wx = static_cast<T>(xf & (kOne - 1)), wy = static_cast<T>(yf & (kOne - 1));
    const T one = static_cast<T>(kOne);
    const T top = one * r0[0] + wx * T(r0[1] - r0[0]);
    const T bottom = one * r0[stride] + wx * T(r0[stride + 1] - r0[stride]);
    return one * top + wy * T(bottom - top);
  }

  // The same for any position, clamped to the table: a clamped coordinate
  // integrates only the part of the image inside it.
  T AtClamped(int xf, int yf) const {
    xf = std::clamp(xf, 0, cols * kOne);
    yf = std::clamp(yf, 0, rows * kOne);
    const int ix = std::min(xf >> kBits, cols - 1), iy = std::min(yf >> kBits, rows - 1);
    const T* r0 = table + static_cast<ptrdiff_t>(iy) * stride + ix;
    const T wx = static_cast<T>(xf - ix * kOne), wy = static_cast<T>(yf - iy * kOne);
    const T one = static_cast<T>(kOne);
    const T top = one * r0[0] + wx * T(r0[1] - r0[0]);
    const T bottom = one * r0[stride] + wx * T(r0[stride + 1] - r0[stride]);
    return one * top + wy * T(bottom - top);
  }

  // Clamped table coordinate in pixels, for the area of a clipped box.
  float ClampedX(int xf) const { return static_cast<float>(std::clamp(xf, 0, cols * kOne)) / kOne; }
  float ClampedY(int yf) const { return static_cast<float>(std::clamp(yf, 0, rows * kOne)) / kOne; }
  // True if At() may be used at (xf, yf).
  bool Inside(int xf, int yf) const { return xf >= 0 && yf >= 0 && xf < cols * kOne && yf < rows * kOne; }
};

// Calls fn(sampler) with the fixed-point resolution the scale allows (see
// above); double tables never overflow.
template <typename T, typename Fn>
void WithSampler(const SummedAreaTable<T>& sat, float s, Fn&& fn) {
  if constexpr (std::is_same_v<T, uint32_t>) {
    if (s >= 250.0f) return fn(Sampler<T, 0>(sat));
    if (s >= 60.0f) return fn(Sampler<T, 2>(sat));
  }
  fn(Sampler<T, 4>(sat));
}

#ifdef TRV_SURF_AVX2
// The interior oriented cells of an 8-bit image, 8 at a time with AVX2
// gathers: the same modular uint32 arithmetic as Sampler<uint32_t, 4>::At,
// so the result is bit-identical to the scalar loop. centre_x/y hold the
// fixed-point cell centres (before the + 0.5 rounding), n a multiple of 8
// or not (the tail is scalar).
// Sampler<uint32_t, 4>::At for 8 positions at once.
__attribute__((target("avx2"), always_inline)) inline __m256i TableAt8(const int* table, __m256i stride, __m256i x,
                                                                        __m256i y) {
  const __m256i mask = _mm256_set1_epi32(15);
  const __m256i xi = _mm256_srai_epi32(x, 4), yi = _mm256_srai_epi32(y, 4);
  const __m256i wx = _mm256_and_si256(x, mask), wy = _mm256_and_si256(y, mask);
  const __m256i idx = _mm256_add_epi32(_mm256_mullo_epi32(yi, stride), xi);
  const __m256i idx_below = _mm256_add_epi32(idx, stride);
  const __m256i a = _mm256_i32gather_epi32(table, idx, 4);
  const __m256i b = _mm256_i32gather_epi32(table + 1, idx, 4);
  const __m256i c = _mm256_i32gather_epi32(table, idx_below, 4);
  const __m256i d = _mm256_i32gather_epi32(table + 1, idx_below, 4);
  const __m256i top = _mm256_add_epi32(_mm256_slli_epi32(a, 4), _mm256_mullo_epi32(wx, _mm256_sub_epi32(b, a)));
  const __m256i bottom = _mm256_add_epi32(_mm256_slli_epi32(c, 4), _mm256_mullo_epi32(wx, _mm256_sub_epi32(d, c)));
  return _mm256_add_epi32(_mm256_slli_epi32(top, 4), _mm256_mullo_epi32(wy, _mm256_sub_epi32(bottom, top)));
}

__attribute__((target("avx2"))) void OrientedCellsInsideAvx2(const Sampler<uint32_t, 4>& sampler, const float* centre_x,
                                                             const float* centre_y, int n, int half, float* out) {
  const int* table = reinterpret_cast<const int*>(sampler.table);
  const __m256i stride = _mm256_set1_epi32(static_cast<int>(sampler.stride));
  const __m256 round = _mm256_set1_ps(0.5f);
  const __m256i h = _mm256_set1_epi32(half);
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256i cx = _mm256_cvttps_epi32(_mm256_add_ps(_mm256_loadu_ps(centre_x + i), round));
    const __m256i cy = _mm256_cvttps_epi32(_mm256_add_ps(_mm256_loadu_ps(centre_y + i), round));
    const __m256i x0 = _mm256_sub_epi32(cx, h), x1 = _mm256_add_epi32(cx, h);
    const __m256i y0 = _mm256_sub_epi32(cy, h), y1 = _mm256_add_epi32(cy, h);
    const __m256i sum = _mm256_add_epi32(
        _mm256_sub_epi32(_mm256_sub_epi32(TableAt8(table, stride, x1, y1), TableAt8(table, stride, x0, y1)),
                         TableAt8(table, stride, x1, y0)),
        TableAt8(table, stride, x0, y0));
    _mm256_storeu_ps(out + i, _mm256_cvtepi32_ps(sum));
  }
  for (; i < n; ++i) {
    const int cx = static_cast<int>(centre_x[i] + 0.5f), cy = static_cast<int>(centre_y[i] + 0.5f);
    const int x0 = cx - half, x1 = cx + half, y0 = cy - half, y1 = cy + half;
    out[i] = AsFloat(uint32_t(sampler.At(x1, y1) - sampler.At(x0, y1) - sampler.At(x1, y0) + sampler.At(x0, y0)));
  }
}

// out[i] = Sampler<uint32_t, 4>::At(x[i], y[i]) for i < n, 8 at a time.
__attribute__((target("avx2"))) void SampleTableAvx2(const Sampler<uint32_t, 4>& sampler, const int* x, const int* y,
                                                     int n, uint32_t* out) {
  const int* table = reinterpret_cast<const int*>(sampler.table);
  const __m256i stride = _mm256_set1_epi32(static_cast<int>(sampler.stride));
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256i v = TableAt8(table, stride, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(x + i)),
                               _mm256_loadu_si256(reinterpret_cast<const __m256i*>(y + i)));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i), v);
  }
  for (; i < n; ++i) out[i] = sampler.At(x[i], y[i]);
}

bool HaveAvx2() {
  static const bool have = __builtin_cpu_supports("avx2");
  return have;
}
#endif

// out[i] = sampler.At(x[i], y[i]) for i < n (interior positions only).
template <typename T, int kBits>
void SampleTable(const Sampler<T, kBits>& sampler, const int* x, const int* y, int n, T* out) {
#ifdef TRV_SURF_AVX2
  if constexpr (std::is_same_v<T, uint32_t> && kBits == 4) {
    if (HaveAvx2()) return SampleTableAvx2(sampler, x, y, n, out);
  }
#endif
  for (int i = 0; i < n; ++i) out[i] = sampler.At(x[i], y[i]);
}

// Response of a wavelet from the sums of its two halves; near the border each
// half contributes its mean over the part inside (0 if none is).
inline float HalfDifference(float neg, float pos, float area_neg, float area_pos, float full_half) {
  if (area_neg <= 0.0f || area_pos <= 0.0f) return 0.0f;
  return (pos / area_pos - neg / area_neg) * full_half;
}

// ----------------------------------------------------------------------------
// Orientation (§4.1)

// Samples i, j in [-6, 6] (units of s) with i² + j² <= 36, Gaussian σ = 2s.
// Their Haar wavelets of side 4s have corners on the grid of offsets
// -8..8 (units of s) around the keypoint.
constexpr int kOriGrid = 17;
constexpr int kOriCentre = 8;

struct OrientationPattern {
  struct Sample {
    int k, l;  // grid index of the sample point
    float weight;
  };
  std::vector<Sample> samples;
  std::vector<int> corners;  // grid indices l * kOriGrid + k that some wavelet uses
};

const OrientationPattern& GetOrientationPattern() {
  static const OrientationPattern pattern = [] {
    OrientationPattern p;
    std::vector<char> used(kOriGrid * kOriGrid, 0);
    for (int j = -6; j <= 6; ++j) {
      for (int i = -6; i <= 6; ++i) {
        if (i * i + j * j > 36) continue;
        const int k = i + kOriCentre, l = j + kOriCentre;
        p.samples.push_back({k, l, std::exp(-static_cast<float>(i * i + j * j) / (2.0f * 2.0f * 2.0f))});
        for (int b = -2; b <= 2; b += 2) {
          for (int a = -2; a <= 2; a += 2) used[static_cast<size_t>((l + b) * kOriGrid + k + a)] = 1;
        }
      }
    }
    for (int c = 0; c < kOriGrid * kOriGrid; ++c) {
      if (used[static_cast<size_t>(c)]) p.corners.push_back(c);
    }
    return p;
  }();
  return pattern;
}

// atan2 in [0, 2π) to about 1e-5 rad, without branches (the signs of the
// responses are random, so branches mispredict); for binning responses by
// angle, the orientation itself uses std::atan2.
inline float FastAtan2Positive(float y, float x) {
  const float ax = std::fabs(x), ay = std::fabs(y);
  const float mx = std::max(ax, ay), mn = std::min(ax, ay);
  const float a = mn / std::max(mx, std::numeric_limits<float>::min());
  const float s = a * a;
  float r = ((-0.0464964749f * s + 0.15931422f) * s - 0.327622764f) * s * a + a;
  r = ay > ax ? 1.57079637f - r : r;
  r = x < 0.0f ? kPi - r : r;
  return y < 0.0f ? kTwoPi - r : r;
}

// Window search: responses are summed into 5° bins and the π/3 window starts
// at every bin, as the original implementation steps its window by 5°.
constexpr int kAngleBins = 72;
constexpr int kWindowBins = 12;

template <typename T, int kBits>
float OrientationWith(const Sampler<T, kBits>& sampler, const Keypoint& kp) {
  const float s = kp.scale;
  const OrientationPattern& pattern = GetOrientationPattern();
  // A uniform fixed-point grid: every wavelet half has exactly the same
  // area, so a brightness offset cancels exactly.
  const int step = std::max(1, static_cast<int>(s * sampler.kOne + 0.5f));
  const int x_centre = sampler.Fixed(kp.pt.x), y_centre = sampler.Fixed(kp.pt.y);
  std::array<int, kOriGrid> xf, yf;
  for (int k = 0; k < kOriGrid; ++k) {
    xf[static_cast<size_t>(k)] = x_centre + (k - kOriCentre) * step;
    yf[static_cast<size_t>(k)] = y_centre + (k - kOriCentre) * step;
  }
  const bool clipped = !sampler.Inside(xf[0], yf[0]) || !sampler.Inside(xf[kOriGrid - 1], yf[kOriGrid - 1]);
  std::array<T, kOriGrid * kOriGrid> corner;
  const int num_corners = static_cast<int>(pattern.corners.size());
  std::array<int, kOriGrid * kOriGrid> cx{}, cy{};
  std::array<T, kOriGrid * kOriGrid> value;
  for (int i = 0; i < num_corners; ++i) {
    const int c = pattern.corners[static_cast<size_t>(i)];
    cx[static_cast<size_t>(i)] = xf[static_cast<size_t>(c % kOriGrid)];
    cy[static_cast<size_t>(i)] = yf[static_cast<size_t>(c / kOriGrid)];
  }
  if (clipped) {
    for (int i = 0; i < num_corners; ++i) value[static_cast<size_t>(i)] = sampler.AtClamped(cx[static_cast<size_t>(i)], cy[static_cast<size_t>(i)]);
  } else {
    SampleTable(sampler, cx.data(), cy.data(), num_corners, value.data());
  }
  for (int i = 0; i < num_corners; ++i) corner[static_cast<size_t>(pattern.corners[static_cast<size_t>(i)])] = value[static_cast<size_t>(i)];
  const float full_half = 8.0f * s * s * sampler.kOne * sampler.kOne;  // 4s × 2s, in the sums' units
  std::array<float, kAngleBins> bin_x{}, bin_y{};
  const auto add = [&](float dx, float dy, float weight) {
    if (dx == 0.0f && dy == 0.0f) return;
    const float angle = FastAtan2Positive(dy, dx);
    const int bin = std::min(static_cast<int>(angle * (kAngleBins / kTwoPi)), kAngleBins - 1);
    bin_x[static_cast<size_t>(bin)] += weight * dx;
    bin_y[static_cast<size_t>(bin)] += weight * dy;
  };
  for (const OrientationPattern::Sample& sample : pattern.samples) {
    const int k = sample.k, l = sample.l;
    const auto at = [&](int dl, int dk) { return corner[static_cast<size_t>((l + dl) * kOriGrid + k + dk)]; };
    const T a = at(-2, -2), b = at(-2, 0), c = at(-2, 2), d = at(0, -2), e = at(0, 2), f = at(2, -2), g = at(2, 0),
            h = at(2, 2);
    if (!clipped) {
      add(AsFloat(T(h - c - T(2) * g + T(2) * b + f - a)), AsFloat(T(h - T(2) * e - f + T(2) * d + c - a)), sample.weight);
      continue;
    }
    const float x0 = sampler.ClampedX(xf[static_cast<size_t>(k - 2)]), x1 = sampler.ClampedX(xf[static_cast<size_t>(k)]),
                x2 = sampler.ClampedX(xf[static_cast<size_t>(k + 2)]);
    const float y0 = sampler.ClampedY(yf[static_cast<size_t>(l - 2)]), y1 = sampler.ClampedY(yf[static_cast<size_t>(l)]),
                y2 = sampler.ClampedY(yf[static_cast<size_t>(l + 2)]);
    add(HalfDifference(AsFloat(T(g - b - f + a)), AsFloat(T(h - c - g + b)), (x1 - x0) * (y2 - y0), (x2 - x1) * (y2 - y0),
                       full_half),
        HalfDifference(AsFloat(T(e - c - d + a)), AsFloat(T(h - e - f + d)), (y1 - y0) * (x2 - x0), (y2 - y1) * (x2 - x0),
                       full_half),
        sample.weight);
  }
  // Window sums over kWindowBins consecutive bins, around the circle.
  double wx = 0.0, wy = 0.0;
  for (int b = 0; b < kWindowBins; ++b) {
    wx += bin_x[static_cast<size_t>(b)];
    wy += bin_y[static_cast<size_t>(b)];
  }
  double best = wx * wx + wy * wy, best_x = wx, best_y = wy;
  for (int start = 1; start < kAngleBins; ++start) {
    const size_t out = static_cast<size_t>(start - 1), in = static_cast<size_t>((start + kWindowBins - 1) % kAngleBins);
    wx += static_cast<double>(bin_x[in]) - bin_x[out];
    wy += static_cast<double>(bin_y[in]) - bin_y[out];
    const double len2 = wx * wx + wy * wy;
    if (len2 > best) {
      best = len2;
      best_x = wx;
      best_y = wy;
    }
  }
  if (best <= 0.0) return 0.0f;
  float angle = static_cast<float>(std::atan2(best_y, best_x));
  if (angle < 0.0f) angle += kTwoPi;
  if (angle >= kTwoPi) angle -= kTwoPi;
  return angle;
}

// ----------------------------------------------------------------------------
// Descriptor (§4.2)

// The 20s window is covered by 21 × 21 cells of side s centred at offsets
// (k - 10, l - 10) · s in the keypoint frame; the Haar wavelets of side 2s at
// the 20 × 20 samples (i - 9.5, j - 9.5) · s are differences of 2 × 2 cells.
constexpr int kCells = 21;
constexpr int kSamples = 20;

// Per sample index (0..19) along one axis: the two subregions it feeds with
// bilinear weights times the separable Gaussian σ = 3.3s (0 = unused).
struct AxisWeights {
  std::array<std::array<int, 2>, kSamples> bin;
  std::array<std::array<float, 2>, kSamples> weight;
};

const AxisWeights& GetAxisWeights() {
  static const AxisWeights weights = [] {
    AxisWeights w;
    constexpr float kSigma = 3.3f;
    for (int i = 0; i < kSamples; ++i) {
      const float u = static_cast<float>(i) - 9.5f;
      const float gauss = std::exp(-u * u / (2.0f * kSigma * kSigma));
      // Subregion k (0..3) is centred on sample index 5k + 2.
      const float a = (static_cast<float>(i) - 2.0f) / 5.0f;
      const int a0 = static_cast<int>(std::floor(a));
      const float fa = a - static_cast<float>(a0);
      for (int t = 0; t < 2; ++t) {
        const int bin = a0 + t;
        const float wt = t == 0 ? 1.0f - fa : fa;
        const bool valid = bin >= 0 && bin <= 3 && wt > 0.0f;
        w.bin[static_cast<size_t>(i)][static_cast<size_t>(t)] = valid ? bin : 0;
        w.weight[static_cast<size_t>(i)][static_cast<size_t>(t)] = valid ? wt * gauss : 0.0f;
      }
    }
    return w;
  }();
  return weights;
}

// Cell sums (any common unit) and, near the border, whether each cell has a
// part inside the image (then the values are means over that part).
struct Cells {
  std::array<float, kCells * kCells> value;
  std::array<char, kCells * kCells> valid;
  bool clipped = false;
};

// Upright: the cells tile an axis-aligned window, so they share corners
// (22 × 22 table samples at offsets (m - 10.5) · s).
template <typename T, int kBits>
void UprightCells(const Sampler<T, kBits>& sampler, const Keypoint& kp, Cells* cells) {
  const float s = kp.scale;
  constexpr int kN = kCells + 1;
  // A uniform fixed-point grid (corners at (m - 10.5) s up to 1/32 px): every
  // cell has exactly the same area, so a brightness offset cancels exactly.
  const int step = std::max(1, static_cast<int>(s * sampler.kOne + 0.5f));
  const int x0 = sampler.Fixed(kp.pt.x) - (kCells * step) / 2, y0 = sampler.Fixed(kp.pt.y) - (kCells * step) / 2;
  std::array<int, kN> xf, yf;
  for (int m = 0; m < kN; ++m) {
    xf[static_cast<size_t>(m)] = x0 + m * step;
    yf[static_cast<size_t>(m)] = y0 + m * step;
  }
  const bool clipped = !sampler.Inside(xf[0], yf[0]) || !sampler.Inside(xf[kN - 1], yf[kN - 1]);
  cells->clipped = clipped;
  std::array<T, kN * kN> corner;
  for (int l = 0; l < kN; ++l) {
    T* out = corner.data() + l * kN;
    const int y = yf[static_cast<size_t>(l)];
    if (clipped) {
      for (int k = 0; k < kN; ++k) out[k] = sampler.AtClamped(xf[static_cast<size_t>(k)], y);
    } else {
      std::array<int, kN> ys;
      ys.fill(y);
      SampleTable(sampler, xf.data(), ys.data(), kN, out);
    }
  }
  for (int l = 0; l < kCells; ++l) {
    for (int k = 0; k < kCells; ++k) {
      const T* c0 = corner.data() + l * kN + k;
      const float sum = AsFloat(T(c0[kN + 1] - c0[1] - c0[kN] + c0[0]));
      const size_t idx = static_cast<size_t>(l * kCells + k);
      if (!clipped) {
        cells->value[idx] = sum;
        continue;
      }
      const float area = (sampler.ClampedX(xf[static_cast<size_t>(k) + 1]) - sampler.ClampedX(xf[static_cast<size_t>(k)])) *
                         (sampler.ClampedY(yf[static_cast<size_t>(l) + 1]) - sampler.ClampedY(yf[static_cast<size_t>(l)]));
      cells->valid[idx] = area > 0.0f;
      cells->value[idx] = area > 0.0f ? sum / area : 0.0f;
    }
  }
}


// Oriented: each cell is the axis-aligned s × s box at its rotated centre
// (the rotated square it stands for, up to its corners), from four
// interpolated table samples.
template <typename T, int kBits>
void OrientedCells(const Sampler<T, kBits>& sampler, const Keypoint& kp, Cells* cells) {
  const float s = kp.scale;
  const float co = std::cos(kp.angle), si = std::sin(kp.angle);
  const float one = static_cast<float>(sampler.kOne);
  // Every cell spans exactly 2 · half in fixed point: equal areas, so a
  // brightness offset cancels exactly.
  const int half = std::max(1, static_cast<int>(0.5f * s * one + 0.5f));
  // The window's extent decides clipping: its corners reach 10√2 s, plus a half cell.
  const float reach = (10.0f * std::sqrt(2.0f) + 0.5f) * s + 1.0f;
  const bool clipped = !sampler.Inside(sampler.Fixed(kp.pt.x - reach), sampler.Fixed(kp.pt.y - reach)) ||
                       !sampler.Inside(sampler.Fixed(kp.pt.x + reach), sampler.Fixed(kp.pt.y + reach));
  cells->clipped = clipped;
  // Cell centres in fixed point: centre(k, l) = origin + k · step_k + l · step_l.
  const float ox = (kp.pt.x + 0.5f) * one, oy = (kp.pt.y + 0.5f) * one;
  const float ux = co * s * one, uy = si * s * one;   // one cell along the keypoint's x axis
  const float vx = -si * s * one, vy = co * s * one;  // one cell along its y axis
  const auto row_origin = [&](int l, float* rx, float* ry) {
    *rx = ox + static_cast<float>(l - 10) * vx - 10.0f * ux;
    *ry = oy + static_cast<float>(l - 10) * vy - 10.0f * uy;
  };
#ifdef TRV_SURF_AVX2
  if constexpr (std::is_same_v<T, uint32_t> && kBits == 4) {
    if (!clipped && HaveAvx2()) {
      std::array<float, kCells * kCells> centre_x, centre_y;
      for (int l = 0; l < kCells; ++l) {
        float rx, ry;
        row_origin(l, &rx, &ry);
        for (int k = 0; k < kCells; ++k) {
          centre_x[static_cast<size_t>(l * kCells + k)] = rx + static_cast<float>(k) * ux;
          centre_y[static_cast<size_t>(l * kCells + k)] = ry + static_cast<float>(k) * uy;
        }
      }
      OrientedCellsInsideAvx2(sampler, centre_x.data(), centre_y.data(), kCells * kCells, half, cells->value.data());
      return;
    }
  }
#endif
  if (!clipped) {
    for (int l = 0; l < kCells; ++l) {
      float rx, ry;
      row_origin(l, &rx, &ry);
      float* out = cells->value.data() + l * kCells;
      for (int k = 0; k < kCells; ++k) {
        // Positive inside the image: truncation rounds like floor.
        const int cx = static_cast<int>(rx + static_cast<float>(k) * ux + 0.5f);
        const int cy = static_cast<int>(ry + static_cast<float>(k) * uy + 0.5f);
        const int x0 = cx - half, x1 = cx + half, y0 = cy - half, y1 = cy + half;
        out[k] = AsFloat(T(sampler.At(x1, y1) - sampler.At(x0, y1) - sampler.At(x1, y0) + sampler.At(x0, y0)));
      }
    }
    return;
  }
  for (int l = 0; l < kCells; ++l) {
    float rx, ry;
    row_origin(l, &rx, &ry);
    float* out = cells->value.data() + l * kCells;
    for (int k = 0; k < kCells; ++k) {
      const int cx = static_cast<int>(std::floor(rx + static_cast<float>(k) * ux + 0.5f));
      const int cy = static_cast<int>(std::floor(ry + static_cast<float>(k) * uy + 0.5f));
      const int x0 = cx - half, x1 = cx + half, y0 = cy - half, y1 = cy + half;
      const float sum = AsFloat(T(sampler.AtClamped(x1, y1) - sampler.AtClamped(x0, y1) - sampler.AtClamped(x1, y0) +
                                  sampler.AtClamped(x0, y0)));
      const float area =
          (sampler.ClampedX(x1) - sampler.ClampedX(x0)) * (sampler.ClampedY(y1) - sampler.ClampedY(y0));
      cells->valid[static_cast<size_t>(l * kCells + k)] = area > 0.0f;
      out[k] = area > 0.0f ? sum / area : 0.0f;
    }
  }
}

// Haar responses in the keypoint frame from the cells, Gaussian-weighted and
// accumulated into the 4 × 4 subregions with separable bilinear weights,
// then normalised to unit length.
void AccumulateDescriptor(const Cells& cells, float* out) {
  const AxisWeights& w = GetAxisWeights();
  std::array<float, 64> desc{};
  for (int j = 0; j < kSamples; ++j) {
    // Per subregion column: Σ dx, Σ dy, Σ |dx|, Σ |dy| over this row of samples.
    std::array<float, 16> row{};
    const float* c0 = cells.value.data() + j * kCells;
    const float* c1 = c0 + kCells;
    for (int i = 0; i < kSamples; ++i) {
      float dx = c0[i + 1] + c1[i + 1] - c0[i] - c1[i];
      float dy = c1[i] + c1[i + 1] - c0[i] - c0[i + 1];
      if (cells.clipped) {
        const char* v0 = cells.valid.data() + j * kCells;
        const char* v1 = v0 + kCells;
        if (!(v0[i] && v0[i + 1] && v1[i] && v1[i + 1])) dx = dy = 0.0f;
      }
      const float ax = std::fabs(dx), ay = std::fabs(dy);
      for (int t = 0; t < 2; ++t) {
        const float wt = w.weight[static_cast<size_t>(i)][static_cast<size_t>(t)];
        float* r = row.data() + 4 * w.bin[static_cast<size_t>(i)][static_cast<size_t>(t)];
        r[0] += wt * dx;
        r[1] += wt * dy;
        r[2] += wt * ax;
        r[3] += wt * ay;
      }
    }
    for (int t = 0; t < 2; ++t) {
      const float wt = w.weight[static_cast<size_t>(j)][static_cast<size_t>(t)];
      float* d = desc.data() + 16 * w.bin[static_cast<size_t>(j)][static_cast<size_t>(t)];
      for (int q = 0; q < 16; ++q) d[q] += wt * row[static_cast<size_t>(q)];
    }
  }
  double norm2 = 0.0;
  for (float x : desc) norm2 += static_cast<double>(x) * x;
  const float inv = norm2 > 0.0 ? static_cast<float>(1.0 / std::sqrt(norm2)) : 0.0f;
  for (size_t q = 0; q < 64; ++q) out[q] = desc[q] * inv;
}

template <typename T>
Features DescribeKeypoints(const SummedAreaTable<T>& sat, std::vector<Keypoint> keypoints, const SurfOptions& o) {
  Features features;
  features.descriptor_type = DescriptorType::kFloatL2;
  features.descriptors.create(static_cast<int>(keypoints.size()), 64, CV_32F);
  ParallelFor(0, static_cast<int64_t>(keypoints.size()), o.num_threads, [&](int64_t i) {
    Keypoint& kp = keypoints[static_cast<size_t>(i)];
    Cells cells;
    WithSampler(sat, kp.scale, [&](const auto& sampler) {
      if (o.upright) {
        kp.angle = 0.0f;
        UprightCells(sampler, kp, &cells);
      } else {
        kp.angle = OrientationWith(sampler, kp);
        OrientedCells(sampler, kp, &cells);
      }
    });
    AccumulateDescriptor(cells, features.descriptors.ptr<float>(static_cast<int>(i)));
  });
  features.keypoints = std::move(keypoints);
  return features;
}

// Calls fn(sat, value_scale) with the integral image for `gray`: uint32 sums
// of 8-bit images, double sums of intensities in [0, 1] otherwise.
template <typename Fn>
auto WithIntegralImage(const cv::Mat& gray, Fn&& fn) {
  TRV_CHECK(!gray.empty() && gray.channels() == 1) << "SURF needs a non-empty single-channel image";
  const int depth = gray.depth();
  TRV_CHECK(depth == CV_8U || depth == CV_16U || depth == CV_32F || depth == CV_64F)
      << "SURF needs a CV_8U, CV_16U, CV_32F or CV_64F image, got depth " << depth;
  if (depth == CV_8U) return fn(IntegralImageU32(gray), 1.0f / 255.0f);
  if (depth == CV_16U) {
    cv::Mat scaled;
    gray.convertTo(scaled, CV_32F, 1.0 / 65535.0);
    return fn(IntegralImage(scaled), 1.0f);
  }
  return fn(IntegralImage(gray), 1.0f);
}

void CheckMask(const cv::Mat& gray, const cv::Mat& mask) {
  TRV_CHECK(mask.empty() || (mask.type() == CV_8U && mask.size() == gray.size()))
      << "feature mask must be CV_8U of the image size";
}

template <typename T>
SurfBoxHessian BoxHessianAt(const SummedAreaTable<T>& sat, int x, int y, int filter_size, float value_scale) {
  TRV_CHECK(filter_size >= 9 && filter_size % 3 == 0 && (filter_size / 3) % 2 == 1)
      << "SURF filter side must be 3 l with l odd >= 3, got " << filter_size;
  const int h = (filter_size - 1) / 2;
  TRV_CHECK(x >= h && y >= h && x + h < sat.cols() && y + h < sat.rows())
      << "SURF filter of side " << filter_size << " at (" << x << ", " << y << ") leaves the image";
  const HessianKernel k = MakeHessianKernel(filter_size, sat.stride(), value_scale);
  return EvalHessian(sat.data() + static_cast<ptrdiff_t>(y) * sat.stride() + x, k);
}

}  // namespace

SurfBoxHessian ComputeSurfBoxHessian(const IntegralImageU32& sat, int x, int y, int filter_size, float value_scale) {
  return BoxHessianAt(sat, x, y, filter_size, value_scale);
}

SurfBoxHessian ComputeSurfBoxHessian(const IntegralImage& sat, int x, int y, int filter_size, float value_scale) {
  return BoxHessianAt(sat, x, y, filter_size, value_scale);
}

// ----------------------------------------------------------------------------
// SurfExtractor

SurfExtractor::SurfExtractor(const SurfOptions& options) : options_(options) { options_.Check(); }

Features SurfExtractor::Extract(const cv::Mat& gray, const cv::Mat& mask) const {
  CheckMask(gray, mask);
  return WithIntegralImage(gray, [&](const auto& sat, float value_scale) {
    return DescribeKeypoints(sat, DetectKeypoints(sat, value_scale, options_, mask), options_);
  });
}

std::vector<Keypoint> SurfExtractor::Detect(const cv::Mat& gray, const cv::Mat& mask) const {
  CheckMask(gray, mask);
  return WithIntegralImage(gray, [&](const auto& sat, float value_scale) {
    return DetectKeypoints(sat, value_scale, options_, mask);
  });
}

Features SurfExtractor::Describe(const cv::Mat& gray, std::vector<Keypoint> keypoints) const {
  for (const Keypoint& kp : keypoints) {
    TRV_CHECK(kp.scale > 0.0f && std::isfinite(kp.pt.x) && std::isfinite(kp.pt.y))
        << "SURF descriptor needs a finite position and a positive scale";
  }
  return WithIntegralImage(gray, [&](const auto& sat, float) {
    return DescribeKeypoints(sat, std::move(keypoints), options_);
  });
}

}  // namespace traverse
