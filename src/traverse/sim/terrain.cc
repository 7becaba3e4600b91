#include "traverse/sim/terrain.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <utility>

#include <fmt/format.h>

#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace traverse::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Cache geometry: 16 m blocks of 8 × 8 tiles of 2 m, each of 8 × 8 bins of 25 cm.
constexpr double kBlockSize = 16.0;
constexpr int kTilesPerBlock = 8;
constexpr double kTileSize = kBlockSize / kTilesPerBlock;
constexpr int kBinsPerTile = 8;
constexpr double kBinSize = kTileSize / kBinsPerTile;
// Every bound holds on its cell grown by this much, so a ray segment that
// rounding assigns to a neighbouring cell is still covered [m].
constexpr double kBoundMargin = 1e-3;
// A hit is reported where the ray is within this height of the surface [m].
constexpr double kHitTolerance = 1e-9;
constexpr int kMaxMarchSteps = 100000;

// Troughs: smooth-maximum exponent and the edge-lookup grid.
constexpr double kTroughNormExponent = 6.0;
constexpr double kEdgeCellSize = 4.0;
// K1, K2 (see ProfileSlopeConstant) of the trough profile (1 − s)².
constexpr double kTroughK1 = 1.5397;  // 4/(3√3), at s = 1/3
constexpr double kTroughK2 = 8.0;

// Rock shape parameters (the ranges the generator draws from).
constexpr double kRockAspectMax = 1.8;   // a / b in [1, 1.8]
constexpr double kRockTiltMax = 0.15;    // each tilt component in [−0.15, 0.15]
constexpr double kRockLobeHeightMax = 0.5;
constexpr double kMeanSqrtAspect = 1.1789;  // E[√e], e uniform in [1, 1.8]

// Seeds of the independent random fields.
enum Stream : uint64_t {
  kStreamUndulation = 1, kStreamHummocks, kStreamRoughness, kStreamSites, kStreamTroughs, kStreamRocks,
  kStreamAlbedoLarge, kStreamAlbedoMedium, kStreamAlbedoFine, kStreamGravel, kStreamRockTexture, kStreamCracks,
};
uint64_t StreamSeed(uint64_t seed, Stream s) { return HashCoords(seed, static_cast<int64_t>(s)); }

inline double Smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}
// Weight of a texture layer of feature size `scale` for a footprint (0 when
// the layer is finer than the footprint, 1 when twice as coarse).
inline double LayerWeight(double scale, double footprint) {
  const double r = scale / footprint;
  if (r >= 2.0) return 1.0;
  if (r <= 1.0) return 0.0;
  return Smoothstep(1.0, 2.0, r);
}

// Cellular "gravel": a random brightness per cell and darker gaps between
// cells, faded to its mean when the cells are below the footprint. The
// layers of the fines: cell size [m], contrast (times gravel_contrast) and
// gap depth.
struct GravelSpec {
  double scale, contrast, gap;
};
constexpr std::array<GravelSpec, 3> kGravel{{{0.03, 1.6, 0.12}, {0.012, 1.4, 0.12}, {0.004, 1.0, 0.1}}};

inline double GravelMean(double contrast, double gap, double gap_mean) {
  // E[exp(c v³)] for v uniform on [−1, 1], to second order: 1 + c²/14.
  return (1.0 + contrast * contrast / 14.0) * (1.0 - gap * (1.0 - gap_mean) / 0.4);
}
// Brightness of the grain of cell hash `id`: a cubed uniform, so most grains
// are near the median and a few much brighter or darker.
inline double GrainBrightness(uint64_t id, double contrast) {
  const double v0 = 2.0 * UnitFromHash(id) - 1.0;
  const double v = v0 * v0 * v0;
  return std::exp(contrast * v);
}
// A layer of weight w > 0 at a point of cellular sample c, in a grain of that brightness.
inline double GravelBlend(const CellularSample& c, double brightness, double gap, double w, double mean) {
  const double layer = brightness * (1.0 - gap * (1.0 - Smoothstep(0.0, 0.25, c.f2 - c.f1)));
  return w * layer + (1.0 - w) * mean;
}
inline double GravelLayer(double x, double y, double scale, double contrast, double gap, double gap_mean, uint64_t seed,
                          double footprint) {
  const double w = LayerWeight(scale, footprint);
  const double mean = GravelMean(contrast, gap, gap_mean);
  if (w <= 0.0) return mean;
  const CellularSample c = Cellular(x / scale, y / scale, seed);
  return GravelBlend(c, GrainBrightness(c.id, contrast), gap, w, mean);
}

// P_m(s) = (1 − s^m)² and its first two derivatives in s.
struct Profile {
  double p, dp, ddp;
};
inline Profile RockProfile(int shape, double s) {
  double q, dq, ddq;
  switch (shape) {
    case 0: q = s; dq = 1.0; ddq = 0.0; break;
    case 1: {
      const double r = std::sqrt(s);
      q = s * r; dq = 1.5 * r; ddq = r > 0.0 ? 0.75 / r : 0.0;
      break;
    }
    case 2: q = s * s; dq = 2.0 * s; ddq = 2.0; break;
    default: q = s * s * s; dq = 3.0 * s * s; ddq = 6.0 * s; break;
  }
  const double one = 1.0 - q;
  return {one * one, -2.0 * one * dq, 2.0 * dq * dq - 2.0 * one * ddq};
}

struct ProfileConstants {
  std::array<double, 4> k1{}, k2{};
  ProfileConstants() {
    // Dense sampling of smooth 1D functions on [0, 1], rounded up by 2 %.
    constexpr int kSamples = 20000;
    for (int m = 0; m < 4; ++m) {
      double a = 0.0, b = 0.0;
      for (int i = 0; i <= kSamples; ++i) {
        const double s = static_cast<double>(i) / kSamples;
        const Profile p = RockProfile(m, s);
        a = std::max(a, 2.0 * std::sqrt(s) * std::abs(p.dp));
        // 4s|P″| is finite at s = 0 for every m (for m = 1.5 it is 6√s(1 − q)).
        b = std::max(b, 4.0 * s * std::abs(p.ddp) + 2.0 * std::abs(p.dp));
      }
      k1[static_cast<size_t>(m)] = 1.02 * a;
      k2[static_cast<size_t>(m)] = 1.02 * b;
    }
  }
};
const ProfileConstants& Constants() {
  static const ProfileConstants c;
  return c;
}

// Distance from point p to the rectangle [x0, x1] × [y0, y1] (0 inside).
inline double DistanceToRect(double px, double py, double x0, double y0, double x1, double y1) {
  const double dx = std::max({x0 - px, 0.0, px - x1});
  const double dy = std::max({y0 - py, 0.0, py - y1});
  return std::hypot(dx, dy);
}

// Visits the cells [i_lo, i_hi) × [j_lo, j_hi) of a grid (origin g, cell
// size `cell`) crossed by the horizontal projection of o + t d for t in
// [t0, t1], in order of t; visit(i, j, t_in, t_out) returns true to stop.
// Returns true if a visit stopped the walk.
template <typename Visit>
bool WalkGrid(double gx, double gy, double cell, int64_t i_lo, int64_t i_hi, int64_t j_lo, int64_t j_hi, double ox,
              double oy, double dx, double dy, double t0, double t1, Visit&& visit) {
  const double px = ox + dx * t0;
  const double py = oy + dy * t0;
  int64_t i = std::clamp(static_cast<int64_t>(std::floor((px - gx) / cell)), i_lo, i_hi - 1);
  int64_t j = std::clamp(static_cast<int64_t>(std::floor((py - gy) / cell)), j_lo, j_hi - 1);
  const int si = dx > 0.0 ? 1 : (dx < 0.0 ? -1 : 0);
  const int sj = dy > 0.0 ? 1 : (dy < 0.0 ? -1 : 0);
  const auto next_x = [&](int64_t k) { return si == 0 ? kInf : (gx + static_cast<double>(si > 0 ? k + 1 : k) * cell - ox) / dx; };
  const auto next_y = [&](int64_t k) { return sj == 0 ? kInf : (gy + static_cast<double>(sj > 0 ? k + 1 : k) * cell - oy) / dy; };
  double tx = next_x(i);
  double ty = next_y(j);
  double t = t0;
  for (;;) {
    const double te = std::max(t, std::min({tx, ty, t1}));
    if (visit(i, j, t, te)) return true;
    if (te >= t1) return false;
    if (tx <= ty) {
      i += si;
      if (i < i_lo || i >= i_hi) return false;
      t = te;
      tx = next_x(i);
    } else {
      j += sj;
      if (j < j_lo || j >= j_hi) return false;
      t = te;
      ty = next_y(j);
    }
  }
}

void Require(bool ok, const char* field, const std::string& expectation) {
  if (!ok) throw Error("TerrainOptions", field, expectation);
}

}  // namespace

// ---------------------------------------------------------------------------
// Internal types.

struct Terrain::Edge {
  Eigen::Vector2d a, b, dir;
  double length = 0.0;
  double depth = 0.0;
  double half_width = 0.0;
  double inv_r2 = 0.0;
  double slope = 0.0;      // bound of |∇v|
  double curvature = 0.0;  // bound of ‖∇²v‖
  double curvature_scale = 0.0;  // depth / half_width², for the smooth-maximum bound
};

// Rock parameters are rounded to float when generated, and every use (shape,
// bounds, GT lists) reads the stored values, so the model is exactly these.
struct Terrain::RockShape {
  double cx = 0.0, cy = 0.0;
  float reach = 0.0f;          // bounding-circle radius, >= 1 / inv_a
  float inv_a = 0.0f, inv_b = 0.0f;  // inverse semi-axes, a >= b
  float cos_t = 1.0f, sin_t = 0.0f;
  float h = 0.0f;
  float tilt_x = 0.0f, tilt_y = 0.0f;
  float lobe_x = 0.0f, lobe_y = 0.0f, lobe_inv_r2 = 0.0f, lobe_h = 0.0f;  // in the rock's axes; lobe_h = 0: none
  float albedo = 0.3f;
  float diameter = 0.0f;
  float max_height = 0.0f;
  float slope_bound = 0.0f;
  float curvature_bound = 0.0f;
  uint64_t id = 0;
  int shape = 0;
};

struct Terrain::Bin {
  double z_max = -kInf;         // bound of Height over the bin
  double ground_z_max = -kInf;  // bound of Height without rocks
  // A tighter bound of Height without rocks: the plane
  // plane_z + plane_gx (x − x_c) + plane_gy (y − y_c) over the bin (centre c).
  double plane_z = kInf;
  double plane_gx = 0.0, plane_gy = 0.0;
  float slope = 0.0f;           // bounds of |∇| and ‖∇²‖ of Height without rocks
  float curvature = 0.0f;
  uint32_t begin = 0;  // into Tile::bin_rocks
  uint16_t count = 0;
  bool troughs = true;  // false: no trough reaches the bin (T = 0 there)
};

struct Terrain::Tile {
  std::vector<RockShape> rocks;
  std::vector<uint16_t> bin_rocks;
  std::array<Bin, kBinsPerTile * kBinsPerTile> bins;
  double z_max = -kInf;
  double x0 = 0.0, y0 = 0.0;
};

class Terrain::PointNoise {
 public:
  explicit PointNoise(const Terrain& t) : t_(t) {}
  NoiseSample Undulation(double x, double y) const { return t_.undulation_.ValueAndGradient(x, y); }
  NoiseSample Hummocks(double x, double y) const { return t_.hummocks_.ValueAndGradient(x, y); }
  NoiseSample Roughness(double x, double y) const { return t_.roughness_.ValueAndGradient(x, y); }
  double AlbedoLarge(double x, double y) const { return t_.albedo_large_.Value(x, y); }
  double AlbedoMedium(double x, double y, double fp) const { return t_.albedo_medium_.FilteredValue(x, y, fp); }
  double AlbedoFine(double x, double y, double fp) const { return t_.albedo_fine_.FilteredValue(x, y, fp); }
  // Gravel layer `layer` (kGravel) of the fines.
  double Gravel(int layer, double x, double y, double fp) const {
    const GravelSpec& g = kGravel[static_cast<size_t>(layer)];
    return GravelLayer(x, y, g.scale, g.contrast * t_.options_.gravel_contrast, g.gap, t_.gravel_gap_mean_,
                       StreamSeed(t_.options_.seed, kStreamGravel) + static_cast<uint64_t>(layer), fp);
  }

 private:
  const Terrain& t_;
};

// The noise fields at the samples (x[i], y), i < n, of one row of a grid at
// footprint fp, computed for the whole row at once (Fbm's row functions,
// CellularRow) and handed to the model one sample at a time (At).
class Terrain::RowNoise {
 public:
  RowNoise(const Terrain& t, int n, double fp) : t_(t), n_(static_cast<size_t>(n)), fp_(fp) {
    for (std::vector<double>* f : {&undulation_, &undulation_dx_, &undulation_dy_, &hummocks_, &hummocks_dx_,
                                   &hummocks_dy_, &roughness_, &roughness_dx_, &roughness_dy_, &albedo_large_,
                                   &albedo_medium_, &albedo_fine_, &scaled_x_}) {
      f->resize(n_);
    }
    for (std::vector<double>& g : gravel_) g.resize(n_);
    cells_.resize(n_);
  }

  void Compute(const double* x, double y) {
    if (n_ == 0) return;
    const int n = static_cast<int>(n_);
    t_.undulation_.ValueAndGradientRow(x, y, n, undulation_.data(), undulation_dx_.data(), undulation_dy_.data());
    t_.hummocks_.ValueAndGradientRow(x, y, n, hummocks_.data(), hummocks_dx_.data(), hummocks_dy_.data());
    t_.roughness_.ValueAndGradientRow(x, y, n, roughness_.data(), roughness_dx_.data(), roughness_dy_.data());
    t_.albedo_large_.ValueRow(x, y, n, albedo_large_.data());
    t_.albedo_medium_.FilteredValueRow(x, y, n, fp_, albedo_medium_.data());
    t_.albedo_fine_.FilteredValueRow(x, y, n, fp_, albedo_fine_.data());
    for (size_t layer = 0; layer < kGravel.size(); ++layer) {
      // As PointNoise::Gravel.
      const GravelSpec& spec = kGravel[layer];
      const double contrast = spec.contrast * t_.options_.gravel_contrast;
      const double w = LayerWeight(spec.scale, fp_);
      const double mean = GravelMean(contrast, spec.gap, t_.gravel_gap_mean_);
      std::vector<double>& out = gravel_[layer];
      if (w <= 0.0) {
        std::fill(out.begin(), out.end(), mean);
        continue;
      }
      for (size_t i = 0; i < n_; ++i) scaled_x_[i] = x[i] / spec.scale;
      CellularRow(scaled_x_.data(), y / spec.scale, n,
                  StreamSeed(t_.options_.seed, kStreamGravel) + static_cast<uint64_t>(layer), cells_.data());
      // Neighbouring samples mostly lie in the same grain.
      uint64_t grain = cells_[0].id;
      double brightness = GrainBrightness(grain, contrast);
      for (size_t i = 0; i < n_; ++i) {
        if (cells_[i].id != grain) {
          grain = cells_[i].id;
          brightness = GrainBrightness(grain, contrast);
        }
        out[i] = GravelBlend(cells_[i], brightness, spec.gap, w, mean);
      }
    }
  }

  // The fields at sample i of the last row computed, as PointNoise gives
  // them at that sample's (x, y) and footprint (the arguments, which are
  // those, are not used).
  class At {
   public:
    At(const RowNoise& row, size_t i) : row_(row), i_(i) {}
    NoiseSample Undulation(double, double) const {
      return {row_.undulation_[i_], {row_.undulation_dx_[i_], row_.undulation_dy_[i_]}};
    }
    NoiseSample Hummocks(double, double) const {
      return {row_.hummocks_[i_], {row_.hummocks_dx_[i_], row_.hummocks_dy_[i_]}};
    }
    NoiseSample Roughness(double, double) const {
      return {row_.roughness_[i_], {row_.roughness_dx_[i_], row_.roughness_dy_[i_]}};
    }
    double AlbedoLarge(double, double) const { return row_.albedo_large_[i_]; }
    double AlbedoMedium(double, double, double) const { return row_.albedo_medium_[i_]; }
    double AlbedoFine(double, double, double) const { return row_.albedo_fine_[i_]; }
    double Gravel(int layer, double, double, double) const { return row_.gravel_[static_cast<size_t>(layer)][i_]; }

   private:
    const RowNoise& row_;
    size_t i_;
  };

 private:
  const Terrain& t_;
  size_t n_;
  double fp_;
  std::vector<double> undulation_, undulation_dx_, undulation_dy_, hummocks_, hummocks_dx_, hummocks_dy_, roughness_,
      roughness_dx_, roughness_dy_, albedo_large_, albedo_medium_, albedo_fine_;
  std::array<std::vector<double>, kGravel.size()> gravel_;
  std::vector<double> scaled_x_;
  std::vector<CellularSample> cells_;
};

namespace {

// Value and gradient of rock r at (x, y); false (and nothing added) outside its footprint.
inline bool AddRock(const Terrain::RockShape& r, double x, double y, NoiseSample* out) {
  const double dx = x - r.cx;
  const double dy = y - r.cy;
  const double qx = r.cos_t * dx + r.sin_t * dy;
  const double qy = -r.sin_t * dx + r.cos_t * dy;
  const double ux = qx * r.inv_a;
  const double uy = qy * r.inv_b;
  const double s = ux * ux + uy * uy;
  if (s >= 1.0) return false;
  const Profile p = RockProfile(r.shape, s);
  const double g = 1.0 + r.tilt_x * ux + r.tilt_y * uy;
  double value = r.h * p.p * g;
  // d/dq of h P(s) g: h (P′ ∇s g + P ∇g), ∇s = (2 qx / a², 2 qy / b²).
  double gqx = r.h * (p.dp * 2.0 * ux * r.inv_a * g + p.p * r.tilt_x * r.inv_a);
  double gqy = r.h * (p.dp * 2.0 * uy * r.inv_b * g + p.p * r.tilt_y * r.inv_b);
  if (r.lobe_h > 0.0) {
    const double lx = qx - r.lobe_x;
    const double ly = qy - r.lobe_y;
    const double s2 = (lx * lx + ly * ly) * r.lobe_inv_r2;
    if (s2 < 1.0) {
      const double one = 1.0 - s2;
      value += r.lobe_h * one * one;
      const double k = -4.0 * r.lobe_h * one * r.lobe_inv_r2;
      gqx += k * lx;
      gqy += k * ly;
    }
  }
  out->value += value;
  // Back to the site frame: ∇_p = R(θ) ∇_q.
  out->gradient.x() += r.cos_t * gqx - r.sin_t * gqy;
  out->gradient.y() += r.sin_t * gqx + r.cos_t * gqy;
  return true;
}

// Rock height alone (no gradient), 0 outside.
inline double RockHeight(const Terrain::RockShape& r, double x, double y) {
  NoiseSample s;
  AddRock(r, x, y, &s);
  return s.value;
}

// Priority for thinning: the larger rock wins, ties broken by id.
inline bool Outranks(const Terrain::RockShape& a, const Terrain::RockShape& b) {
  return a.diameter > b.diameter || (a.diameter == b.diameter && a.id > b.id);
}

// The rock-free ground (U − T + N, with gradient) at the hit the calling
// thread's last IntersectRay returned, keyed by terrain and point: the
// renderer asks for the normal at exactly that point next, and the march
// has just evaluated it. HeightAndGradient adds the rocks itself, so a hit
// gives the same bits as a fresh evaluation (where no trough reaches a bin,
// T is exactly 0 whichever flag the march used).
struct GroundCache {
  uint64_t terrain = 0;  // Terrain::id_; 0: empty
  double x = 0.0, y = 0.0;
  NoiseSample ground;
};
thread_local GroundCache t_ground_cache;
std::atomic<uint64_t> g_next_terrain_id{1};

Rock ToRock(const Terrain::RockShape& r) {
  Rock out;
  out.center = {r.cx, r.cy};
  const double a = 1.0 / static_cast<double>(r.inv_a), b = 1.0 / static_cast<double>(r.inv_b);
  out.radius_m = std::sqrt(a * b);
  out.height_m = r.max_height;
  out.albedo = r.albedo;
  out.semi_major_m = a;
  out.semi_minor_m = b;
  out.orientation_rad = std::atan2(r.sin_t, r.cos_t);
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------
// Options.

void ApplyRelief(TerrainRelief relief, TerrainOptions* o) {
  const TerrainOptions defaults;
  const bool rough = relief == TerrainRelief::kRough;
  o->trough_depth_min_m = rough ? 0.2 : defaults.trough_depth_min_m;
  o->trough_depth_max_m = rough ? 0.6 : defaults.trough_depth_max_m;
  o->trough_width_min_m = rough ? 1.0 : defaults.trough_width_min_m;
  o->trough_width_max_m = rough ? 3.0 : defaults.trough_width_max_m;
  o->trough_max_side_slope_deg = rough ? 90.0 : defaults.trough_max_side_slope_deg;
}

void ApplyRockField(RockField rocks, TerrainOptions* o) {
  const TerrainOptions defaults;
  const bool boulders = rocks == RockField::kBoulders;
  o->rock_diameter_max_m = boulders ? 1.2 : defaults.rock_diameter_max_m;
  o->rock_size_exponent = boulders ? 2.0 : defaults.rock_size_exponent;
  o->rock_cover_fraction = boulders ? 0.14 : defaults.rock_cover_fraction;
  o->rock_height_ratio_min = boulders ? 0.35 : defaults.rock_height_ratio_min;
  o->rock_height_ratio_max = boulders ? 0.9 : defaults.rock_height_ratio_max;
  o->rock_plateau_fraction = boulders ? 0.7 : defaults.rock_plateau_fraction;
}

void TerrainOptions::Check() const {
  const Bounds2d& b = bounds;
  Require(std::isfinite(b.x_min) && std::isfinite(b.x_max) && std::isfinite(b.y_min) && std::isfinite(b.y_max) &&
              b.x_min < b.x_max && b.y_min < b.y_max && b.x_max - b.x_min <= 1e5 && b.y_max - b.y_min <= 1e5,
          "bounds", fmt::format("a non-empty finite rectangle at most 100 km across, got x [{}, {}], y [{}, {}]", b.x_min,
                                b.x_max, b.y_min, b.y_max));
  Require(margin_m >= 0.0 && margin_m <= 2000.0, "margin_m", fmt::format("a margin in [0, 2000] m, got {}", margin_m));
  Require(undulation_amplitude_m >= 0.0 && undulation_amplitude_m <= 50.0, "undulation_amplitude_m",
          fmt::format("an amplitude in [0, 50] m, got {}", undulation_amplitude_m));
  Require(undulation_wavelength_m >= 5.0 && undulation_wavelength_m <= 1e5, "undulation_wavelength_m",
          fmt::format("a wavelength in [5, 1e5] m, got {}", undulation_wavelength_m));
  Require(hummock_amplitude_m >= 0.0 && hummock_amplitude_m <= 1.0, "hummock_amplitude_m",
          fmt::format("an amplitude in [0, 1] m, got {}", hummock_amplitude_m));
  Require(hummock_wavelength_m >= 0.2 && hummock_wavelength_m <= 100.0, "hummock_wavelength_m",
          fmt::format("a wavelength in [0.2, 100] m, got {}", hummock_wavelength_m));
  Require(polygon_size_m >= 2.0 && polygon_size_m <= 500.0, "polygon_size_m",
          fmt::format("a cell size in [2, 500] m, got {}", polygon_size_m));
  Require(polygon_jitter >= 0.0 && polygon_jitter <= 0.45, "polygon_jitter",
          fmt::format("a fraction in [0, 0.45], got {}", polygon_jitter));
  Require(trough_depth_min_m >= 0.0 && trough_depth_min_m <= trough_depth_max_m && trough_depth_max_m <= 5.0,
          "trough_depth_min_m",
          fmt::format("0 <= trough_depth_min_m <= trough_depth_max_m <= 5 m, got {} and {}", trough_depth_min_m,
                      trough_depth_max_m));
  Require(trough_width_min_m > 0.0 && trough_width_min_m <= trough_width_max_m &&
              trough_width_max_m <= 0.5 * polygon_size_m,
          "trough_width_min_m",
          fmt::format("0 < trough_width_min_m <= trough_width_max_m <= polygon_size_m / 2, got {} and {}",
                      trough_width_min_m, trough_width_max_m));
  Require(trough_max_side_slope_deg > 0.0 && trough_max_side_slope_deg <= 90.0, "trough_max_side_slope_deg",
          fmt::format("a slope in (0, 90] deg, got {}", trough_max_side_slope_deg));
  Require(rock_plateau_fraction >= 0.0 && rock_plateau_fraction <= 1.0, "rock_plateau_fraction",
          fmt::format("a fraction in [0, 1], got {}", rock_plateau_fraction));
  Require(rock_cover_fraction >= 0.0 && rock_cover_fraction <= 0.4, "rock_cover_fraction",
          fmt::format("a fraction in [0, 0.4], got {}", rock_cover_fraction));
  Require(rock_diameter_min_m >= 0.005 && rock_diameter_min_m < rock_diameter_max_m && rock_diameter_max_m <= 4.0,
          "rock_diameter_min_m",
          fmt::format("0.005 <= rock_diameter_min_m < rock_diameter_max_m <= 4 m, got {} and {}", rock_diameter_min_m,
                      rock_diameter_max_m));
  Require(rock_size_exponent > 0.0 && rock_size_exponent <= 6.0, "rock_size_exponent",
          fmt::format("an exponent in (0, 6], got {}", rock_size_exponent));
  Require(rock_height_ratio_min > 0.0 && rock_height_ratio_min <= rock_height_ratio_max &&
              rock_height_ratio_max <= 1.5,
          "rock_height_ratio_min",
          fmt::format("0 < rock_height_ratio_min <= rock_height_ratio_max <= 1.5, got {} and {}",
                      rock_height_ratio_min, rock_height_ratio_max));
  Require(rock_albedo > 0.0 && rock_albedo < 1.0, "rock_albedo", fmt::format("an albedo in (0, 1), got {}", rock_albedo));
  Require(rock_albedo_spread >= 0.0 && rock_albedo_spread <= 2.0, "rock_albedo_spread",
          fmt::format("a spread in [0, 2], got {}", rock_albedo_spread));
  Require(roughness_amplitude_m >= 0.0 && roughness_amplitude_m <= 0.05, "roughness_amplitude_m",
          fmt::format("an amplitude in [0, 0.05] m, got {}", roughness_amplitude_m));
  Require(roughness_wavelength_m >= 0.005 && roughness_wavelength_m <= 10.0, "roughness_wavelength_m",
          fmt::format("a wavelength in [0.005, 10] m, got {}", roughness_wavelength_m));
  Require(roughness_octaves >= 1 && roughness_octaves <= 8, "roughness_octaves",
          fmt::format("1 to 8 octaves, got {}", roughness_octaves));
  Require(ground_albedo > 0.0 && ground_albedo < 1.0, "ground_albedo",
          fmt::format("an albedo in (0, 1), got {}", ground_albedo));
  Require(albedo_variation >= 0.0 && albedo_variation <= 2.0, "albedo_variation",
          fmt::format("a value in [0, 2], got {}", albedo_variation));
  Require(gravel_contrast >= 0.0 && gravel_contrast <= 0.95, "gravel_contrast",
          fmt::format("a contrast in [0, 0.95], got {}", gravel_contrast));
  Require(trough_albedo_factor > 0.0 && trough_albedo_factor <= 2.0, "trough_albedo_factor",
          fmt::format("a factor in (0, 2], got {}", trough_albedo_factor));
  Require(std::isfinite(flat_height_m) && std::abs(flat_height_m) <= 1e4, "flat_height_m",
          fmt::format("a finite height within ±1e4 m, got {}", flat_height_m));
  Require(flat_roughness_m >= 0.0 && flat_roughness_m <= 0.00035, "flat_roughness_m",
          fmt::format("an amplitude in [0, 0.00035] m (at most 1 mm peak to peak), got {}", flat_roughness_m));
  Require(flat_albedo > 0.0 && flat_albedo < 1.0, "flat_albedo", fmt::format("an albedo in (0, 1), got {}", flat_albedo));
  Require(paving_joint_spacing_m == 0.0 || (paving_joint_spacing_m >= 0.2 && paving_joint_spacing_m <= 20.0),
          "paving_joint_spacing_m", fmt::format("0 or a spacing in [0.2, 20] m, got {}", paving_joint_spacing_m));
}

double Terrain::ProfileSlopeConstant(int shape) { return Constants().k1[static_cast<size_t>(shape)]; }
double Terrain::ProfileCurvatureConstant(int shape) { return Constants().k2[static_cast<size_t>(shape)]; }

// ---------------------------------------------------------------------------
// Construction.

Terrain::Terrain(const TerrainOptions& options) : options_(options) {
  options_.Check();
  id_ = g_next_terrain_id.fetch_add(1, std::memory_order_relaxed);
  const TerrainOptions& o = options_;
  const bool polygons = o.kind == TerrainKind::kPolygons;

  // Domain snapped outward to the block grid.
  x0_ = std::floor((o.bounds.x_min - o.margin_m) / kBlockSize) * kBlockSize;
  y0_ = std::floor((o.bounds.y_min - o.margin_m) / kBlockSize) * kBlockSize;
  num_blocks_x_ = static_cast<int64_t>(std::ceil((o.bounds.x_max + o.margin_m - x0_) / kBlockSize));
  num_blocks_y_ = static_cast<int64_t>(std::ceil((o.bounds.y_max + o.margin_m - y0_) / kBlockSize));
  num_tiles_x_ = num_blocks_x_ * kTilesPerBlock;
  num_tiles_y_ = num_blocks_y_ * kTilesPerBlock;
  tiles_ = std::make_unique<std::atomic<const Tile*>[]>(static_cast<size_t>(num_tiles_x_ * num_tiles_y_));
  for (int64_t k = 0; k < num_tiles_x_ * num_tiles_y_; ++k) tiles_[static_cast<size_t>(k)].store(nullptr);
  tile_bounds_ = std::make_unique<TileBoundSlot[]>(static_cast<size_t>(num_tiles_x_ * num_tiles_y_));

  if (polygons) {
    undulation_ = Fbm({.wavelength_m = o.undulation_wavelength_m, .octaves = 2, .gain = 0.45,
                       .amplitude = o.undulation_amplitude_m},
                      StreamSeed(o.seed, kStreamUndulation));
    hummocks_ = Fbm({.wavelength_m = o.hummock_wavelength_m, .octaves = 1, .amplitude = o.hummock_amplitude_m},
                    StreamSeed(o.seed, kStreamHummocks));
    roughness_ = Fbm({.wavelength_m = o.roughness_wavelength_m, .octaves = o.roughness_octaves, .gain = 0.5,
                      .amplitude = o.roughness_amplitude_m},
                     StreamSeed(o.seed, kStreamRoughness));
    albedo_large_ = Fbm({.wavelength_m = 8.0, .octaves = 3, .gain = 0.5}, StreamSeed(o.seed, kStreamAlbedoLarge));
    albedo_medium_ = Fbm({.wavelength_m = 0.5, .octaves = 3, .gain = 0.6}, StreamSeed(o.seed, kStreamAlbedoMedium));
    albedo_fine_ = Fbm({.wavelength_m = 0.004, .octaves = 2, .gain = 0.6}, StreamSeed(o.seed, kStreamAlbedoFine));
    rock_texture_ = Fbm({.wavelength_m = 0.05, .octaves = 4, .gain = 0.6}, StreamSeed(o.seed, kStreamRockTexture));
  } else {
    roughness_ = Fbm({.wavelength_m = 0.012, .octaves = 3, .gain = 0.5, .amplitude = o.flat_roughness_m},
                     StreamSeed(o.seed, kStreamRoughness));
    albedo_large_ = Fbm({.wavelength_m = 1.5, .octaves = 3, .gain = 0.5}, StreamSeed(o.seed, kStreamAlbedoLarge));
    albedo_medium_ = Fbm({.wavelength_m = 0.4, .octaves = 6, .gain = 0.75}, StreamSeed(o.seed, kStreamAlbedoMedium));
    albedo_fine_ = Fbm({.wavelength_m = 0.003, .octaves = 2, .gain = 0.6}, StreamSeed(o.seed, kStreamAlbedoFine));
    rock_texture_ = Fbm({.wavelength_m = 2.0, .octaves = 2, .gain = 0.5}, StreamSeed(o.seed, kStreamCracks));
  }
  undulation_slope_ = undulation_.SlopeBound() + hummocks_.SlopeBound();
  undulation_curvature_ = undulation_.CurvatureBound() + hummocks_.CurvatureBound();
  roughness_bound_ = roughness_.ValueBound();

  // Mean of the gravel gap factor (see PolygonAlbedo), for filtering.
  {
    double sum = 0.0;
    constexpr int kN = 64;
    for (int j = 0; j < kN; ++j) {
      for (int i = 0; i < kN; ++i) {
        const CellularSample c = Cellular((i + 0.5) * 8.0 / kN, (j + 0.5) * 8.0 / kN, 12345);
        sum += 1.0 - 0.4 * (1.0 - Smoothstep(0.0, 0.25, c.f2 - c.f1));
      }
    }
    gravel_gap_mean_ = sum / (kN * kN);
  }

  if (polygons) {
    rock_density_ = CandidateDensity(&rock_exponent_);
    const double half_max = 0.5 * o.rock_diameter_max_m;
    rock_reach_m_ = half_max * std::sqrt(kRockAspectMax);
    const double height_factor = (1.0 + kRockTiltMax * std::sqrt(2.0) + kRockLobeHeightMax) * (1.0 + 1e-5);
    rock_max_height_ = rock_density_ > 0.0 ? o.rock_height_ratio_max * half_max * height_factor : 0.0;
    rock_split_m_ = std::clamp(0.08, o.rock_diameter_min_m, o.rock_diameter_max_m);
    const double b = rock_exponent_;
    const double all = std::pow(o.rock_diameter_min_m, -b) - std::pow(o.rock_diameter_max_m, -b);
    rock_class_fraction_[0] = (std::pow(o.rock_diameter_min_m, -b) - std::pow(rock_split_m_, -b)) / all;
    rock_class_fraction_[1] = 1.0 - rock_class_fraction_[0];
    small_rock_max_height_ = rock_density_ > 0.0 ? o.rock_height_ratio_max * 0.5 * rock_split_m_ * height_factor : 0.0;
    BuildPolygons();
  }
  BuildBlockBounds();
}

Terrain::~Terrain() { ClearCache(); }

void Terrain::ClearCache() {
  for (int64_t k = 0; k < num_tiles_x_ * num_tiles_y_; ++k) {
    delete tiles_[static_cast<size_t>(k)].exchange(nullptr);
  }
  num_tiles_.store(0);
  cache_bytes_.store(0);
}

namespace {

// Mean of log D under the truncated power law N(> D) ∝ D^−b on [lo, hi]
// (log D is the sufficient statistic of b, so matching it is the MLE).
double MeanLogDiameter(double b, double lo, double hi) {
  constexpr int kN = 400;
  double num = 0.0, den = 0.0;
  for (int k = 0; k < kN; ++k) {
    const double ld = std::log(lo) + (std::log(hi) - std::log(lo)) * (k + 0.5) / kN;
    const double w = std::exp(-b * ld);
    num += w * ld;
    den += w;
  }
  return num / den;
}

}  // namespace

double Terrain::CandidateDensity(double* candidate_exponent) const {
  const TerrainOptions& o = options_;
  *candidate_exponent = o.rock_size_exponent;
  if (o.rock_cover_fraction <= 0.0) return 0.0;
  // Thinning modelled as: a rock of diameter D survives unless a larger
  // candidate's centre lies within the sum of their bounding radii
  // (Poisson: exp(−λ ∫ π (ρ + ρ′)² p(D′) dD′)). Thinning removes small rocks
  // more often, so both the density λ and the candidates' exponent are set
  // for the *realised* cover and exponent (a few fixed-point rounds).
  constexpr int kN = 400;
  const double lo = std::log(o.rock_diameter_min_m), hi = std::log(o.rock_diameter_max_m);
  std::vector<double> d(kN), w(kN), rho(kN), mu(kN), area(kN);
  for (int k = 0; k < kN; ++k) {
    d[k] = std::exp(lo + (hi - lo) * (k + 0.5) / kN);
    rho[k] = 0.5 * d[k] * kMeanSqrtAspect;
    area[k] = 0.25 * std::numbers::pi * d[k] * d[k];
  }
  double lambda = 0.0;
  double b = o.rock_size_exponent;
  for (int round = 0; round < 6; ++round) {
    double wsum = 0.0;
    for (int k = 0; k < kN; ++k) wsum += (w[k] = std::pow(d[k], -b));  // mass per log D ∝ D^−b
    for (double& x : w) x /= wsum;
    for (int k = 0; k < kN; ++k) {
      double m = 0.5 * w[k] * std::numbers::pi * 4.0 * rho[k] * rho[k];
      for (int j = k + 1; j < kN; ++j) m += w[j] * std::numbers::pi * (rho[k] + rho[j]) * (rho[k] + rho[j]);
      mu[k] = m;
    }
    const auto realised = [&](double l) {
      double cover = 0.0;
      for (int k = 0; k < kN; ++k) cover += w[k] * area[k] * std::exp(-l * mu[k]);
      return l * cover;
    };
    double mean_area = 0.0;
    for (int k = 0; k < kN; ++k) mean_area += w[k] * area[k];
    double lo_l = 0.0, hi_l = o.rock_cover_fraction / mean_area;
    double best_cover = realised(hi_l);
    bool reachable = true;
    while (realised(hi_l) < o.rock_cover_fraction) {
      lo_l = hi_l;
      hi_l *= 1.1;
      const double c = realised(hi_l);
      if (c <= best_cover) {  // the target is beyond the largest reachable cover
        reachable = false;
        break;
      }
      best_cover = c;
    }
    if (reachable) {
      for (int it = 0; it < 60; ++it) {
        const double mid = 0.5 * (lo_l + hi_l);
        (realised(mid) < o.rock_cover_fraction ? lo_l : hi_l) = mid;
      }
      lambda = 0.5 * (lo_l + hi_l);
    } else {
      lambda = lo_l;
    }
    // Realised mean log D → the exponent it implies; correct the candidates' exponent.
    double num = 0.0, den = 0.0;
    for (int k = 0; k < kN; ++k) {
      const double m = w[k] * std::exp(-lambda * mu[k]);
      num += m * std::log(d[k]);
      den += m;
    }
    const double realised_log = num / den;
    double b_lo = 0.01, b_hi = 12.0;  // MeanLogDiameter decreases with b
    for (int it = 0; it < 60; ++it) {
      const double mid = 0.5 * (b_lo + b_hi);
      (MeanLogDiameter(mid, o.rock_diameter_min_m, o.rock_diameter_max_m) > realised_log ? b_lo : b_hi) = mid;
    }
    const double realised_b = 0.5 * (b_lo + b_hi);
    b = std::clamp(b + (o.rock_size_exponent - realised_b), 0.01, 12.0);
    *candidate_exponent = b;
  }
  return lambda;
}

void Terrain::BuildPolygons() {
  const TerrainOptions& o = options_;
  const double spacing = o.polygon_size_m;
  const double x1 = x0_ + num_blocks_x_ * kBlockSize;
  const double y1 = y0_ + num_blocks_y_ * kBlockSize;
  const int64_t i_lo = static_cast<int64_t>(std::floor(x0_ / spacing)) - 3;
  const int64_t i_hi = static_cast<int64_t>(std::floor(x1 / spacing)) + 4;
  const int64_t j_lo = static_cast<int64_t>(std::floor(y0_ / spacing)) - 3;
  const int64_t j_hi = static_cast<int64_t>(std::floor(y1 / spacing)) + 4;
  const uint64_t site_seed = StreamSeed(o.seed, kStreamSites);
  const auto site = [&](int64_t i, int64_t j) {
    const uint64_t h = HashCoords(site_seed, i, j);
    return Eigen::Vector2d((i + 0.5 + o.polygon_jitter * (2.0 * UnitFromHash(h, 0) - 1.0)) * spacing,
                           (j + 0.5 + o.polygon_jitter * (2.0 * UnitFromHash(h, 1) - 1.0)) * spacing);
  };
  const uint64_t trough_seed = StreamSeed(o.seed, kStreamTroughs);
  const double domain_pad = 8.0;

  struct Vertex {
    Eigen::Vector2d p;
    int64_t label;  // neighbour key of the edge from this vertex to the next; -1: outer square
  };
  const auto key = [&](int64_t i, int64_t j) { return (i - i_lo + 8) * 1000003 + (j - j_lo + 8); };

  for (int64_t j = j_lo + 2; j < j_hi - 2; ++j) {
    for (int64_t i = i_lo + 2; i < i_hi - 2; ++i) {
      const Eigen::Vector2d s = site(i, j);
      const double r = 3.0 * spacing;
      std::vector<Vertex> poly = {{s + Eigen::Vector2d(-r, -r), -1}, {s + Eigen::Vector2d(r, -r), -1},
                                  {s + Eigen::Vector2d(r, r), -1}, {s + Eigen::Vector2d(-r, r), -1}};
      for (int dj = -2; dj <= 2; ++dj) {
        for (int di = -2; di <= 2; ++di) {
          if (di == 0 && dj == 0) continue;
          const Eigen::Vector2d q = site(i + di, j + dj);
          const Eigen::Vector2d n = q - s;
          const Eigen::Vector2d m = 0.5 * (s + q);
          const int64_t label = key(i + di, j + dj);
          std::vector<Vertex> out;
          out.reserve(poly.size() + 2);
          for (size_t k = 0; k < poly.size(); ++k) {
            const Vertex& P = poly[k];
            const Vertex& Q = poly[(k + 1) % poly.size()];
            const double gp = (P.p - m).dot(n);
            const double gq = (Q.p - m).dot(n);
            const auto cut = [&] { return Eigen::Vector2d(P.p + (gp / (gp - gq)) * (Q.p - P.p)); };
            if (gp <= 0.0) {
              out.push_back(P);
              if (gq > 0.0) out.push_back({cut(), label});
            } else if (gq <= 0.0) {
              out.push_back({cut(), P.label});
            }
          }
          poly = std::move(out);
        }
      }
      if (s.x() >= x0_ && s.x() <= x1 && s.y() >= y0_ && s.y() <= y1) {
        PolygonCell cell;
        cell.site = s;
        for (const Vertex& v : poly) cell.vertices.push_back(v.p);
        polygons_.push_back(std::move(cell));
      }
      const int64_t self = key(i, j);
      for (size_t k = 0; k < poly.size(); ++k) {
        const int64_t other = poly[k].label;
        if (other < 0 || other < self) continue;  // each shared edge once, from the lower key
        const Eigen::Vector2d a = poly[k].p;
        const Eigen::Vector2d b = poly[(k + 1) % poly.size()].p;
        if (std::max(a.x(), b.x()) < x0_ - domain_pad || std::min(a.x(), b.x()) > x1 + domain_pad ||
            std::max(a.y(), b.y()) < y0_ - domain_pad || std::min(a.y(), b.y()) > y1 + domain_pad) {
          continue;
        }
        if ((b - a).norm() < 1e-9) continue;
        const uint64_t h = HashCoords(trough_seed, self, other);
        const double xi = UnitFromHash(h, 0);
        const double eta = std::clamp(xi + 0.4 * (UnitFromHash(h, 1) - 0.5), 0.0, 1.0);
        Edge e;
        e.a = a;
        e.b = b;
        e.length = (b - a).norm();
        e.dir = (b - a) / e.length;
        e.depth = o.trough_depth_min_m + xi * (o.trough_depth_max_m - o.trough_depth_min_m);
        const double width = o.trough_width_min_m + eta * (o.trough_width_max_m - o.trough_width_min_m);
        e.half_width = 0.5 * width;
        if (o.trough_max_side_slope_deg < 90.0) {
          // Steepest slope of d (1 − s)²: kTroughK1 d / half width, at s = 1/3.
          e.depth = std::min(e.depth, std::tan(o.trough_max_side_slope_deg * std::numbers::pi / 180.0) *
                                          e.half_width / kTroughK1);
        }
        e.inv_r2 = 1.0 / (e.half_width * e.half_width);
        e.slope = 1.01 * kTroughK1 * e.depth / e.half_width;
        e.curvature = 1.01 * kTroughK2 * e.depth * e.inv_r2;
        e.curvature_scale = e.depth * e.inv_r2;
        if (e.depth > 0.0) edges_.push_back(e);
      }
    }
  }

  // Edge lookup grid over the domain (+ pad).
  const double gx = x0_ - domain_pad, gy = y0_ - domain_pad;
  edge_cells_x_ = static_cast<int64_t>(std::ceil((x1 - x0_ + 2 * domain_pad) / kEdgeCellSize));
  edge_cells_y_ = static_cast<int64_t>(std::ceil((y1 - y0_ + 2 * domain_pad) / kEdgeCellSize));
  std::vector<std::vector<uint32_t>> lists(static_cast<size_t>(edge_cells_x_ * edge_cells_y_));
  const double half_diag = 0.5 * std::sqrt(2.0) * kEdgeCellSize;
  for (size_t k = 0; k < edges_.size(); ++k) {
    const Edge& e = edges_[k];
    const double reach = e.half_width + half_diag + 0.25;
    const int64_t ci0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor((std::min(e.a.x(), e.b.x()) - reach - gx) / kEdgeCellSize)));
    const int64_t ci1 = std::min<int64_t>(edge_cells_x_ - 1, static_cast<int64_t>(std::floor((std::max(e.a.x(), e.b.x()) + reach - gx) / kEdgeCellSize)));
    const int64_t cj0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor((std::min(e.a.y(), e.b.y()) - reach - gy) / kEdgeCellSize)));
    const int64_t cj1 = std::min<int64_t>(edge_cells_y_ - 1, static_cast<int64_t>(std::floor((std::max(e.a.y(), e.b.y()) + reach - gy) / kEdgeCellSize)));
    for (int64_t cj = cj0; cj <= cj1; ++cj) {
      for (int64_t ci = ci0; ci <= ci1; ++ci) {
        const Eigen::Vector2d c(gx + (ci + 0.5) * kEdgeCellSize, gy + (cj + 0.5) * kEdgeCellSize);
        const double t = std::clamp((c - e.a).dot(e.dir), 0.0, e.length);
        if ((c - (e.a + t * e.dir)).norm() <= reach) lists[static_cast<size_t>(cj * edge_cells_x_ + ci)].push_back(static_cast<uint32_t>(k));
      }
    }
  }
  edge_cell_begin_.assign(lists.size() + 1, 0);
  for (size_t c = 0; c < lists.size(); ++c) {
    edge_cell_begin_[c + 1] = edge_cell_begin_[c] + static_cast<uint32_t>(lists[c].size());
    edge_cell_items_.insert(edge_cell_items_.end(), lists[c].begin(), lists[c].end());
  }
}

void Terrain::BuildBlockBounds() {
  block_z_max_.assign(static_cast<size_t>(num_blocks_x_ * num_blocks_y_), 0.0);
  global_z_max_ = -kInf;
  const bool polygons = options_.kind == TerrainKind::kPolygons;
  constexpr int kSamples = 16;  // per block side: 1 m spacing
  const double spacing = kBlockSize / kSamples;
  const double r = 0.5 * std::sqrt(2.0) * spacing + kBoundMargin;
  for (int64_t bj = 0; bj < num_blocks_y_; ++bj) {
    for (int64_t bi = 0; bi < num_blocks_x_; ++bi) {
      double u_max = options_.flat_height_m;
      if (polygons) {
        u_max = -kInf;
        for (int sj = 0; sj < kSamples; ++sj) {
          for (int si = 0; si < kSamples; ++si) {
            const double x = x0_ + bi * kBlockSize + (si + 0.5) * spacing;
            const double y = y0_ + bj * kBlockSize + (sj + 0.5) * spacing;
            const NoiseSample u = Undulation(x, y, PointNoise(*this));
            u_max = std::max(u_max, u.value + u.gradient.norm() * r + 0.5 * undulation_curvature_ * r * r);
          }
        }
      }
      const double z = u_max + roughness_bound_ + rock_max_height_ + 1e-9;
      block_z_max_[static_cast<size_t>(bj * num_blocks_x_ + bi)] = z;
      global_z_max_ = std::max(global_z_max_, z);
    }
  }
}

// ---------------------------------------------------------------------------
// Height field.

template <typename Noise>
NoiseSample Terrain::Undulation(double x, double y, const Noise& noise) const {
  if (options_.kind == TerrainKind::kFlat) return {options_.flat_height_m, Eigen::Vector2d::Zero()};
  NoiseSample u = noise.Undulation(x, y);
  const NoiseSample h = noise.Hummocks(x, y);
  u.value += h.value;
  u.gradient += h.gradient;
  return u;
}

NoiseSample Terrain::TroughField(double x, double y) const {
  NoiseSample t;
  if (edges_.empty()) return t;
  const double gx = x0_ - 8.0, gy = y0_ - 8.0;
  const int64_t ci = static_cast<int64_t>(std::floor((x - gx) / kEdgeCellSize));
  const int64_t cj = static_cast<int64_t>(std::floor((y - gy) / kEdgeCellSize));
  if (ci < 0 || cj < 0 || ci >= edge_cells_x_ || cj >= edge_cells_y_) return t;
  const size_t cell = static_cast<size_t>(cj * edge_cells_x_ + ci);
  constexpr int kMaxActive = 16;
  double v[kMaxActive];
  Eigen::Vector2d g[kMaxActive];
  int n = 0;
  for (uint32_t k = edge_cell_begin_[cell]; k < edge_cell_begin_[cell + 1] && n < kMaxActive; ++k) {
    const Edge& e = edges_[edge_cell_items_[k]];
    const Eigen::Vector2d p(x, y);
    const double along = std::clamp((p - e.a).dot(e.dir), 0.0, e.length);
    const Eigen::Vector2d off = p - (e.a + along * e.dir);
    const double s = off.squaredNorm() * e.inv_r2;
    if (s >= 1.0) continue;
    const double one = 1.0 - s;
    v[n] = e.depth * one * one;
    g[n] = (-4.0 * e.depth * one * e.inv_r2) * off;
    ++n;
  }
  if (n == 0) return t;
  if (n == 1) return {v[0], g[0]};
  // Smooth maximum (Σ v⁶)^(1/6), computed relative to the largest term.
  static_assert(kTroughNormExponent == 6.0, "the powers below are written out for p = 6");
  double vmax = 0.0;
  for (int k = 0; k < n; ++k) vmax = std::max(vmax, v[k]);
  double sum = 0.0;
  for (int k = 0; k < n; ++k) {
    const double r = v[k] / vmax, r2 = r * r;
    sum += r2 * r2 * r2;
  }
  t.value = vmax * std::cbrt(std::sqrt(sum));
  for (int k = 0; k < n; ++k) {
    const double r = v[k] / t.value, r2 = r * r;
    t.gradient += (r2 * r2 * r) * g[k];
  }
  return t;
}

template <typename Noise>
NoiseSample Terrain::Smooth(double x, double y, const Noise& noise, double* trough_depth) const {
  NoiseSample s = Undulation(x, y, noise);
  const NoiseSample t = TroughField(x, y);
  s.value -= t.value;
  s.gradient -= t.gradient;
  if (trough_depth != nullptr) *trough_depth = t.value;
  return s;
}

double Terrain::SmoothHeight(double x, double y) const { return Smooth(x, y, PointNoise(*this)).value; }
Eigen::Vector2d Terrain::SmoothGradient(double x, double y) const { return Smooth(x, y, PointNoise(*this)).gradient; }
double Terrain::TroughDepth(double x, double y) const { return TroughField(x, y).value; }

template <typename Noise>
NoiseSample Terrain::Evaluate(double x, double y, bool troughs, const RockShape* rocks, const uint16_t* indices,
                              int count, const Noise& noise, double* trough_depth) const {
  if (trough_depth != nullptr) *trough_depth = 0.0;
  NoiseSample s = troughs ? Smooth(x, y, noise, trough_depth) : Undulation(x, y, noise);
  const NoiseSample n = noise.Roughness(x, y);
  s.value += n.value;
  s.gradient += n.gradient;
  for (int k = 0; k < count; ++k) {
    if (AddRock(rocks[indices[k]], x, y, &s)) break;  // rocks do not overlap
  }
  return s;
}

NoiseSample Terrain::HeightAndGradient(double x, double y) const { return Sample(x, y, nullptr, PointNoise(*this)); }

template <typename Noise>
NoiseSample Terrain::Sample(double x, double y, GroundDetail* detail, const Noise& noise) const {
  double* trough = detail != nullptr ? &detail->trough : nullptr;
  const int64_t ti = static_cast<int64_t>(std::floor((x - x0_) / kTileSize));
  const int64_t tj = static_cast<int64_t>(std::floor((y - y0_) / kTileSize));
  if (ti < 0 || tj < 0 || ti >= num_tiles_x_ || tj >= num_tiles_y_) {
    return Evaluate(x, y, true, nullptr, nullptr, 0, noise, trough);
  }
  const Tile* tile = GetTile(ti, tj);
  const int bi = std::clamp(static_cast<int>(std::floor((x - tile->x0) / kBinSize)), 0, kBinsPerTile - 1);
  const int bj = std::clamp(static_cast<int>(std::floor((y - tile->y0) / kBinSize)), 0, kBinsPerTile - 1);
  const Bin& bin = tile->bins[static_cast<size_t>(bj * kBinsPerTile + bi)];
  const GroundCache& cache = t_ground_cache;
  // Where no trough reaches the bin, T is exactly 0.
  NoiseSample s = detail == nullptr && cache.terrain == id_ && cache.x == x && cache.y == y
                      ? cache.ground
                      : Evaluate(x, y, bin.troughs, nullptr, nullptr, 0, noise, trough);
  // As in Evaluate: rocks do not overlap, so at most one adds.
  for (uint32_t k = 0; k < bin.count; ++k) {
    const RockShape& r = tile->rocks[tile->bin_rocks[bin.begin + k]];
    NoiseSample add;
    if (AddRock(r, x, y, &add)) {
      s.value += add.value;
      s.gradient += add.gradient;
      if (detail != nullptr && add.value > 0.0) {
        detail->rock = &r;
        detail->rock_height = add.value;
      }
      break;
    }
  }
  return s;
}

double Terrain::Height(double x, double y) const { return HeightAndGradient(x, y).value; }

Eigen::Vector3d Terrain::Normal(double x, double y) const {
  const Eigen::Vector2d g = HeightAndGradient(x, y).gradient;
  return Eigen::Vector3d(-g.x(), -g.y(), 1.0).normalized();
}

// ---------------------------------------------------------------------------
// Rocks.

void Terrain::AppendCandidates(int size_class, int64_t ci, int64_t cj, std::vector<RockShape>* out) const {
  const TerrainOptions& o = options_;
  // Two independent Poisson processes that together make the full one: rocks
  // below rock_split_m_ on 1 m cells, larger ones on 4 m cells (so that tile
  // bounds can be computed from the few large rocks alone).
  const double cell = size_class == 0 ? 1.0 : 4.0;
  const uint64_t seed = HashCoords(StreamSeed(o.seed, kStreamRocks), size_class);
  const uint64_t hc = HashCoords(seed, ci, cj);
  const double lambda = rock_density_ * rock_class_fraction_[size_class] * cell * cell;
  if (lambda <= 0.0) return;
  // Poisson count by inversion of the CDF (λ is ~15 per cell by default).
  int count = 0;
  if (lambda > 200.0) {
    count = std::max(0, static_cast<int>(std::lround(lambda + std::sqrt(lambda) * NormalFromHash32(hc))));
  } else {
    const double u = UnitFromHash(hc);
    double p = std::exp(-lambda), cdf = p;
    while (u > cdf && count < 10000) {
      ++count;
      p *= lambda / count;
      cdf += p;
    }
  }
  const double b = rock_exponent_;
  const double lo = size_class == 0 ? o.rock_diameter_min_m : rock_split_m_;
  const double hi = size_class == 0 ? rock_split_m_ : o.rock_diameter_max_m;
  const double dmin_b = std::pow(lo, -b);
  const double dmax_b = std::pow(hi, -b);
  const ProfileConstants& k = Constants();
  for (int n = 0; n < count; ++n) {
    const uint64_t h = HashCoords(seed, ci, cj, n);
    const auto u = [h](int i) { return UnitFromHash(h, i); };
    RockShape r;
    r.id = h;
    r.cx = (static_cast<double>(ci) + u(0)) * cell;
    r.cy = (static_cast<double>(cj) + u(1)) * cell;
    const double diameter = std::pow(dmin_b - u(2) * (dmin_b - dmax_b), -1.0 / b);
    r.diameter = static_cast<float>(diameter);
    const double aspect = 1.0 + (kRockAspectMax - 1.0) * u(3);
    r.inv_a = static_cast<float>(1.0 / (0.5 * diameter * std::sqrt(aspect)));
    r.inv_b = static_cast<float>(1.0 / (0.5 * diameter / std::sqrt(aspect)));
    const double a = 1.0 / static_cast<double>(r.inv_a), bb = 1.0 / static_cast<double>(r.inv_b);
    r.reach = static_cast<float>(a) * (1.0f + 1e-6f);
    const double theta = std::numbers::pi * u(4);
    r.cos_t = static_cast<float>(std::cos(theta));
    r.sin_t = static_cast<float>(std::sin(theta));
    r.h = static_cast<float>(0.5 * diameter *
                             (o.rock_height_ratio_min + (o.rock_height_ratio_max - o.rock_height_ratio_min) * u(5)));
    // Plateau shapes (large m, sharp shoulders, high curvature) only for
    // larger rocks; cobbles are rounded.
    const int shapes = diameter < 0.06 ? 2 : (diameter < 0.15 ? 3 : 4);
    if (shapes < 4) {
      r.shape = std::min(shapes - 1, static_cast<int>(shapes * u(6)));
    } else {
      const double rounded = 1.0 - o.rock_plateau_fraction;  // share of m < 3
      r.shape = u(6) >= rounded ? 3 : std::min(2, static_cast<int>(3.0 * u(6) / rounded));
    }
    r.tilt_x = static_cast<float>(kRockTiltMax * (2.0 * u(7) - 1.0));
    r.tilt_y = static_cast<float>(kRockTiltMax * (2.0 * u(8) - 1.0));
    double lobe_slope = 0.0, lobe_curv = 0.0;
    if (u(9) < 0.5) {
      const double lobe_r = bb * (0.35 + 0.3 * u(10));
      const double off = 0.98 * (bb - lobe_r) * u(11);  // the lobe's disc stays inside the inscribed circle
      const double ang = 2.0 * std::numbers::pi * u(12);
      r.lobe_x = static_cast<float>(off * std::cos(ang));
      r.lobe_y = static_cast<float>(off * std::sin(ang));
      r.lobe_inv_r2 = static_cast<float>(1.0 / (lobe_r * lobe_r));
      r.lobe_h = static_cast<float>(r.h * (0.2 + (kRockLobeHeightMax - 0.2) * u(13)));
      const double lobe_r_stored = 1.0 / std::sqrt(static_cast<double>(r.lobe_inv_r2));
      lobe_slope = r.lobe_h * kTroughK1 / lobe_r_stored;
      lobe_curv = r.lobe_h * kTroughK2 * static_cast<double>(r.lobe_inv_r2);
    }
    r.albedo = static_cast<float>(std::clamp(
        o.rock_albedo * std::exp(o.rock_albedo_spread * NormalFromHash32(Mix64(h ^ 0xa1b2c3d4ULL))), 0.03, 0.9));
    // Bounds from the stored values, rounded up.
    const double tilt = std::hypot(static_cast<double>(r.tilt_x), static_cast<double>(r.tilt_y));
    const double k1 = k.k1[static_cast<size_t>(r.shape)], k2 = k.k2[static_cast<size_t>(r.shape)];
    const double hh = r.h, ib = r.inv_b;
    r.max_height = static_cast<float>((hh * (1.0 + tilt) + r.lobe_h) * (1.0 + 1e-6));
    r.slope_bound = static_cast<float>(1.01 * (hh * ib * (k1 * (1.0 + tilt) + tilt) + lobe_slope));
    r.curvature_bound = static_cast<float>(1.01 * (hh * ib * ib * (k2 * (1.0 + tilt) + 2.0 * k1 * tilt) + lobe_curv));
    out->push_back(r);
  }
}

std::vector<Terrain::RockShape> Terrain::GenerateRocks(double x0, double y0, double x1, double y1) const {
  std::vector<RockShape> kept;
  if (rock_density_ <= 0.0) return kept;
  const double reach = rock_reach_m_;
  // Candidates that can meet the rectangle lie within `reach` of it; those
  // that can thin them, within 3 reach.
  const double gx0 = x0 - 3.0 * reach, gy0 = y0 - 3.0 * reach, gx1 = x1 + 3.0 * reach, gy1 = y1 + 3.0 * reach;
  std::vector<RockShape> cand;
  for (int size_class = 0; size_class < 2; ++size_class) {
    const double cell = size_class == 0 ? 1.0 : 4.0;
    for (int64_t cj = static_cast<int64_t>(std::floor(gy0 / cell)); cj <= static_cast<int64_t>(std::floor(gy1 / cell)); ++cj) {
      for (int64_t ci = static_cast<int64_t>(std::floor(gx0 / cell)); ci <= static_cast<int64_t>(std::floor(gx1 / cell)); ++ci) {
        AppendCandidates(size_class, ci, cj, &cand);
      }
    }
  }
  // Bucket the candidates for the overlap search.
  constexpr double kBucket = 0.25;
  // (Candidates outside the search region are clamped into the border buckets.)
  const int64_t nbx = static_cast<int64_t>(std::ceil((gx1 - gx0) / kBucket)) + 3;
  const int64_t nby = static_cast<int64_t>(std::ceil((gy1 - gy0) / kBucket)) + 3;
  const double bx0 = gx0 - kBucket, by0 = gy0 - kBucket;
  const auto bucket_of = [&](double x, double y) {
    return std::pair<int64_t, int64_t>(std::clamp<int64_t>(static_cast<int64_t>((x - bx0) / kBucket), 0, nbx - 1),
                                       std::clamp<int64_t>(static_cast<int64_t>((y - by0) / kBucket), 0, nby - 1));
  };
  std::vector<uint32_t> begin(static_cast<size_t>(nbx * nby + 1), 0), items(cand.size());
  for (const RockShape& r : cand) {
    const auto [i, j] = bucket_of(r.cx, r.cy);
    ++begin[static_cast<size_t>(j * nbx + i + 1)];
  }
  for (size_t k = 1; k < begin.size(); ++k) begin[k] += begin[k - 1];
  {
    std::vector<uint32_t> fill(begin.begin(), begin.end() - 1);
    for (size_t k = 0; k < cand.size(); ++k) {
      const auto [i, j] = bucket_of(cand[k].cx, cand[k].cy);
      items[fill[static_cast<size_t>(j * nbx + i)]++] = static_cast<uint32_t>(k);
    }
  }
  for (const RockShape& r : cand) {
    if (DistanceToRect(r.cx, r.cy, x0, y0, x1, y1) > r.reach) continue;
    const double search = r.reach + reach;
    const auto [i0, j0] = bucket_of(r.cx - search, r.cy - search);
    const auto [i1, j1] = bucket_of(r.cx + search, r.cy + search);
    bool thinned = false;
    for (int64_t j = j0; j <= j1 && !thinned; ++j) {
      for (int64_t i = i0; i <= i1 && !thinned; ++i) {
        const size_t c = static_cast<size_t>(j * nbx + i);
        for (uint32_t k = begin[c]; k < begin[c + 1]; ++k) {
          const RockShape& q = cand[items[k]];
          if (&q == &r || !Outranks(q, r)) continue;
          const double dx = q.cx - r.cx, dy = q.cy - r.cy, rr = static_cast<double>(q.reach) + r.reach;
          if (dx * dx + dy * dy < rr * rr) {
            thinned = true;
            break;
          }
        }
      }
    }
    if (!thinned) kept.push_back(r);
  }
  return kept;
}

std::vector<Rock> Terrain::RocksNear(double x, double y, double radius) const {
  std::vector<Rock> out;
  for (const RockShape& r : GenerateRocks(x - radius, y - radius, x + radius, y + radius)) {
    if (std::hypot(r.cx - x, r.cy - y) <= radius + r.reach) out.push_back(ToRock(r));
  }
  return out;
}

std::vector<Rock> Terrain::Rocks() const {
  std::vector<Rock> out;
  const Bounds2d& b = options_.bounds;
  constexpr double kChunk = 8.0;
  for (double cy = b.y_min; cy < b.y_max; cy += kChunk) {
    for (double cx = b.x_min; cx < b.x_max; cx += kChunk) {
      const double ex = std::min(cx + kChunk, b.x_max), ey = std::min(cy + kChunk, b.y_max);
      for (const RockShape& r : GenerateRocks(cx, cy, ex, ey)) {
        // Each rock once: in the chunk that holds its centre (half-open, closed at the far edges).
        const bool in_x = r.cx >= cx && (r.cx < ex || (ex == b.x_max && r.cx <= ex));
        const bool in_y = r.cy >= cy && (r.cy < ey || (ey == b.y_max && r.cy <= ey));
        if (in_x && in_y) out.push_back(ToRock(r));
      }
    }
  }
  return out;
}

std::vector<TroughSegment> Terrain::Troughs() const {
  std::vector<TroughSegment> out;
  out.reserve(edges_.size());
  for (const Edge& e : edges_) out.push_back({e.a, e.b, e.depth, 2.0 * e.half_width});
  return out;
}

// ---------------------------------------------------------------------------
// Tile cache.

Terrain::TilePlane Terrain::GetTileBound(int64_t ti, int64_t tj) const {
  TileBoundSlot& slot = tile_bounds_[static_cast<size_t>(tj * num_tiles_x_ + ti)];
  if (!slot.ready.load(std::memory_order_acquire)) {
    // Height <= U_large(c) + ∇U_large(c)·(p − c) + M r²/2 + |hummocks| + |N| + rocks, over the tile's disc.
    const double x0 = x0_ + static_cast<double>(ti) * kTileSize, y0 = y0_ + static_cast<double>(tj) * kTileSize;
    const double cx = x0 + 0.5 * kTileSize, cy = y0 + 0.5 * kTileSize;
    const double r = 0.5 * std::sqrt(2.0) * kTileSize + kBoundMargin;
    TilePlane plane{options_.flat_height_m, 0.0, 0.0};
    double lift = roughness_bound_;
    if (options_.kind == TerrainKind::kPolygons) {
      const NoiseSample u = undulation_.ValueAndGradient(cx, cy);
      plane = {u.value, u.gradient.x(), u.gradient.y()};
      lift += 0.5 * undulation_.CurvatureBound() * r * r + hummocks_.ValueBound();
      double rocks = small_rock_max_height_;
      if (rock_density_ > 0.0 && rock_class_fraction_[1] > 0.0) {
        std::vector<RockShape> large;
        const double reach = rock_reach_m_ + kBoundMargin;
        for (int64_t cj = static_cast<int64_t>(std::floor((y0 - reach) / 4.0));
             cj <= static_cast<int64_t>(std::floor((y0 + kTileSize + reach) / 4.0)); ++cj) {
          for (int64_t ci = static_cast<int64_t>(std::floor((x0 - reach) / 4.0));
               ci <= static_cast<int64_t>(std::floor((x0 + kTileSize + reach) / 4.0)); ++ci) {
            AppendCandidates(1, ci, cj, &large);
          }
        }
        for (const RockShape& rock : large) {
          if (DistanceToRect(rock.cx, rock.cy, x0 - kBoundMargin, y0 - kBoundMargin, x0 + kTileSize + kBoundMargin,
                             y0 + kTileSize + kBoundMargin) <= rock.reach) {
            rocks = std::max(rocks, static_cast<double>(rock.max_height));
          }
        }
      }
      lift += rocks;
    }
    slot.z.store(plane.z + lift + 1e-9, std::memory_order_relaxed);
    slot.gx.store(plane.gx, std::memory_order_relaxed);
    slot.gy.store(plane.gy, std::memory_order_relaxed);
    slot.ready.store(true, std::memory_order_release);
  }
  return {slot.z.load(std::memory_order_relaxed), slot.gx.load(std::memory_order_relaxed),
          slot.gy.load(std::memory_order_relaxed)};
}

const Terrain::Tile* Terrain::GetTile(int64_t ti, int64_t tj) const {
  std::atomic<const Tile*>& slot = tiles_[static_cast<size_t>(tj * num_tiles_x_ + ti)];
  const Tile* tile = slot.load(std::memory_order_acquire);
  if (tile != nullptr) return tile;
  const Tile* built = BuildTile(ti, tj);
  const Tile* expected = nullptr;
  if (slot.compare_exchange_strong(expected, built, std::memory_order_acq_rel, std::memory_order_acquire)) {
    num_tiles_.fetch_add(1, std::memory_order_relaxed);
    cache_bytes_.fetch_add(static_cast<int64_t>(sizeof(Tile) + built->rocks.capacity() * sizeof(RockShape) +
                                                built->bin_rocks.capacity() * sizeof(uint16_t)),
                           std::memory_order_relaxed);
    return built;
  }
  delete built;  // another thread built the same (identical) tile first
  return expected;
}

const Terrain::Tile* Terrain::BuildTile(int64_t ti, int64_t tj) const {
  auto tile = std::make_unique<Tile>();
  tile->x0 = x0_ + static_cast<double>(ti) * kTileSize;
  tile->y0 = y0_ + static_cast<double>(tj) * kTileSize;
  const double m = kBoundMargin;
  tile->rocks = GenerateRocks(tile->x0 - m, tile->y0 - m, tile->x0 + kTileSize + m, tile->y0 + kTileSize + m);
  TRV_CHECK_LT(tile->rocks.size(), size_t{65536}) << "rocks in one tile";
  const double r = 0.5 * std::sqrt(2.0) * kBinSize + m;  // bin half-diagonal, grown by the margin
  const double gx = x0_ - 8.0, gy = y0_ - 8.0;
  // Rocks per bin: each rock goes to the bins its bounding circle touches.
  std::array<std::vector<uint16_t>, kBinsPerTile * kBinsPerTile> touching;
  std::array<uint32_t, kBinsPerTile * kBinsPerTile> counts{};
  for (size_t k = 0; k < tile->rocks.size(); ++k) {
    const RockShape& rock = tile->rocks[k];
    const double ra = rock.reach;
    const int i0 = std::max(0, static_cast<int>(std::floor((rock.cx - ra - m - tile->x0) / kBinSize)));
    const int i1 = std::min(kBinsPerTile - 1, static_cast<int>(std::floor((rock.cx + ra - m - tile->x0 + 2 * m) / kBinSize)));
    const int j0 = std::max(0, static_cast<int>(std::floor((rock.cy - ra - m - tile->y0) / kBinSize)));
    const int j1 = std::min(kBinsPerTile - 1, static_cast<int>(std::floor((rock.cy + ra - m - tile->y0 + 2 * m) / kBinSize)));
    for (int bj = j0; bj <= j1; ++bj) {
      for (int bi = i0; bi <= i1; ++bi) {
        const double bx0 = tile->x0 + bi * kBinSize - m, by0 = tile->y0 + bj * kBinSize - m;
        if (DistanceToRect(rock.cx, rock.cy, bx0, by0, bx0 + kBinSize + 2 * m, by0 + kBinSize + 2 * m) > ra) continue;
        touching[static_cast<size_t>(bj * kBinsPerTile + bi)].push_back(static_cast<uint16_t>(k));
        ++counts[static_cast<size_t>(bj * kBinsPerTile + bi)];
      }
    }
  }
  for (int bj = 0; bj < kBinsPerTile; ++bj) {
    for (int bi = 0; bi < kBinsPerTile; ++bi) {
      Bin& bin = tile->bins[static_cast<size_t>(bj * kBinsPerTile + bi)];
      const double bx0 = tile->x0 + bi * kBinSize - m, by0 = tile->y0 + bj * kBinSize - m;
      const double bx1 = bx0 + kBinSize + 2 * m, by1 = by0 + kBinSize + 2 * m;
      const double cx = 0.5 * (bx0 + bx1), cy = 0.5 * (by0 + by1);
      // Rocks touching the bin (lists filled below).
      double rock_top = 0.0;
      for (uint32_t k = 0; k < counts[static_cast<size_t>(bj * kBinsPerTile + bi)]; ++k) {
        rock_top = std::max(rock_top, static_cast<double>(tile->rocks[touching[static_cast<size_t>(bj * kBinsPerTile + bi)][k]].max_height));
      }
      bin.begin = static_cast<uint32_t>(tile->bin_rocks.size());
      tile->bin_rocks.insert(tile->bin_rocks.end(), touching[static_cast<size_t>(bj * kBinsPerTile + bi)].begin(),
                             touching[static_cast<size_t>(bj * kBinsPerTile + bi)].end());
      bin.count = static_cast<uint16_t>(tile->bin_rocks.size() - bin.begin);
      // Troughs reaching the bin.
      double trough_slope = 0.0, trough_curv = 0.0, trough_scale = 0.0;
      int active = 0;
      if (!edges_.empty()) {
        const int64_t ci = static_cast<int64_t>(std::floor((cx - gx) / kEdgeCellSize));
        const int64_t cj = static_cast<int64_t>(std::floor((cy - gy) / kEdgeCellSize));
        if (ci >= 0 && cj >= 0 && ci < edge_cells_x_ && cj < edge_cells_y_) {
          const size_t cell = static_cast<size_t>(cj * edge_cells_x_ + ci);
          for (uint32_t k = edge_cell_begin_[cell]; k < edge_cell_begin_[cell + 1]; ++k) {
            const Edge& e = edges_[edge_cell_items_[k]];
            const Eigen::Vector2d c(cx, cy);
            const double along = std::clamp((c - e.a).dot(e.dir), 0.0, e.length);
            const double dist = (c - (e.a + along * e.dir)).norm();
            if (dist >= e.half_width + r) continue;
            ++active;
            // Bounds of the profile v = d (1 − u)², u = a x², a = 1/R², over
            // the distances x ∈ [dist − r, dist + r] the bin can have (dist is
            // 1-Lipschitz), instead of over the whole cross-section:
            // |v′| = 4adx(1 − u), largest at u = 1/3; the Hessian has the
            // eigenvalues v″ = −4ad(1 − 3u) and (end caps) v′/x = −4ad(1 − u).
            // (r_grown: the half-diagonal of the bin grown by the margin, >= r.)
            const double r_grown = std::sqrt(2.0) * (0.5 * kBinSize + m);
            const double x_lo = std::max(0.0, dist - r_grown), x_hi = std::min(e.half_width, dist + r_grown);
            const double u_lo = e.inv_r2 * x_lo * x_lo, u_hi = e.inv_r2 * x_hi * x_hi;
            const double x_peak = std::clamp(e.half_width / std::sqrt(3.0), x_lo, x_hi);
            const double k4 = 4.0 * e.depth * e.inv_r2;
            const double slope_e = 1.01 * k4 * x_peak * (1.0 - e.inv_r2 * x_peak * x_peak);
            const double curv_e =
                1.01 * k4 * std::max({std::abs(1.0 - 3.0 * u_lo), std::abs(1.0 - 3.0 * u_hi), 1.0 - u_lo});
            trough_slope = std::max(trough_slope, std::min(e.slope, slope_e));
            trough_curv = std::max(trough_curv, std::min(e.curvature, curv_e));
            trough_scale = std::max(trough_scale, e.curvature_scale);
          }
        }
      }
      bin.troughs = active > 0;
      if (active >= 2) {
        // Smooth maximum of n terms: |∇T| <= n^(1/p) max|∇v|,
        // ‖∇²T‖ <= n^(1/p) (max‖∇²v‖ + 16 (p − 1) max d/R²).
        const double f = std::pow(static_cast<double>(active), 1.0 / kTroughNormExponent);
        trough_slope *= f;
        trough_curv = f * (trough_curv + 16.0 * (kTroughNormExponent - 1.0) * trough_scale) * 1.01;
      }
      // Smooth part: the tangent plane of U (as −T <= 0) or of S = U − T at
      // the centre, raised by the curvature term M r²/2 of the Taylor bound
      // over the bin's disc; whichever has the lower maximum.
      NoiseSample plane = Undulation(cx, cy, PointNoise(*this));
      double lift = 0.5 * undulation_curvature_ * r * r;
      double smooth_max = kInf;  // a bound of S over the bin from the samples below
      if (active > 0) {
        const NoiseSample sm = Smooth(cx, cy, PointNoise(*this));
        const double ms = undulation_curvature_ + trough_curv;
        const double sm_lift = 0.5 * ms * r * r;
        if (sm.value + sm.gradient.norm() * r + sm_lift < plane.value + plane.gradient.norm() * r + lift) {
          plane = sm;
          lift = sm_lift;
        }
        // Trough curvature makes M r²/2 large (decimetres), so rays would
        // start marching far above the floor. Tighter: the tangent plane at
        // the centre raised by the largest excess of S over it on kSub²
        // sub-cells (centre q, half-diagonal ρ), each bounded by its own
        // Taylor expansion: S − P <= (S − P)(q) + |∇S(q) − ∇P| ρ + M ρ²/2.
        constexpr int kSub = 4;
        const double side = (bx1 - bx0) / kSub;
        const double rho = 0.5 * std::sqrt(2.0) * side;
        double excess = -kInf, sampled_max = -kInf;
        for (int sj = 0; sj < kSub; ++sj) {
          for (int si = 0; si < kSub; ++si) {
            const double qx = bx0 + (si + 0.5) * side, qy = by0 + (sj + 0.5) * side;
            const NoiseSample sq = Smooth(qx, qy, PointNoise(*this));
            const double rem = 0.5 * ms * rho * rho;
            const double p = sm.value + sm.gradient.x() * (qx - cx) + sm.gradient.y() * (qy - cy);
            excess = std::max(excess, sq.value - p + (sq.gradient - sm.gradient).norm() * rho + rem);
            sampled_max = std::max(sampled_max, sq.value + sq.gradient.norm() * rho + rem);
          }
        }
        if (sm.value + sm.gradient.norm() * r + excess < plane.value + plane.gradient.norm() * r + lift) {
          plane = sm;
          lift = excess;
        }
        smooth_max = sampled_max;
      }
      bin.plane_z = plane.value + lift + roughness_bound_ + 1e-9;
      bin.plane_gx = plane.gradient.x();
      bin.plane_gy = plane.gradient.y();
      bin.ground_z_max = std::min(bin.plane_z + plane.gradient.norm() * r, smooth_max + roughness_bound_ + 1e-9);
      bin.z_max = bin.ground_z_max + rock_top;
      const double slope = undulation_slope_ + roughness_.SlopeBound() + trough_slope;
      const double curv = undulation_curvature_ + roughness_.CurvatureBound() + trough_curv;
      bin.slope = static_cast<float>(slope) * (1.0f + 1e-5f);
      bin.curvature = static_cast<float>(curv) * (1.0f + 1e-5f);
      tile->z_max = std::max(tile->z_max, bin.z_max);
    }
  }
  return tile.release();
}

const Terrain::RockShape* Terrain::RockAt(double x, double y, double* rock_height) const {
  *rock_height = 0.0;
  const int64_t ti = static_cast<int64_t>(std::floor((x - x0_) / kTileSize));
  const int64_t tj = static_cast<int64_t>(std::floor((y - y0_) / kTileSize));
  if (ti < 0 || tj < 0 || ti >= num_tiles_x_ || tj >= num_tiles_y_ || rock_density_ <= 0.0) return nullptr;
  const Tile* tile = GetTile(ti, tj);
  const int bi = std::clamp(static_cast<int>(std::floor((x - tile->x0) / kBinSize)), 0, kBinsPerTile - 1);
  const int bj = std::clamp(static_cast<int>(std::floor((y - tile->y0) / kBinSize)), 0, kBinsPerTile - 1);
  const Bin& bin = tile->bins[static_cast<size_t>(bj * kBinsPerTile + bi)];
  for (uint32_t k = 0; k < bin.count; ++k) {
    const RockShape& r = tile->rocks[tile->bin_rocks[bin.begin + k]];
    const double h = RockHeight(r, x, y);
    if (h > 0.0) {
      *rock_height = h;
      return &r;
    }
  }
  return nullptr;
}

// ---------------------------------------------------------------------------
// Ray casting.

template <bool kShadow>
std::optional<double> Terrain::Cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range) const {
  if (!(max_range > 0.0) || !origin.allFinite() || !dir.allFinite()) return std::nullopt;
  const double ox = origin.x(), oy = origin.y(), oz = origin.z();
  const double dx = dir.x(), dy = dir.y(), dz = dir.z();
  // Clip to the domain.
  const double X0 = x0_, X1 = x0_ + num_blocks_x_ * kBlockSize;
  const double Y0 = y0_, Y1 = y0_ + num_blocks_y_ * kBlockSize;
  double t0 = 0.0, t1 = max_range;
  const auto slab = [&](double o, double d, double lo, double hi) {
    if (d == 0.0) return o >= lo && o <= hi;
    double a = (lo - o) / d, b = (hi - o) / d;
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    return t0 <= t1;
  };
  if (!slab(ox, dx, X0, X1) || !slab(oy, dy, Y0, Y1)) return std::nullopt;
  if (dz >= 0.0 && oz + dz * t0 > global_z_max_) return std::nullopt;
  // Is the origin below the surface? Not if it is above its bin's bound
  // (camera rays, and shadow rays leaving a rock's flank), which saves an evaluation.
  const auto origin_below = [&] {
    const int64_t ti = static_cast<int64_t>(std::floor((ox - x0_) / kTileSize));
    const int64_t tj = static_cast<int64_t>(std::floor((oy - y0_) / kTileSize));
    if (ti >= 0 && tj >= 0 && ti < num_tiles_x_ && tj < num_tiles_y_) {
      const Tile* tile = GetTile(ti, tj);
      const int bi = std::clamp(static_cast<int>(std::floor((ox - tile->x0) / kBinSize)), 0, kBinsPerTile - 1);
      const int bj = std::clamp(static_cast<int>(std::floor((oy - tile->y0) / kBinSize)), 0, kBinsPerTile - 1);
      if (oz > tile->bins[static_cast<size_t>(bj * kBinsPerTile + bi)].z_max) return false;
    }
    return oz - Height(ox, oy) < 0.0;
  };
  if (t0 == 0.0 && oz <= global_z_max_ && origin_below()) {
    if constexpr (kShadow) return 0.0;  // below the surface: in the dark
    return std::nullopt;
  }
  const double hd = std::hypot(dx, dy);
  std::optional<double> hit;

  const Tile* current_tile = nullptr;  // the tile being visited
  // The rock-free ground at the last march evaluation, and at the hit.
  NoiseSample march_ground, hit_ground;

  // Certified march of f = z − (ground [+ one rock]) over [ta, tb] with
  // bounds (slope, curv_h) of that function's horizontal gradient and
  // Hessian; the first t with f <= kHitTolerance, or nullopt. Two kinds of
  // step, both certified:
  // - safe: no root closer than the first positive root of f + f′s − M s²/2
  //   (nor than f / L);
  // - Newton: while f′ < 0, f′ stays negative for s < |f′|/M, so f is
  //   decreasing there; if the Newton point lies inside that range and f is
  //   still positive there, no root was skipped; if f <= 0 there, the root
  //   in between is unique and is refined by safeguarded Newton–bisection.
  const auto march = [&](bool troughs, const RockShape* rocks, const uint16_t* idx, int count, double slope,
                         double curv_h, double ta, double tb) -> std::optional<double> {
    const double lip = std::abs(dz) + slope * hd;
    const double curv = curv_h * hd * hd;
    const auto eval = [&](double t, double* f, double* fp) {
      // Evaluate's arithmetic, with the rock-free part kept for the normal.
      const double x = ox + dx * t, y = oy + dy * t;
      NoiseSample h = Evaluate(x, y, troughs, nullptr, nullptr, 0, PointNoise(*this));
      if constexpr (!kShadow) march_ground = h;
      for (int k = 0; k < count; ++k) {
        if (AddRock(rocks[idx[k]], x, y, &h)) break;
      }
      *f = oz + dz * t - h.value;
      *fp = dz - h.gradient.x() * dx - h.gradient.y() * dy;
    };
    double t = ta, f, fp;
    eval(t, &f, &fp);
    for (int step = 0; step < kMaxMarchSteps; ++step) {
      if (f <= kHitTolerance) return t;
      if (fp < 0.0 && curv * f < fp * fp) {
        const double s_newton = f / -fp;  // inside the monotone range |f′| / M
        const double t_try = std::min(t + s_newton, tb);
        double f2, fp2;
        eval(t_try, &f2, &fp2);
        if (f2 > kHitTolerance) {
          if (t_try >= tb) return std::nullopt;
          t = t_try, f = f2, fp = fp2;
          continue;
        }
        if (f2 >= -kHitTolerance) return t_try;
        // A shadow ray only needs to know that a root exists: the sign change proves it.
        if constexpr (kShadow) return t_try;
        // Unique root in (t, t_try): Newton from the better end, bisection if it leaves the bracket.
        double lo = t, hi = t_try, x = t_try, fx = f2, fpx = fp2;
        for (int it = 0; it < 100; ++it) {
          double next = fpx < 0.0 ? x - fx / fpx : 0.5 * (lo + hi);
          if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
          x = next;
          eval(x, &fx, &fpx);
          if (std::abs(fx) <= kHitTolerance || hi - lo < 1e-12) return x;
          (fx > 0.0 ? lo : hi) = x;
        }
        return x;
      }
      // Safe step (both forms of the root avoid cancellation).
      const double disc = std::sqrt(fp * fp + 2.0 * curv * f);
      const double s2 = fp <= 0.0 ? 2.0 * f / (disc - fp) : (curv > 0.0 ? (fp + disc) / curv : kInf);
      const double s1 = lip > 0.0 ? f / lip : kInf;
      t += std::max(s1, s2);
      if (!(t < tb)) return std::nullopt;
      eval(t, &f, &fp);
    }
    return std::nullopt;  // unreachable in practice: steps shrink only near a root
  };

  // The first t >= tc where the ray is at or below the bin's ground
  // bounding plane raised by `lift` (kInf if it stays above it).
  const auto plane_cross = [&](const Bin& bin, double lift, double tc) {
    const int64_t k = static_cast<int64_t>(&bin - current_tile->bins.data());
    const double cx = current_tile->x0 + (k % kBinsPerTile + 0.5) * kBinSize;
    const double cy = current_tile->y0 + (k / kBinsPerTile + 0.5) * kBinSize;
    // The plane along the ray is a + b t; the ray is below it where oz + dz t <= a + b t.
    const double a = bin.plane_z + lift + bin.plane_gx * (ox - cx) + bin.plane_gy * (oy - cy);
    const double b = bin.plane_gx * dx + bin.plane_gy * dy;
    if (oz + dz * tc <= a + b * tc) return tc;
    return dz - b < 0.0 ? std::max(tc, (a - oz) / (dz - b)) : kInf;
  };

  // A rock of a bin whose bounding circle the ray crosses in the bin's
  // segment [tc, min(td, t_end)]: march ground + rock there (inside the
  // circle, Height = ground + R_k, as kept rocks' circles do not overlap),
  // with the bin's bounds. Updates t_end.
  const auto march_rock = [&](const Tile* tile, const Bin& bin, uint16_t index, double tc, double td,
                              double* t_end) -> bool {
    const RockShape& rock = tile->rocks[index];
    const double ex = ox - rock.cx, ey = oy - rock.cy;
    const double rr = rock.reach;
    const double qa = hd * hd, qb = ex * dx + ey * dy, qc = ex * ex + ey * ey - rr * rr;
    double c0 = -kInf, c1 = kInf;
    if (qa > 0.0) {
      const double disc = qb * qb - qa * qc;
      if (disc < 0.0) return false;
      const double root = std::sqrt(disc);
      c0 = (-qb - root) / qa;
      c1 = (-qb + root) / qa;
    } else if (qc > 0.0) {
      return false;
    }
    // Bound of the rock along this line: P_m decreases in s, so with s_min
    // the line's smallest s, R <= (max_height − lobe) P_m(s_min) + lobe.
    const double cq = rock.cos_t, sq = rock.sin_t, ia = rock.inv_a, ib = rock.inv_b;
    const double lx = (cq * ex + sq * ey) * ia, ly = (-sq * ex + cq * ey) * ib;
    const double mx = (cq * dx + sq * dy) * ia, my = (-sq * dx + cq * dy) * ib;
    const double mm = mx * mx + my * my;
    const double lm = lx * mx + ly * my;
    const double s_min = mm > 0.0 ? std::max(0.0, lx * lx + ly * ly - lm * lm / mm) : lx * lx + ly * ly;
    if (s_min >= 1.0) return false;
    const double top = bin.ground_z_max +
                       (static_cast<double>(rock.max_height) - rock.lobe_h) * RockProfile(rock.shape, s_min).p +
                       rock.lobe_h + 1e-9;
    const double lo = plane_cross(bin, top - bin.ground_z_max, std::max(tc, c0));
    const double hi = std::min({*t_end, c1, td});
    if (!(lo <= hi)) return false;
    const std::optional<double> r =
        march(bin.troughs, tile->rocks.data(), &index, 1, static_cast<double>(bin.slope) + rock.slope_bound,
              static_cast<double>(bin.curvature) + rock.curvature_bound, lo, hi);
    if (!r || *r > *t_end) return false;
    *t_end = *r;
    hit_ground = march_ground;
    return true;
  };

  // A tile: the rock-free ground is marched once over the tile, from where
  // the ray first comes down to a bin's ground bound, with the largest
  // ground bounds of the bins it crosses from there; then the rocks of the
  // bins before the ground root. The earliest root wins.
  const auto visit_tile = [&](int64_t ti, int64_t tj, double ta, double tb) -> bool {
    // The cheap tile bound first (no tile is built for rays passing above it).
    {
      const TilePlane p = GetTileBound(ti, tj);
      const double cx = x0_ + (static_cast<double>(ti) + 0.5) * kTileSize;
      const double cy = y0_ + (static_cast<double>(tj) + 0.5) * kTileSize;
      const double a = p.z + p.gx * (ox - cx) + p.gy * (oy - cy), b = p.gx * dx + p.gy * dy;
      if (oz + dz * ta > a + b * ta && oz + dz * tb > a + b * tb) return false;
    }
    const double zmin = std::min(oz + dz * ta, oz + dz * tb);
    const Tile* tile = GetTile(ti, tj);
    if (zmin > tile->z_max) return false;
    current_tile = tile;
    const auto walk = [&](double t_stop, auto&& visit) {
      WalkGrid(tile->x0, tile->y0, kBinSize, 0, kBinsPerTile, 0, kBinsPerTile, ox, oy, dx, dy, ta, t_stop,
               [&](int64_t bi, int64_t bj, double tc, double td) {
                 return visit(tile->bins[static_cast<size_t>(bj * kBinsPerTile + bi)], tc, td);
               });
    };
    // The runs of the tile segment where the ray is at or below the ground
    // bounding plane of the bin it crosses: elsewhere the ray is above the
    // rock-free ground, so the ground march covers only these runs, each
    // with the largest bounds of the bins it spans (a run ends where the
    // ray rises above a plane, as shadow rays leaving the ground do within
    // a centimetre or two, or where it passes over a bump).
    struct Run {
      double ta, tb, slope, curv;
      bool troughs;
    };
    std::array<Run, 2 * kBinsPerTile> runs;
    int num_runs = 0;
    walk(tb, [&](const Bin& bin, double tc, double td) {
      if (std::min(oz + dz * tc, oz + dz * td) > bin.ground_z_max) return false;
      const double t_in = plane_cross(bin, 0.0, tc);
      if (!(t_in <= td)) return false;
      // Where the ray rises above the plane again (the plane along the ray
      // is a + b t); padded outward, which only lengthens the march.
      double t_out = td;
      {
        const int64_t k = static_cast<int64_t>(&bin - tile->bins.data());
        const double cx = tile->x0 + (k % kBinsPerTile + 0.5) * kBinSize;
        const double cy = tile->y0 + (k / kBinsPerTile + 0.5) * kBinSize;
        const double a = bin.plane_z + bin.plane_gx * (ox - cx) + bin.plane_gy * (oy - cy);
        const double b = bin.plane_gx * dx + bin.plane_gy * dy;
        if (dz - b > 0.0) {
          const double t_up = (a - oz) / (dz - b);
          t_out = std::min(td, std::max(t_in, t_up + 1e-9 * (1.0 + std::abs(t_up))));
        }
      }
      if (num_runs == static_cast<int>(runs.size()) || (num_runs > 0 && t_in <= runs[num_runs - 1].tb)) {
        // Contiguous with the previous run (or, never in practice, out of room): extend it.
        Run& r = runs[num_runs - 1];
        r.tb = std::max(r.tb, num_runs == static_cast<int>(runs.size()) ? td : t_out);
        r.slope = std::max(r.slope, static_cast<double>(bin.slope));
        r.curv = std::max(r.curv, static_cast<double>(bin.curvature));
        r.troughs = r.troughs || bin.troughs;
      } else {
        runs[num_runs++] = {t_in, t_out, static_cast<double>(bin.slope), static_cast<double>(bin.curvature),
                            bin.troughs};
      }
      return false;
    });
    double t_end = tb;
    bool found = false;
    for (int k = 0; k < num_runs; ++k) {
      const Run& r = runs[k];
      if (const std::optional<double> root = march(r.troughs, nullptr, nullptr, 0, r.slope, r.curv, r.ta, r.tb)) {
        t_end = *root;
        hit_ground = march_ground;
        found = true;
        break;
      }
    }
    if constexpr (kShadow) {
      if (found) {
        hit = t_end;
        return true;
      }
    }
    walk(t_end, [&](const Bin& bin, double tc, double td) {
      if (bin.count == 0 || std::min(oz + dz * tc, oz + dz * td) > bin.z_max) return false;
      for (uint32_t k = 0; k < bin.count; ++k) {
        if (march_rock(tile, bin, tile->bin_rocks[bin.begin + k], tc, td, &t_end)) {
          found = true;
          if constexpr (kShadow) return true;  // any root will do
        }
      }
      return false;
    });
    if (found) hit = t_end;
    return found;
  };
  const auto visit_block = [&](int64_t bi, int64_t bj, double ta, double tb) -> bool {
    const double zmin = std::min(oz + dz * ta, oz + dz * tb);
    if (zmin > block_z_max_[static_cast<size_t>(bj * num_blocks_x_ + bi)]) return false;
    return WalkGrid(x0_, y0_, kTileSize, bi * kTilesPerBlock, (bi + 1) * kTilesPerBlock, bj * kTilesPerBlock,
                    (bj + 1) * kTilesPerBlock, ox, oy, dx, dy, ta, tb, visit_tile);
  };
  WalkGrid(x0_, y0_, kBlockSize, 0, num_blocks_x_, 0, num_blocks_y_, ox, oy, dx, dy, t0, t1, visit_block);
  if constexpr (!kShadow) {
    if (hit) t_ground_cache = {id_, ox + dx * *hit, oy + dy * *hit, hit_ground};
  }
  return hit;
}

std::optional<double> Terrain::IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                            double max_range) const {
  return Cast<false>(origin, dir, max_range);
}

bool Terrain::Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range) const {
  return Cast<true>(origin, dir, max_range).has_value();
}

// ---------------------------------------------------------------------------
// Albedo.

Bounds2d Terrain::Domain() const {
  const Bounds2d& b = options_.bounds;
  const double m = options_.margin_m;
  return {b.x_min - m, b.x_max + m, b.y_min - m, b.y_max + m};
}

double Terrain::HeightBound(double x0, double y0, double x1, double y1) const {
  const auto clamp_x = [&](double x, int64_t n, double size) {
    return std::clamp<int64_t>(static_cast<int64_t>(std::floor((x - x0_) / size)), 0, n - 1);
  };
  const auto clamp_y = [&](double y, int64_t n, double size) {
    return std::clamp<int64_t>(static_cast<int64_t>(std::floor((y - y0_) / size)), 0, n - 1);
  };
  if ((x1 - x0) * (y1 - y0) > 16.0 * kTileSize * kTileSize) {
    double z = -kInf;
    for (int64_t j = clamp_y(y0, num_blocks_y_, kBlockSize); j <= clamp_y(y1, num_blocks_y_, kBlockSize); ++j) {
      for (int64_t i = clamp_x(x0, num_blocks_x_, kBlockSize); i <= clamp_x(x1, num_blocks_x_, kBlockSize); ++i) {
        z = std::max(z, block_z_max_[static_cast<size_t>(j * num_blocks_x_ + i)]);
      }
    }
    return z;
  }
  double z = -kInf;
  for (int64_t tj = clamp_y(y0, num_tiles_y_, kTileSize); tj <= clamp_y(y1, num_tiles_y_, kTileSize); ++tj) {
    for (int64_t ti = clamp_x(x0, num_tiles_x_, kTileSize); ti <= clamp_x(x1, num_tiles_x_, kTileSize); ++ti) {
      const TilePlane p = GetTileBound(ti, tj);
      // The plane's maximum over the tile ∩ rectangle, at a corner.
      const double cx = x0_ + (static_cast<double>(ti) + 0.5) * kTileSize;
      const double cy = y0_ + (static_cast<double>(tj) + 0.5) * kTileSize;
      const double ax = std::max(x0, cx - 0.5 * kTileSize), bx = std::min(x1, cx + 0.5 * kTileSize);
      const double ay = std::max(y0, cy - 0.5 * kTileSize), by = std::min(y1, cy + 0.5 * kTileSize);
      z = std::max(z, p.z + std::max(p.gx * (ax - cx), p.gx * (bx - cx)) + std::max(p.gy * (ay - cy), p.gy * (by - cy)));
    }
  }
  return z;
}

void Terrain::HeightAndGradientAt(double x, double y, double* z, Eigen::Vector2d* gradient) const {
  const NoiseSample s = HeightAndGradient(x, y);
  *z = s.value;
  *gradient = s.gradient;
}

void Terrain::SampleGrid(double x0, double y0, double spacing, int nx, int ny, float* z, float* gx, float* gy,
                         float* albedo) const {
  if (options_.kind != TerrainKind::kPolygons) {
    Surface::SampleGrid(x0, y0, spacing, nx, ny, z, gx, gy, albedo);
    return;
  }
  const double fp = std::max(spacing, 1e-5);
  // Both paths below take the noise fields a row at a time.
  RowNoise noise(*this, nx, fp);
  std::vector<double> xs(static_cast<size_t>(nx));
  for (int i = 0; i < nx; ++i) xs[static_cast<size_t>(i)] = x0 + i * spacing;
  if (spacing < 1.0 / 16.0) {
    // As HeightAndGradient and PolygonAlbedo sample by sample, sharing the
    // tile lookup and the trough field between height and albedo.
    for (int j = 0; j < ny; ++j) {
      const double y = y0 + j * spacing;
      noise.Compute(xs.data(), y);
      for (int i = 0; i < nx; ++i) {
        const double x = xs[static_cast<size_t>(i)];
        const size_t k = static_cast<size_t>(j) * nx + i;
        const RowNoise::At point_noise(noise, static_cast<size_t>(i));
        GroundDetail d;
        const NoiseSample s = Sample(x, y, &d, point_noise);
        z[k] = static_cast<float>(s.value);
        gx[k] = static_cast<float>(s.gradient.x());
        gy[k] = static_cast<float>(s.gradient.y());
        albedo[k] = static_cast<float>(
            std::clamp(PolygonAlbedoWithRock(x, y, fp, d.rock, d.rock_height, point_noise, d.trough), 0.0, 1.0));
      }
    }
    return;
  }
  if (rock_density_ <= 0.0) {
    Surface::SampleGrid(x0, y0, spacing, nx, ny, z, gx, gy, albedo);
    return;
  }
  const double span_x = (nx - 1) * spacing, span_y = (ny - 1) * spacing;
  // Grids coarser than the largest rock sample the rock-free ground: a rock
  // there is smaller than a texel (point samples of it would only alias).
  const std::vector<RockShape> rocks = spacing <= options_.rock_diameter_max_m
                                           ? GenerateRocks(x0, y0, x0 + span_x, y0 + span_y)
                                           : std::vector<RockShape>{};
  // Each sample's candidate rocks: those whose bounding circle reaches it.
  std::vector<std::vector<uint32_t>> at(static_cast<size_t>(nx) * ny);
  for (size_t k = 0; k < rocks.size(); ++k) {
    const RockShape& r = rocks[k];
    const int i0 = std::max(0, static_cast<int>(std::ceil((r.cx - r.reach - x0) / spacing)));
    const int i1 = std::min(nx - 1, static_cast<int>(std::floor((r.cx + r.reach - x0) / spacing)));
    const int j0 = std::max(0, static_cast<int>(std::ceil((r.cy - r.reach - y0) / spacing)));
    const int j1 = std::min(ny - 1, static_cast<int>(std::floor((r.cy + r.reach - y0) / spacing)));
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) at[static_cast<size_t>(j) * nx + i].push_back(static_cast<uint32_t>(k));
    }
  }
  for (int j = 0; j < ny; ++j) {
    const double y = y0 + j * spacing;
    noise.Compute(xs.data(), y);
    for (int i = 0; i < nx; ++i) {
      const double x = xs[static_cast<size_t>(i)];
      const size_t k = static_cast<size_t>(j) * nx + i;
      const RowNoise::At point_noise(noise, static_cast<size_t>(i));
      NoiseSample s = Evaluate(x, y, true, nullptr, nullptr, 0, point_noise);
      const RockShape* rock = nullptr;
      double rock_height = 0.0;
      for (const uint32_t r : at[k]) {
        NoiseSample add;
        if (AddRock(rocks[r], x, y, &add)) {
          s.value += add.value;
          s.gradient += add.gradient;
          if (add.value > 0.0) {
            rock = &rocks[r];
            rock_height = add.value;
          }
          break;  // rocks do not overlap
        }
      }
      z[k] = static_cast<float>(s.value);
      gx[k] = static_cast<float>(s.gradient.x());
      gy[k] = static_cast<float>(s.gradient.y());
      albedo[k] = static_cast<float>(
          std::clamp(PolygonAlbedoWithRock(x, y, fp, rock, rock_height, point_noise), 0.0, 1.0));
    }
  }
}

double Terrain::Albedo(double x, double y) const { return FilteredAlbedo(x, y, 0.0); }

double Terrain::FilteredAlbedo(double x, double y, double footprint_m) const {
  const double fp = std::max(footprint_m, 1e-5);
  return options_.kind == TerrainKind::kFlat ? FlatAlbedo(x, y, fp) : PolygonAlbedo(x, y, fp);
}

double Terrain::PolygonAlbedo(double x, double y, double fp) const {
  double rh = 0.0;
  const RockShape* r = RockAt(x, y, &rh);
  return PolygonAlbedoWithRock(x, y, fp, r, rh, PointNoise(*this));
}

template <typename Noise>
double Terrain::PolygonAlbedoWithRock(double x, double y, double fp, const RockShape* r, double rh, const Noise& noise,
                                      double trough_depth) const {
  const TerrainOptions& o = options_;
  double a = o.ground_albedo;
  a *= std::exp(2.0 * o.albedo_variation * noise.AlbedoLarge(x, y));
  a *= std::exp(0.8 * noise.AlbedoMedium(x, y, fp));
  // Darker fines on trough floors.
  if (!edges_.empty()) {
    const double t = std::isnan(trough_depth) ? TroughField(x, y).value : trough_depth;
    const double ref = std::max(0.5 * o.trough_depth_min_m, 0.02);
    a *= 1.0 + (o.trough_albedo_factor - 1.0) * Smoothstep(0.0, ref, t);
  }
  // gap_mean_ is the mean of (1 − 0.4 (1 − smoothstep)); GravelMean rescales it for other gap depths.
  for (int layer = 0; layer < static_cast<int>(kGravel.size()); ++layer) a *= noise.Gravel(layer, x, y, fp);
  a *= 1.0 + 0.25 * noise.AlbedoFine(x, y, fp);
  // Rocks.
  if (r != nullptr) {
    const uint64_t gravel_seed = StreamSeed(o.seed, kStreamGravel);
    const double alpha = Smoothstep(0.0, std::min(0.003, 0.5 * static_cast<double>(r->h)), rh);
    const double ox = UnitFromHash(r->id, 20) * 100.0, oy = UnitFromHash(r->id, 21) * 100.0;
    double ra = r->albedo * std::exp(0.6 * rock_texture_.FilteredValue(x + ox, y + oy, fp));
    ra *= GravelLayer(x + ox, y + oy, 0.015, 0.15, 0.0, gravel_gap_mean_, gravel_seed + 3, fp);
    a = (1.0 - alpha) * a + alpha * ra;
  }
  return std::clamp(a, 0.01, 0.95);
}

double Terrain::FlatAlbedo(double x, double y, double fp) const {
  const TerrainOptions& o = options_;
  const uint64_t seed = StreamSeed(o.seed, kStreamGravel);
  double a = o.flat_albedo;
  a *= std::exp(0.5 * albedo_large_.Value(x, y));             // stains, 1.5 m and finer
  a *= std::exp(0.8 * albedo_medium_.FilteredValue(x, y, fp));  // patches, 40 cm down to 1 cm
  a *= GravelLayer(x, y, 0.012, 0.45, 0.35, gravel_gap_mean_, seed, fp);  // aggregate
  a *= GravelLayer(x, y, 0.004, 0.35, 0.2, gravel_gap_mean_, seed + 1, fp);
  a *= 1.0 + 0.2 * albedo_fine_.FilteredValue(x, y, fp);
  // Hairline cracks: boundaries of 0.9 m cells where a mask field allows.
  {
    constexpr double kCell = 0.9, kWidth = 0.003;
    const double w = LayerWeight(2.0 * kWidth, fp);
    if (w > 0.0) {
      const double mask = Smoothstep(0.05, 0.25, rock_texture_.Value(x, y));
      if (mask > 0.0) {
        const CellularSample c = Cellular(x / kCell, y / kCell, seed + 7, 1.0);
        const double edge = (c.f2 - c.f1) * kCell * 0.5;  // ~distance to the boundary [m]
        a *= 1.0 - 0.5 * w * mask * (1.0 - Smoothstep(0.0, kWidth, edge));
      }
    }
  }
  if (o.paving_joint_spacing_m > 0.0) {
    constexpr double kJoint = 0.005;
    const double s = o.paving_joint_spacing_m;
    const double ex = std::abs(x - s * std::round(x / s)), ey = std::abs(y - s * std::round(y / s));
    const double w = LayerWeight(2.0 * kJoint, fp);
    const double joint = 1.0 - Smoothstep(0.5 * kJoint, kJoint, std::min(ex, ey));
    a *= 1.0 - 0.5 * (w * joint + (1.0 - w) * std::min(1.0, 2.0 * kJoint / s));
  }
  return std::clamp(a, 0.01, 0.95);
}

}  // namespace traverse::sim
