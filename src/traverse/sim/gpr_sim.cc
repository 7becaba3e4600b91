#include "traverse/sim/gpr_sim.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <unordered_map>
#include <utility>

#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/random.h"
#include "traverse/util/thread_pool.h"

namespace traverse::sim {
namespace {

constexpr double kSpeedOfLightMPerNs = 0.299792458;
constexpr double kDegToRad = std::numbers::pi / 180.0;
// Larger than any index of a cell (tile or bucket) used as a key half.
constexpr int64_t kMaxCellIndex = int64_t{1} << 30;
// Largest grid the table is sampled on; coarser spacing beyond.
constexpr double kMaxTableNodes = 16e6;
// Table facets are generated in square tiles of about this size [m].
constexpr double kTileSizeM = 1.0;
// Point reflectors are bucketed in cells of this size [m].
constexpr double kPointCellM = 2.0;
// The Ricker wavelet is evaluated over ±this many periods (exp(-25) beyond).
constexpr double kWaveletHalfWidthPeriods = 1.6;
// The aperture taper starts at this fraction of max_incidence_deg.
constexpr double kTaperStart = 0.7;

// Independent random streams of one seed (util/random.h): the engine of
// stream s, item `index` (the trace number for the noise) is seeded with a
// hash of (seed, s, index).
enum class Stream : uint64_t { kDepth = 1, kWedges = 2, kPoints = 3, kNoise = 4 };
Rng StreamRng(uint64_t seed, Stream stream, uint64_t index = 0) {
  return Rng(SplitMix64(SplitMix64(seed ^ SplitMix64(static_cast<uint64_t>(stream) * 0x100000001B3ull + index))));
}

double Reflection(double v_from, double v_to) { return (v_to - v_from) / (v_to + v_from); }

// Catmull-Rom weights (and their derivatives) of the 4 nodes around t in [0, 1].
void CatmullRom(double t, double w[4], double dw[4]) {
  const double t2 = t * t, t3 = t2 * t;
  w[0] = 0.5 * (-t3 + 2.0 * t2 - t);
  w[1] = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0);
  w[2] = 0.5 * (-3.0 * t3 + 4.0 * t2 + t);
  w[3] = 0.5 * (t3 - t2);
  dw[0] = 0.5 * (-3.0 * t2 + 4.0 * t - 1.0);
  dw[1] = 0.5 * (9.0 * t2 - 10.0 * t);
  dw[2] = 0.5 * (-9.0 * t2 + 8.0 * t + 1.0);
  dw[3] = 0.5 * (3.0 * t2 - 2.0 * t);
}

// Whether segment p-q meets the rectangle `b` (Liang-Barsky clipping).
bool SegmentMeetsBox(const Eigen::Vector2d& p, const Eigen::Vector2d& q, const Bounds2d& b) {
  double t0 = 0.0, t1 = 1.0;
  const Eigen::Vector2d d = q - p;
  const double lo[2] = {b.x_min, b.y_min}, hi[2] = {b.x_max, b.y_max};
  for (int k = 0; k < 2; ++k) {
    if (d[k] == 0.0) {
      if (p[k] < lo[k] || p[k] > hi[k]) return false;
      continue;
    }
    double a = (lo[k] - p[k]) / d[k], c = (hi[k] - p[k]) / d[k];
    if (a > c) std::swap(a, c);
    t0 = std::max(t0, a);
    t1 = std::min(t1, c);
    if (t0 > t1) return false;
  }
  return true;
}

double DistanceToSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double s = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + s * ab)).norm();
}

// Clips [*lo, *hi] to where g0 + λ (g1 - g0) <= 0.
void ClipLinear(double g0, double g1, double* lo, double* hi) {
  if (g0 <= 0.0 && g1 <= 0.0) return;
  if (g0 > 0.0 && g1 > 0.0) {
    *hi = *lo - 1.0;  // empty
    return;
  }
  const double lambda = g0 / (g0 - g1);
  if (g0 > 0.0) {
    *lo = std::max(*lo, lambda);
  } else {
    *hi = std::min(*hi, lambda);
  }
}

// Fraction of the segment p0-p1 within [lo, hi] of its parameter that lies
// inside the wedge prism.
double FractionInWedge(const IceWedge& w, const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, double lo, double hi) {
  const double len = w.length_m();
  if (len <= 0.0 || w.height_m <= 0.0) return 0.0;
  const Eigen::Vector2d u = w.along(), n = w.across();
  const double half = 0.5 * w.top_width_m;
  auto constraints = [&](const Eigen::Vector3d& p, double g[5]) {
    const Eigen::Vector2d rel = p.head<2>() - w.a;
    const double s = rel.dot(u) / len;
    const double c = rel.dot(n);
    const double below_top = p.z() - w.TopZ(s);  // <= 0 inside
    const double open = half / w.height_m * (below_top + w.height_m);  // half width at this height
    g[0] = -s;
    g[1] = s - 1.0;
    g[2] = below_top;
    g[3] = c - open;
    g[4] = -c - open;
  };
  double g0[5], g1[5];
  constraints(p0, g0);
  constraints(p1, g1);
  for (int k = 0; k < 5; ++k) ClipLinear(g0[k], g1[k], &lo, &hi);
  return std::max(0.0, hi - lo);
}

// A reflecting facet: centre, unit normal (up for the table, outward for a
// wedge face) and weight (area × R for the table, area for wedge faces).
struct Facet {
  Eigen::Vector3d p;
  Eigen::Vector3d n;
  double weight;
};

struct WedgeFace {
  int wedge = 0;
  int along_count = 0, slant_count = 0;
  double along_step = 0.0;  // [m]
  std::vector<Facet> facets;  // [i_along * slant_count + i_slant]
};

// Packs a cell index pair into one key (both must be within ±2^30).
int64_t CellKey(int64_t i, int64_t j) {
  TRV_CHECK(std::abs(i) < kMaxCellIndex && std::abs(j) < kMaxCellIndex) << "cell " << i << ", " << j;
  return static_cast<int64_t>((static_cast<uint64_t>(i) << 32) ^ (static_cast<uint64_t>(j) & 0xFFFFFFFFull));
}

// Everything one trace needs to know about the medium along its rays.
struct RayContext {
  Eigen::Vector3d antenna;     // on the surface
  double table_z = 0.0;        // table under the antenna
  Eigen::Vector2d table_gradient = Eigen::Vector2d::Zero();
  double v_active = 0.12, v_permafrost = 0.14, v_ice = 0.168;
  double r_table = 0.0, r_top = 0.0;
  std::vector<const IceWedge*> wedges;  // those within reach
};

// One-way time [ns] from ctx.antenna to e, and the two-way transmission
// factor through the permafrost table.
double OneWayTime(const RayContext& ctx, const Eigen::Vector3d& e, double* transmission) {
  const Eigen::Vector3d d = e - ctx.antenna;
  const double r = d.norm();
  const double h_a = ctx.antenna.z() - ctx.table_z;
  const double h_e = e.z() - (ctx.table_z + ctx.table_gradient.dot(d.head<2>()));
  double f_active = 1.0;
  if (h_e < 0.0) f_active = h_a > 0.0 ? h_a / (h_a - h_e) : 0.0;
  double f_ice = 0.0;
  if (f_active < 1.0) {
    for (const IceWedge* w : ctx.wedges) f_ice += FractionInWedge(*w, ctx.antenna, e, f_active, 1.0);
    f_ice = std::min(f_ice, 1.0 - f_active);
  }
  const double f_permafrost = std::max(0.0, 1.0 - f_active - f_ice);
  if (transmission != nullptr) {
    *transmission = 1.0;
    if (f_active < 1.0) {
      const Eigen::Vector2d crossing = ctx.antenna.head<2>() + f_active * d.head<2>();
      double r_cross = ctx.r_table;
      for (const IceWedge* w : ctx.wedges) {
        if (w->TopContains(crossing)) r_cross = ctx.r_top;
      }
      *transmission = 1.0 - r_cross * r_cross;
    }
  }
  return r * (f_active / ctx.v_active + f_permafrost / ctx.v_permafrost + f_ice / ctx.v_ice);
}

RayContext MakeRayContext(const SubsurfaceModel& model, const Eigen::Vector3d& antenna) {
  RayContext ctx;
  ctx.antenna = antenna;
  ctx.table_z = model.TableHeight(antenna.x(), antenna.y());
  ctx.table_gradient = model.TableGradient(antenna.x(), antenna.y());
  ctx.v_active = model.active_velocity();
  ctx.v_permafrost = model.permafrost_velocity();
  ctx.v_ice = model.ice_velocity();
  ctx.r_table = model.TableReflection();
  ctx.r_top = model.WedgeTopReflection();
  return ctx;
}

nlohmann::json Json3(const Eigen::Vector3d& p) { return nlohmann::json::array({p.x(), p.y(), p.z()}); }
nlohmann::json Json2(const Eigen::Vector2d& p) { return nlohmann::json::array({p.x(), p.y()}); }

// The float32 value a DT1 header word will hold (through the bit pattern, so
// that no optimiser folds the round trip away).
double AsFloat32(double v) {
  const float f = static_cast<float>(v);
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  float back;
  std::memcpy(&back, &bits, sizeof back);
  return static_cast<double>(back);
}

}  // namespace

// --- Options -----------------------------------------------------------------

void SubsurfaceOptions::Check() const {
  auto fail = [](const char* field, const std::string& expectation) {
    throw Error("SubsurfaceOptions", field, expectation);
  };
  auto finite = [&](double v, const char* field) {
    if (!std::isfinite(v)) fail(field, fmt::format("a finite number, got {}", v));
  };
  finite(active_layer_depth_m, "active_layer_depth_m");
  if (active_layer_depth_m <= 0.0) fail("active_layer_depth_m", fmt::format("a depth > 0 m, got {}", active_layer_depth_m));
  finite(active_layer_depth_variation_m, "active_layer_depth_variation_m");
  if (active_layer_depth_variation_m < 0.0 || active_layer_depth_variation_m >= active_layer_depth_m) {
    fail("active_layer_depth_variation_m",
         fmt::format("a variation in [0, active_layer_depth_m = {}) m, got {}", active_layer_depth_m,
                     active_layer_depth_variation_m));
  }
  finite(active_layer_depth_wavelength_m, "active_layer_depth_wavelength_m");
  if (active_layer_depth_wavelength_m <= 0.0) {
    fail("active_layer_depth_wavelength_m", fmt::format("a wavelength > 0 m, got {}", active_layer_depth_wavelength_m));
  }
  finite(table_smoothing_m, "table_smoothing_m");
  if (table_smoothing_m < 0.0) fail("table_smoothing_m", fmt::format("a length >= 0 m, got {}", table_smoothing_m));
  finite(table_grid_m, "table_grid_m");
  if (table_grid_m <= 0.0) fail("table_grid_m", fmt::format("a spacing > 0 m, got {}", table_grid_m));
  for (const auto& [v, name] : {std::pair{active_layer_velocity_m_per_ns, "active_layer_velocity_m_per_ns"},
                                std::pair{permafrost_velocity_m_per_ns, "permafrost_velocity_m_per_ns"},
                                std::pair{ice_velocity_m_per_ns, "ice_velocity_m_per_ns"}}) {
    finite(v, name);
    if (v <= 0.0 || v > kSpeedOfLightMPerNs) fail(name, fmt::format("a velocity in (0, 0.2998] m/ns, got {}", v));
  }
  finite(wedge_height_min_m, "wedge_height_min_m");
  finite(wedge_height_max_m, "wedge_height_max_m");
  if (wedge_height_min_m <= 0.0 || wedge_height_max_m < wedge_height_min_m) {
    fail("wedge_height_min_m", fmt::format("0 < wedge_height_min_m <= wedge_height_max_m, got {} and {}",
                                           wedge_height_min_m, wedge_height_max_m));
  }
  finite(wedge_width_factor, "wedge_width_factor");
  if (wedge_width_factor <= 0.0) fail("wedge_width_factor", fmt::format("a factor > 0, got {}", wedge_width_factor));
  finite(point_density_per_m3, "point_density_per_m3");
  if (point_density_per_m3 < 0.0 || point_density_per_m3 > 1000.0) {
    fail("point_density_per_m3", fmt::format("a density in [0, 1000] per m³, got {}", point_density_per_m3));
  }
  finite(point_depth_min_m, "point_depth_min_m");
  finite(point_depth_max_m, "point_depth_max_m");
  if (point_depth_min_m < 0.0 || point_depth_max_m < point_depth_min_m) {
    fail("point_depth_min_m", fmt::format("0 <= point_depth_min_m <= point_depth_max_m, got {} and {}",
                                          point_depth_min_m, point_depth_max_m));
  }
  finite(point_radius_min_m, "point_radius_min_m");
  finite(point_radius_max_m, "point_radius_max_m");
  if (point_radius_min_m <= 0.0 || point_radius_max_m < point_radius_min_m) {
    fail("point_radius_min_m", fmt::format("0 < point_radius_min_m <= point_radius_max_m, got {} and {}",
                                           point_radius_min_m, point_radius_max_m));
  }
  finite(point_reflection_min, "point_reflection_min");
  finite(point_reflection_max, "point_reflection_max");
  if (point_reflection_min < -1.0 || point_reflection_max > 1.0 || point_reflection_max < point_reflection_min) {
    fail("point_reflection_min", fmt::format("-1 <= point_reflection_min <= point_reflection_max <= 1, got {} and {}",
                                             point_reflection_min, point_reflection_max));
  }
}

int GprSimOptions::points_per_trace() const {
  return static_cast<int>(std::llround(time_window_ns / sample_interval_ns));
}

void GprSimOptions::Check() const {
  auto fail = [](const char* field, const std::string& expectation) { throw Error("GprSimOptions", field, expectation); };
  auto finite = [&](double v, const char* field) {
    if (!std::isfinite(v)) fail(field, fmt::format("a finite number, got {}", v));
  };
  finite(antenna_frequency_mhz, "antenna_frequency_mhz");
  if (antenna_frequency_mhz <= 0.0) fail("antenna_frequency_mhz", fmt::format("a frequency > 0 MHz, got {}", antenna_frequency_mhz));
  finite(sample_interval_ns, "sample_interval_ns");
  const double quarter_period_ns = 250.0 / antenna_frequency_mhz;
  if (sample_interval_ns <= 0.0 || sample_interval_ns > quarter_period_ns) {
    fail("sample_interval_ns", fmt::format("an interval in (0, {}] ns (a quarter period at {} MHz), got {}",
                                           quarter_period_ns, antenna_frequency_mhz, sample_interval_ns));
  }
  finite(time_window_ns, "time_window_ns");
  const double ratio = time_window_ns / sample_interval_ns;
  if (time_window_ns <= 0.0 || ratio > 65536.5 || ratio < 0.5 || std::abs(ratio - std::round(ratio)) > 1e-6 * ratio) {
    fail("time_window_ns", fmt::format("a whole number (1 to 65536) of sample intervals of {} ns, got {} ns",
                                       sample_interval_ns, time_window_ns));
  }
  if (time_zero_sample < 0 || time_zero_sample >= points_per_trace()) {
    fail("time_zero_sample", fmt::format("a sample index in [0, {}), got {}", points_per_trace(), time_zero_sample));
  }
  finite(trace_spacing_m, "trace_spacing_m");
  if (trace_spacing_m <= 0.0) fail("trace_spacing_m", fmt::format("a spacing > 0 m, got {}", trace_spacing_m));
  if (!rover_from_antenna.translation.allFinite() || !rover_from_antenna.rotation.coeffs().allFinite()) {
    fail("rover_from_antenna", "a finite pose");
  }
  finite(attenuation_np_per_m, "attenuation_np_per_m");
  if (attenuation_np_per_m < 0.0) fail("attenuation_np_per_m", fmt::format("an attenuation >= 0 Np/m, got {}", attenuation_np_per_m));
  finite(directivity_exponent, "directivity_exponent");
  if (directivity_exponent < 0.0) fail("directivity_exponent", fmt::format("an exponent >= 0, got {}", directivity_exponent));
  finite(max_incidence_deg, "max_incidence_deg");
  if (max_incidence_deg <= 0.0 || max_incidence_deg > 85.0) {
    fail("max_incidence_deg", fmt::format("an angle in (0, 85] degrees, got {}", max_incidence_deg));
  }
  finite(facet_size_m, "facet_size_m");
  if (facet_size_m <= 0.0) fail("facet_size_m", fmt::format("a size > 0 m, got {}", facet_size_m));
  finite(direct_wave_amplitude, "direct_wave_amplitude");
  if (direct_wave_amplitude < 0.0) fail("direct_wave_amplitude", fmt::format("an amplitude >= 0, got {}", direct_wave_amplitude));
  finite(noise_rms, "noise_rms");
  if (noise_rms < 0.0) fail("noise_rms", fmt::format("an RMS >= 0, got {}", noise_rms));
  finite(counts_per_unit, "counts_per_unit");
  if (counts_per_unit <= 0.0) fail("counts_per_unit", fmt::format("a scale > 0, got {}", counts_per_unit));
}

// --- IceWedge ------------------------------------------------------------

std::pair<Eigen::Vector3d, Eigen::Vector3d> IceWedge::TopEdge(int side) const {
  const Eigen::Vector2d offset = static_cast<double>(side) * 0.5 * top_width_m * across();
  const Eigen::Vector2d pa = a + offset, pb = b + offset;
  return {Eigen::Vector3d(pa.x(), pa.y(), top_z_a), Eigen::Vector3d(pb.x(), pb.y(), top_z_b)};
}

std::pair<Eigen::Vector3d, Eigen::Vector3d> IceWedge::TipLine() const {
  return {Eigen::Vector3d(a.x(), a.y(), top_z_a - height_m), Eigen::Vector3d(b.x(), b.y(), top_z_b - height_m)};
}

bool IceWedge::TopContains(const Eigen::Vector2d& xy) const {
  const double len = length_m();
  if (len <= 0.0) return false;
  const Eigen::Vector2d rel = xy - a;
  const double s = rel.dot(along());
  return s >= 0.0 && s <= len && std::abs(rel.dot(across())) <= 0.5 * top_width_m;
}

// --- SubsurfaceModel -------------------------------------------------------

SubsurfaceModel::SubsurfaceModel(const Surface& surface, const SubsurfaceOptions& options, const Bounds2d& region)
    : options_(options), region_(region) {
  options_.Check();
  TRV_CHECK(region.x_max >= region.x_min && region.y_max >= region.y_min) << "empty subsurface region";

  // The smoothed surface on a grid with a margin for the blur.
  const double sigma = options_.table_smoothing_m;
  const double width = region.x_max - region.x_min, height = region.y_max - region.y_min;
  step_ = options_.table_grid_m;
  auto margin = [&] { return 3.0 * sigma + 2.0 * step_; };
  while ((width + 2 * margin()) * (height + 2 * margin()) / (step_ * step_) > kMaxTableNodes) step_ *= 1.5;
  x0_ = region.x_min - margin();
  y0_ = region.y_min - margin();
  nx_ = static_cast<int>(std::ceil((width + 2 * margin()) / step_)) + 1;
  ny_ = static_cast<int>(std::ceil((height + 2 * margin()) / step_)) + 1;
  const Bounds2d sb = surface.bounds();
  std::vector<double> raw(static_cast<size_t>(nx_) * static_cast<size_t>(ny_));
  for (int j = 0; j < ny_; ++j) {
    const double y = std::clamp(y0_ + j * step_, sb.y_min, sb.y_max);
    for (int i = 0; i < nx_; ++i) {
      const double x = std::clamp(x0_ + i * step_, sb.x_min, sb.x_max);
      raw[static_cast<size_t>(j) * nx_ + i] = surface.SmoothHeight(x, y);
    }
  }
  smoothed_ = raw;
  if (sigma > 0.0) {
    // Separable Gaussian; near the edges the truncated kernel is renormalised.
    const int radius = static_cast<int>(std::ceil(3.0 * sigma / step_));
    std::vector<double> kernel(2 * radius + 1);
    for (int k = -radius; k <= radius; ++k) kernel[k + radius] = std::exp(-0.5 * std::pow(k * step_ / sigma, 2));
    std::vector<double> tmp(raw.size());
    for (int j = 0; j < ny_; ++j) {
      for (int i = 0; i < nx_; ++i) {
        double sum = 0.0, norm = 0.0;
        for (int k = std::max(-radius, -i); k <= std::min(radius, nx_ - 1 - i); ++k) {
          sum += kernel[k + radius] * raw[static_cast<size_t>(j) * nx_ + i + k];
          norm += kernel[k + radius];
        }
        tmp[static_cast<size_t>(j) * nx_ + i] = sum / norm;
      }
    }
    for (int j = 0; j < ny_; ++j) {
      for (int i = 0; i < nx_; ++i) {
        double sum = 0.0, norm = 0.0;
        for (int k = std::max(-radius, -j); k <= std::min(radius, ny_ - 1 - j); ++k) {
          sum += kernel[k + radius] * tmp[static_cast<size_t>(j + k) * nx_ + i];
          norm += kernel[k + radius];
        }
        smoothed_[static_cast<size_t>(j) * nx_ + i] = sum / norm;
      }
    }
  }

  // Slow depth variation: four plane waves, amplitude growing with wavelength.
  Rng depth_rng = StreamRng(options_.seed, Stream::kDepth);
  wave_norm_ = 0.0;
  for (const double factor : {1.0, 1.7, 2.9, 4.6}) {
    const double wavelength = factor * options_.active_layer_depth_wavelength_m;
    const double direction = depth_rng.Uniform(0.0, 2.0 * std::numbers::pi);
    wave_vectors_.push_back(2.0 * std::numbers::pi / wavelength *
                            Eigen::Vector2d(std::cos(direction), std::sin(direction)));
    wave_phases_.push_back(depth_rng.Uniform(0.0, 2.0 * std::numbers::pi));
    wave_amplitudes_.push_back(factor);
    wave_norm_ += factor;
  }

  // One wedge per trough; every trough draws its height, in or out of the
  // region, so a wedge does not change with the region.
  if (options_.ice_wedges) {
    Rng wedge_rng = StreamRng(options_.seed, Stream::kWedges);
    const Bounds2d grown{region.x_min - 1.0, region.x_max + 1.0, region.y_min - 1.0, region.y_max + 1.0};
    const std::vector<TroughSegment> troughs = surface.Troughs();
    for (size_t i = 0; i < troughs.size(); ++i) {
      const double h = wedge_rng.Uniform(options_.wedge_height_min_m, options_.wedge_height_max_m);
      const TroughSegment& t = troughs[i];
      if ((t.b - t.a).norm() <= 0.0 || t.width_m <= 0.0) continue;
      if (!SegmentMeetsBox(t.a, t.b, grown)) continue;
      wedges_.push_back(MakeWedge(t, h, static_cast<int>(i)));
    }
  }

  // Point reflectors through the region and depth range.
  const double volume = width * height * (options_.point_depth_max_m - options_.point_depth_min_m);
  const auto count = static_cast<int64_t>(std::llround(options_.point_density_per_m3 * volume));
  TRV_CHECK_LE(count, int64_t{100000000}) << "point reflectors";
  Rng point_rng = StreamRng(options_.seed, Stream::kPoints);
  points_.reserve(static_cast<size_t>(std::max<int64_t>(count, 0)));
  for (int64_t k = 0; k < count; ++k) {
    const double x = point_rng.Uniform(region.x_min, region.x_max);
    const double y = point_rng.Uniform(region.y_min, region.y_max);
    const double depth = point_rng.Uniform(options_.point_depth_min_m, options_.point_depth_max_m);
    PointReflector p;
    p.position = Eigen::Vector3d(x, y, surface.SmoothHeight(std::clamp(x, sb.x_min, sb.x_max),
                                                            std::clamp(y, sb.y_min, sb.y_max)) - depth);
    p.radius_m = point_rng.Uniform(options_.point_radius_min_m, options_.point_radius_max_m);
    p.reflection_coefficient = point_rng.Uniform(options_.point_reflection_min, options_.point_reflection_max);
    points_.push_back(p);
  }
}

double SubsurfaceModel::ActiveLayerDepth(double x, double y) const {
  double s = 0.0;
  for (size_t k = 0; k < wave_vectors_.size(); ++k) {
    s += wave_amplitudes_[k] * std::sin(wave_vectors_[k].dot(Eigen::Vector2d(x, y)) + wave_phases_[k]);
  }
  return options_.active_layer_depth_m + options_.active_layer_depth_variation_m * s / wave_norm_;
}

namespace {

// Catmull-Rom value and gradient of a grid; outside it the border continues.
void SampleGrid(const std::vector<double>& v, int nx, int ny, double x0, double y0, double step, double x, double y,
                double* value, Eigen::Vector2d* gradient) {
  const double gx = std::clamp((x - x0) / step, 0.0, nx - 1.0);
  const double gy = std::clamp((y - y0) / step, 0.0, ny - 1.0);
  const int ix = std::min(static_cast<int>(gx), nx - 2 < 0 ? 0 : nx - 2);
  const int iy = std::min(static_cast<int>(gy), ny - 2 < 0 ? 0 : ny - 2);
  double wx[4], dwx[4], wy[4], dwy[4];
  CatmullRom(gx - ix, wx, dwx);
  CatmullRom(gy - iy, wy, dwy);
  double f = 0.0, fx = 0.0, fy = 0.0;
  for (int b = 0; b < 4; ++b) {
    const int j = std::clamp(iy - 1 + b, 0, ny - 1);
    for (int a = 0; a < 4; ++a) {
      const int i = std::clamp(ix - 1 + a, 0, nx - 1);
      const double node = v[static_cast<size_t>(j) * nx + i];
      f += wx[a] * wy[b] * node;
      fx += dwx[a] * wy[b] * node;
      fy += wx[a] * dwy[b] * node;
    }
  }
  *value = f;
  if (gradient != nullptr) *gradient = Eigen::Vector2d(fx, fy) / step;
}

}  // namespace

double SubsurfaceModel::SmoothedSurface(double x, double y) const {
  double z;
  SampleGrid(smoothed_, nx_, ny_, x0_, y0_, step_, x, y, &z, nullptr);
  return z;
}

double SubsurfaceModel::TableHeight(double x, double y) const { return SmoothedSurface(x, y) - ActiveLayerDepth(x, y); }

Eigen::Vector2d SubsurfaceModel::TableGradient(double x, double y) const {
  double z;
  Eigen::Vector2d g;
  SampleGrid(smoothed_, nx_, ny_, x0_, y0_, step_, x, y, &z, &g);
  Eigen::Vector2d depth_gradient = Eigen::Vector2d::Zero();
  for (size_t k = 0; k < wave_vectors_.size(); ++k) {
    depth_gradient += wave_amplitudes_[k] * std::cos(wave_vectors_[k].dot(Eigen::Vector2d(x, y)) + wave_phases_[k]) *
                      wave_vectors_[k];
  }
  return g - options_.active_layer_depth_variation_m / wave_norm_ * depth_gradient;
}

double SubsurfaceModel::TableReflection() const { return Reflection(active_velocity(), permafrost_velocity()); }
double SubsurfaceModel::WedgeTopReflection() const { return Reflection(active_velocity(), ice_velocity()); }
double SubsurfaceModel::WedgeFaceReflection() const { return Reflection(permafrost_velocity(), ice_velocity()); }

IceWedge SubsurfaceModel::MakeWedge(const TroughSegment& trough, double height_m, int index) const {
  IceWedge w;
  w.a = trough.a;
  w.b = trough.b;
  w.top_width_m = options_.wedge_width_factor * trough.width_m;
  w.height_m = height_m;
  w.top_z_a = TableHeight(trough.a.x(), trough.a.y());
  w.top_z_b = TableHeight(trough.b.x(), trough.b.y());
  w.trough_index = index;
  return w;
}

void SubsurfaceModel::AddIceWedge(const TroughSegment& trough, double height_m) {
  TRV_CHECK((trough.b - trough.a).norm() > 0.0 && trough.width_m > 0.0 && height_m > 0.0) << "degenerate ice wedge";
  wedges_.push_back(MakeWedge(trough, height_m, -1));
}

nlohmann::json SubsurfaceModel::ToJson() const {
  nlohmann::json wedges = nlohmann::json::array();
  for (const IceWedge& w : wedges_) {
    const auto left = w.TopEdge(+1), right = w.TopEdge(-1), tip = w.TipLine();
    wedges.push_back({{"trough_index", w.trough_index},
                      {"a", Json2(w.a)},
                      {"b", Json2(w.b)},
                      {"top_width_m", w.top_width_m},
                      {"height_m", w.height_m},
                      {"top_z", {w.top_z_a, w.top_z_b}},
                      {"top_edges", {{Json3(left.first), Json3(left.second)}, {Json3(right.first), Json3(right.second)}}},
                      {"tip_line", {Json3(tip.first), Json3(tip.second)}}});
  }
  nlohmann::json points = nlohmann::json::array();
  for (const PointReflector& p : points_) {
    points.push_back({{"position", Json3(p.position)},
                      {"radius_m", p.radius_m},
                      {"reflection_coefficient", p.reflection_coefficient}});
  }
  return {{"region", {{"x_min", region_.x_min}, {"x_max", region_.x_max}, {"y_min", region_.y_min}, {"y_max", region_.y_max}}},
          {"seed", options_.seed},
          {"velocities_m_per_ns",
           {{"active_layer", active_velocity()}, {"permafrost", permafrost_velocity()}, {"ice", ice_velocity()}}},
          {"reflection_coefficients",
           {{"permafrost_table", TableReflection()}, {"wedge_top", WedgeTopReflection()}, {"wedge_face", WedgeFaceReflection()}}},
          {"permafrost_table",
           {{"mean_depth_m", options_.active_layer_depth_m},
            {"depth_variation_m", options_.active_layer_depth_variation_m},
            {"variation_wavelength_m", options_.active_layer_depth_wavelength_m},
            {"smoothing_m", options_.table_smoothing_m}}},
          {"ice_wedges", wedges},
          {"point_reflectors", points}};
}

// --- Triggering --------------------------------------------------------------

std::vector<GprTrigger> TriggerGprTraces(const Trajectory& site_from_rover, const Rigid3d& rover_from_antenna,
                                         double spacing_m) {
  TRV_CHECK(std::isfinite(spacing_m) && spacing_m > 0.0) << "trace spacing " << spacing_m;
  std::vector<GprTrigger> out;
  if (site_from_rover.empty()) return out;
  auto antenna_pose = [&](double t) { return *site_from_rover.Interpolate(t) * rover_from_antenna; };
  auto emit = [&](double t, double distance) {
    const Rigid3d pose = antenna_pose(t);
    GprTrigger g;
    g.trace = static_cast<int64_t>(out.size()) + 1;
    g.t = t;
    g.distance_m = distance;
    g.antenna_in_site = pose.translation;
    g.boresight_in_site = pose.rotation * -Eigen::Vector3d::UnitZ();
    out.push_back(g);
  };
  emit(site_from_rover.front().t, 0.0);
  // Where the antenna rotates with the rover it moves on a curve: walk it in
  // sub-steps short against the spacing; straight motion needs none.
  const double lever = rover_from_antenna.translation.norm();
  double travelled = 0.0;
  int64_t next = 1;  // the next trigger fires at next × spacing
  constexpr double kTolerance = 1e-9;  // [m]
  Eigen::Vector3d previous = antenna_pose(site_from_rover.front().t).translation;
  double previous_t = site_from_rover.front().t;
  for (size_t i = 1; i < site_from_rover.size(); ++i) {
    const StampedPose& p0 = site_from_rover[i - 1];
    const StampedPose& p1 = site_from_rover[i];
    const double angle = RotationAngle(p0.pose.rotation.conjugate() * p1.pose.rotation);
    const int substeps = std::max(1, static_cast<int>(std::ceil(angle * lever / (0.02 * spacing_m))));
    for (int s = 1; s <= substeps; ++s) {
      const double t = s == substeps ? p1.t : p0.t + (p1.t - p0.t) * s / substeps;
      const Eigen::Vector3d position = antenna_pose(t).translation;
      const double d = (position - previous).norm();
      while (d > 0.0 && travelled + d >= static_cast<double>(next) * spacing_m - kTolerance) {
        const double target = static_cast<double>(next) * spacing_m;
        const double fraction = std::clamp((target - travelled) / d, 0.0, 1.0);
        emit(previous_t + fraction * (t - previous_t), target);
        ++next;
      }
      travelled += d;
      previous = position;
      previous_t = t;
    }
  }
  return out;
}

Bounds2d SubsurfaceRegion(const std::vector<GprTrigger>& triggers, const SubsurfaceOptions& subsurface,
                          const GprSimOptions& gpr) {
  TRV_CHECK(!triggers.empty()) << "no GPR triggers";
  double deepest = subsurface.active_layer_depth_m + subsurface.active_layer_depth_variation_m;
  if (subsurface.ice_wedges) deepest += subsurface.wedge_height_max_m;
  if (subsurface.point_density_per_m3 > 0.0) deepest = std::max(deepest, subsurface.point_depth_max_m);
  const double margin = (deepest + 0.5) * std::tan(gpr.max_incidence_deg * kDegToRad) + 1.0;
  Bounds2d b{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
             std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (const GprTrigger& g : triggers) {
    b.x_min = std::min(b.x_min, g.antenna_in_site.x());
    b.x_max = std::max(b.x_max, g.antenna_in_site.x());
    b.y_min = std::min(b.y_min, g.antenna_in_site.y());
    b.y_max = std::max(b.y_max, g.antenna_in_site.y());
  }
  return {b.x_min - margin, b.x_max + margin, b.y_min - margin, b.y_max + margin};
}

// --- Synthesis -----------------------------------------------------------------

double Ricker(double t_ns, double frequency_mhz) {
  const double a = std::numbers::pi * frequency_mhz * 1e-3 * t_ns;
  const double a2 = a * a;
  return (1.0 - 2.0 * a2) * std::exp(-a2);
}

namespace {

// d/dt of Ricker [1/ns].
double RickerDerivative(double t_ns, double frequency_mhz) {
  const double f = frequency_mhz * 1e-3;
  const double a2 = std::numbers::pi * std::numbers::pi * f * f * t_ns * t_ns;
  return -2.0 * std::numbers::pi * std::numbers::pi * f * f * t_ns * (3.0 - 2.0 * a2) * std::exp(-a2);
}

// What SimulateGpr shares between traces.
struct Synthesis {
  const SubsurfaceModel* model = nullptr;
  GprSimOptions options;
  int points = 0;
  double dt = 0.0;
  int half_width = 0;             // wavelet support, samples each side
  std::vector<double> ricker;     // w(m dt), m in [-half_width, half_width]
  std::vector<double> dricker;    // ẇ(m dt)
  double cos_max = 0.0, cos_max2 = 0.0, cos_taper = 0.0;
  double tan_max = 0.0;
  double max_time_ns = 0.0;       // latest arrival that can reach the window
  // Permafrost table facets by tile.
  double tile_size = 1.0;
  int tile_facets = 1;            // facets per tile side
  std::unordered_map<int64_t, std::vector<Facet>> tiles;
  std::vector<WedgeFace> faces;   // two per wedge
  std::unordered_map<int64_t, std::vector<int>> point_cells;
  double deepest_point = 0.0;     // largest antenna height above a point, for the point aperture

  // 1 inside the taper start, 0 at the aperture edge, C¹ smoothstep in
  // cos θ between.
  double Taper(double c) const {
    if (c >= cos_taper) return 1.0;
    const double x = (c - cos_max) / (cos_taper - cos_max);
    return x * x * (3.0 - 2.0 * x);
  }
  double Pattern(double c) const {
    const double n = options.directivity_exponent;
    if (n == 0.0) return 1.0;
    if (n == 1.0) return c * c;
    return std::pow(c, 2.0 * n);
  }
  // Horizontal reach of the table facets around an antenna: the aperture at
  // the table's depth there, plus 0.5 m for the table deepening within it
  // (its depth varies over >= 15 m wavelengths).
  double TableReach(const Eigen::Vector3d& antenna) const {
    const double depth = antenna.z() - model->TableHeight(antenna.x(), antenna.y());
    return (std::max(depth, 0.0) + 0.5) * tan_max + options.facet_size_m;
  }
};

std::vector<Facet> MakeTableTile(const Synthesis& syn, int64_t ti, int64_t tj,
                                 const std::vector<const IceWedge*>& wedges) {
  const SubsurfaceModel& model = *syn.model;
  const double fs = syn.options.facet_size_m;
  const double r_table = model.TableReflection(), r_top = model.WedgeTopReflection();
  std::vector<Facet> facets;
  facets.reserve(static_cast<size_t>(syn.tile_facets) * syn.tile_facets);
  for (int b = 0; b < syn.tile_facets; ++b) {
    const double y = (static_cast<double>(tj * syn.tile_facets + b) + 0.5) * fs;
    for (int a = 0; a < syn.tile_facets; ++a) {
      const double x = (static_cast<double>(ti * syn.tile_facets + a) + 0.5) * fs;
      double r = r_table;
      for (const IceWedge* w : wedges) {
        if (w->TopContains(Eigen::Vector2d(x, y))) r = r_top;
      }
      if (r == 0.0) continue;
      const Eigen::Vector2d g = model.TableGradient(x, y);
      const Eigen::Vector3d up(-g.x(), -g.y(), 1.0);
      facets.push_back({Eigen::Vector3d(x, y, model.TableHeight(x, y)), up.normalized(), r * fs * fs * up.norm()});
    }
  }
  return facets;
}

void MakeWedgeFaces(const Synthesis& syn, int index, std::vector<WedgeFace>* faces) {
  const IceWedge& w = syn.model->ice_wedges()[static_cast<size_t>(index)];
  const double fs = syn.options.facet_size_m;
  const double len = w.length_m();
  const Eigen::Vector2d u = w.along(), across = w.across();
  const int n_along = std::max(1, static_cast<int>(std::ceil(len / fs)));
  const double ds = len / n_along;
  const Eigen::Vector3d edge_along(u.x() * ds, u.y() * ds, (w.top_z_b - w.top_z_a) / n_along);
  for (const int side : {+1, -1}) {
    const Eigen::Vector2d half = side * 0.5 * w.top_width_m * across;
    const Eigen::Vector3d down_slant(-half.x(), -half.y(), -w.height_m);  // top edge → tip
    const int n_slant = std::max(1, static_cast<int>(std::ceil(down_slant.norm() / fs)));
    const Eigen::Vector3d edge_slant = down_slant / n_slant;
    Eigen::Vector3d normal = edge_along.cross(edge_slant);
    const double area = normal.norm();
    normal /= area;
    if (normal.head<2>().dot(half) < 0.0) normal = -normal;  // outward, away from the ice
    WedgeFace face;
    face.wedge = index;
    face.along_count = n_along;
    face.slant_count = n_slant;
    face.along_step = ds;
    face.facets.reserve(static_cast<size_t>(n_along) * n_slant);
    for (int i = 0; i < n_along; ++i) {
      const double s = (i + 0.5) / n_along;
      const Eigen::Vector2d xy = w.a + s * len * u + half;
      const Eigen::Vector3d top(xy.x(), xy.y(), w.TopZ(s));
      for (int j = 0; j < n_slant; ++j) face.facets.push_back({top + (j + 0.5) * edge_slant, normal, area});
    }
    faces->push_back(std::move(face));
  }
}

// Horizontal distance from the centre line within which a wedge can be in
// the aperture of an antenna: the aperture at its tip, plus half its width.
double WedgeReach(const Synthesis& syn, const IceWedge& w, const Eigen::Vector3d& antenna) {
  const double deepest = antenna.z() - (std::min(w.top_z_a, w.top_z_b) - w.height_m);
  return (std::max(deepest, 0.0) + 0.5) * syn.tan_max + 0.5 * w.top_width_m + syn.options.facet_size_m;
}

// Adds an impulse of `amplitude` at two-way time tau to the bins (linear
// split between the neighbouring samples).
void AddImpulse(const Synthesis& syn, double tau, double amplitude, std::vector<double>* bins) {
  const double q = syn.options.time_zero_sample + tau / syn.dt + (syn.half_width + 1);
  if (q < 0.0 || q >= static_cast<double>(bins->size() - 1)) return;
  const auto i = static_cast<size_t>(q);
  const double frac = q - static_cast<double>(i);
  (*bins)[i] += amplitude * (1.0 - frac);
  (*bins)[i + 1] += amplitude * frac;
}

// Adds amplitude × w(t - tau) to the trace.
void AddWavelet(const Synthesis& syn, double tau, double amplitude, std::vector<double>* trace) {
  const double centre = syn.options.time_zero_sample + tau / syn.dt;
  const int lo = std::max(0, static_cast<int>(std::floor(centre)) - syn.half_width);
  const int hi = std::min(syn.points - 1, static_cast<int>(std::ceil(centre)) + syn.half_width);
  for (int n = lo; n <= hi; ++n) {
    (*trace)[static_cast<size_t>(n)] += amplitude * Ricker((n - centre) * syn.dt, syn.options.antenna_frequency_mhz);
  }
}

// Calls fn(index, d, r, c) for every point reflector inside the aperture of
// the antenna: d = point - antenna, r = |d|, c = cos of its angle off boresight.
template <typename Fn>
void ForPointsInAperture(const Synthesis& syn, const Eigen::Vector3d& antenna, const Eigen::Vector3d& boresight, Fn&& fn) {
  const double reach = (std::max(0.0, syn.deepest_point) + 0.5) * syn.tan_max;
  const auto ci0 = static_cast<int64_t>(std::floor((antenna.x() - reach) / kPointCellM));
  const auto ci1 = static_cast<int64_t>(std::floor((antenna.x() + reach) / kPointCellM));
  const auto cj0 = static_cast<int64_t>(std::floor((antenna.y() - reach) / kPointCellM));
  const auto cj1 = static_cast<int64_t>(std::floor((antenna.y() + reach) / kPointCellM));
  for (int64_t cj = cj0; cj <= cj1; ++cj) {
    for (int64_t ci = ci0; ci <= ci1; ++ci) {
      const auto it = syn.point_cells.find(CellKey(ci, cj));
      if (it == syn.point_cells.end()) continue;
      for (const int index : it->second) {
        const Eigen::Vector3d d = syn.model->point_reflectors()[static_cast<size_t>(index)].position - antenna;
        const double r = d.norm();
        if (r <= 1e-9) continue;
        const double c = d.dot(boresight) / r;
        if (c > syn.cos_max) fn(index, d, r, c);
      }
    }
  }
}

// The wedges within reach of an antenna (WedgeReach), and each one's reach
// (-1 if out of reach).
std::vector<const IceWedge*> WedgesInReach(const Synthesis& syn, const Eigen::Vector3d& antenna,
                                           std::vector<double>* reach = nullptr) {
  const std::vector<IceWedge>& wedges = syn.model->ice_wedges();
  std::vector<const IceWedge*> out;
  if (reach != nullptr) reach->assign(wedges.size(), -1.0);
  for (size_t k = 0; k < wedges.size(); ++k) {
    const double wr = WedgeReach(syn, wedges[k], antenna);
    if (DistanceToSegment(antenna.head<2>(), wedges[k].a, wedges[k].b) <= wr) {
      out.push_back(&wedges[k]);
      if (reach != nullptr) (*reach)[k] = wr;
    }
  }
  return out;
}

std::vector<double> SynthesizeTrace(const Synthesis& syn, const Eigen::Vector3d& antenna, const Eigen::Vector3d& boresight,
                                    int64_t trace_number) {
  const SubsurfaceModel& model = *syn.model;
  const GprSimOptions& o = syn.options;
  const double alpha2 = 2.0 * o.attenuation_np_per_m;
  std::vector<double> trace(static_cast<size_t>(syn.points), 0.0);
  // Kirchhoff impulses, by sample (offset by half_width + 1), to be
  // convolved with ẇ (far field) and w (near field).
  std::vector<double> far_bins(static_cast<size_t>(syn.points + 2 * syn.half_width + 2), 0.0);
  std::vector<double> near_bins(far_bins.size(), 0.0);
  RayContext ctx = MakeRayContext(model, antenna);

  // Permafrost table (with the wedge tops): Kirchhoff facets, all in the active layer.
  const double reach = syn.TableReach(antenna);
  const double v1 = model.active_velocity();
  const int64_t ti0 = static_cast<int64_t>(std::floor((antenna.x() - reach) / syn.tile_size));
  const int64_t ti1 = static_cast<int64_t>(std::floor((antenna.x() + reach) / syn.tile_size));
  const int64_t tj0 = static_cast<int64_t>(std::floor((antenna.y() - reach) / syn.tile_size));
  const int64_t tj1 = static_cast<int64_t>(std::floor((antenna.y() + reach) / syn.tile_size));
  for (int64_t tj = tj0; tj <= tj1; ++tj) {
    for (int64_t ti = ti0; ti <= ti1; ++ti) {
      const auto it = syn.tiles.find(CellKey(ti, tj));
      if (it == syn.tiles.end()) continue;
      for (const Facet& f : it->second) {
        const Eigen::Vector3d d = f.p - antenna;
        const double along_boresight = d.dot(boresight);
        const double r2 = d.squaredNorm();
        if (along_boresight <= 0.0 || along_boresight * along_boresight <= syn.cos_max2 * r2) continue;
        const double r = std::sqrt(r2);
        const double c = along_boresight / r;
        const double tau = 2.0 * r / v1;
        if (tau > syn.max_time_ns) continue;
        const double cos_phi = std::abs(f.n.dot(d)) / r;
        const double common =
            f.weight * cos_phi / (2.0 * std::numbers::pi * r2) * std::exp(-alpha2 * r) * syn.Pattern(c) * syn.Taper(c);
        AddImpulse(syn, tau, common / v1, &far_bins);
        AddImpulse(syn, tau, common / r, &near_bins);
      }
    }
  }

  // Wedges within reach: their faces (Kirchhoff) and their ice on ray paths.
  const Eigen::Vector2d a_xy = antenna.head<2>();
  std::vector<double> wedge_reach;
  ctx.wedges = WedgesInReach(syn, antenna, &wedge_reach);
  const double r_face = model.WedgeFaceReflection();
  RayContext own = ctx, outside = ctx;
  outside.wedges.clear();
  for (const WedgeFace& face : syn.faces) {
    const double wr = wedge_reach[static_cast<size_t>(face.wedge)];
    if (wr < 0.0) continue;
    const IceWedge& w = model.ice_wedges()[static_cast<size_t>(face.wedge)];
    own.wedges.assign(1, &w);
    const double s_antenna = (a_xy - w.a).dot(w.along());
    const int i0 = std::max(0, static_cast<int>(std::floor((s_antenna - wr) / face.along_step)));
    const int i1 = std::min(face.along_count - 1, static_cast<int>(std::ceil((s_antenna + wr) / face.along_step)));
    for (int i = i0; i <= i1; ++i) {
      for (int j = 0; j < face.slant_count; ++j) {
        const Facet& f = face.facets[static_cast<size_t>(i) * face.slant_count + j];
        const Eigen::Vector3d d = f.p - antenna;
        const double along_boresight = d.dot(boresight);
        const double r2 = d.squaredNorm();
        if (along_boresight <= 0.0 || along_boresight * along_boresight <= syn.cos_max2 * r2) continue;
        const double r = std::sqrt(r2);
        const double c = along_boresight / r;
        // Seen from outside, the ray reaches the face through permafrost
        // only (a line meets the convex prism in one interval); from inside
        // it crossed the wedge top and the ice.
        const double toward = -f.n.dot(d);  // > 0: the antenna is outside the ice
        double transmission = 1.0;
        const double t_one = OneWayTime(toward > 0.0 ? outside : own, f.p, &transmission);
        if (2.0 * t_one > syn.max_time_ns) continue;
        const double reflection = toward > 0.0 ? r_face : -r_face;
        const double common = reflection * transmission * f.weight * (std::abs(toward) / r) /
                              (2.0 * std::numbers::pi * r2) * std::exp(-alpha2 * r) * syn.Pattern(c) * syn.Taper(c);
        AddImpulse(syn, 2.0 * t_one, common * t_one / r, &far_bins);  // / v_eff
        AddImpulse(syn, 2.0 * t_one, common / r, &near_bins);
      }
    }
  }

  // Kirchhoff sum: far-field impulses ⊛ ẇ + near-field impulses ⊛ w.
  const int hw = syn.half_width;
  for (int n = 0; n < syn.points; ++n) {
    double sum = 0.0;
    for (int m = -hw; m <= hw; ++m) {
      const auto b = static_cast<size_t>(n - m + hw + 1), w = static_cast<size_t>(m + hw);
      sum += far_bins[b] * syn.dricker[w] + near_bins[b] * syn.ricker[w];
    }
    trace[static_cast<size_t>(n)] += sum;
  }

  // Point reflectors.
  ForPointsInAperture(syn, antenna, boresight, [&](int index, const Eigen::Vector3d&, double r, double c) {
    const PointReflector& p = model.point_reflectors()[static_cast<size_t>(index)];
    double transmission = 1.0;
    const double tau = 2.0 * OneWayTime(ctx, p.position, &transmission);
    if (tau > syn.max_time_ns) return;
    const double amplitude = p.reflection_coefficient * p.radius_m / (2.0 * r * r) * transmission *
                             std::exp(-alpha2 * r) * syn.Pattern(c) * syn.Taper(c);
    AddWavelet(syn, tau, amplitude, &trace);
  });

  // Direct wave and noise.
  if (o.direct_wave_amplitude > 0.0) AddWavelet(syn, 0.0, o.direct_wave_amplitude, &trace);
  if (o.noise_rms > 0.0) {
    Rng noise = StreamRng(o.seed, Stream::kNoise, static_cast<uint64_t>(trace_number));
    for (double& v : trace) v += o.noise_rms * noise.Normal();
  }
  return trace;
}

}  // namespace

double OneWayTimeNs(const SubsurfaceModel& subsurface, const Eigen::Vector3d& antenna, const Eigen::Vector3d& point) {
  RayContext ctx = MakeRayContext(subsurface, antenna);
  for (const IceWedge& w : subsurface.ice_wedges()) ctx.wedges.push_back(&w);
  return OneWayTime(ctx, point, nullptr);
}

GprConfig MakeGprConfig(const GprSimOptions& options, const std::string& line_name) {
  GprConfig c;
  c.line = line_name;
  c.antenna_frequency_mhz = options.antenna_frequency_mhz;
  c.sample_interval_ns = options.sample_interval_ns;
  c.samples_per_trace = options.points_per_trace();
  c.rover_from_antenna = options.rover_from_antenna;
  return c;
}

GprSimResult SimulateGpr(const Surface& surface, const SubsurfaceModel& subsurface, const Trajectory& site_from_rover,
                         const GprSimOptions& options) {
  options.Check();
  return SimulateGpr(surface, subsurface,
                     TriggerGprTraces(site_from_rover, options.rover_from_antenna, options.trace_spacing_m), options);
}

GprSimResult SimulateGpr(const Surface& surface, const SubsurfaceModel& subsurface,
                         const std::vector<GprTrigger>& triggers, const GprSimOptions& options) {
  options.Check();
  const double v_min = std::min({subsurface.active_velocity(), subsurface.permafrost_velocity(), subsurface.ice_velocity()});
  const double f_ghz = options.antenna_frequency_mhz * 1e-3;
  const double max_facet = v_min / (4.0 * f_ghz * std::sin(options.max_incidence_deg * kDegToRad));
  if (options.facet_size_m > max_facet) {
    throw Error("GprSimOptions", "facet_size_m",
                fmt::format("at most v_min / (4 f sin(max_incidence)) = {:.4f} m to avoid aliasing, got {}", max_facet,
                            options.facet_size_m));
  }
  if (triggers.empty()) throw Error("GprSimOptions", "trace_spacing_m", "a path that fires at least one trace");

  Synthesis syn;
  syn.model = &subsurface;
  syn.options = options;
  syn.points = options.points_per_trace();
  syn.dt = options.sample_interval_ns;
  syn.half_width = static_cast<int>(std::ceil(kWaveletHalfWidthPeriods / f_ghz / syn.dt));
  for (int m = -syn.half_width; m <= syn.half_width; ++m) {
    syn.ricker.push_back(Ricker(m * syn.dt, options.antenna_frequency_mhz));
    syn.dricker.push_back(RickerDerivative(m * syn.dt, options.antenna_frequency_mhz));
  }
  const double theta_max = options.max_incidence_deg * kDegToRad;
  syn.cos_max = std::cos(theta_max);
  syn.cos_max2 = syn.cos_max * syn.cos_max;
  syn.cos_taper = std::cos(kTaperStart * theta_max);
  syn.tan_max = std::tan(theta_max);
  syn.max_time_ns = (syn.points - options.time_zero_sample + syn.half_width) * syn.dt;
  syn.tile_facets = std::max(1, static_cast<int>(std::lround(kTileSizeM / options.facet_size_m)));
  syn.tile_size = syn.tile_facets * options.facet_size_m;
  const int threads = ResolveThreadCount(options.num_threads);

  // The antenna on the ground below each trigger.
  const size_t n = triggers.size();
  std::vector<Eigen::Vector3d> antennas(n);
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d& p = triggers[k].antenna_in_site;
    antennas[k] = Eigen::Vector3d(p.x(), p.y(), surface.SmoothHeight(p.x(), p.y()));
  }

  // Table tiles within reach of some trace, built in parallel.
  std::vector<int64_t> tile_keys;
  {
    std::unordered_map<int64_t, bool> seen;
    for (const Eigen::Vector3d& a : antennas) {
      const double reach = syn.TableReach(a);
      const auto i0 = static_cast<int64_t>(std::floor((a.x() - reach) / syn.tile_size));
      const auto i1 = static_cast<int64_t>(std::floor((a.x() + reach) / syn.tile_size));
      const auto j0 = static_cast<int64_t>(std::floor((a.y() - reach) / syn.tile_size));
      const auto j1 = static_cast<int64_t>(std::floor((a.y() + reach) / syn.tile_size));
      for (int64_t j = j0; j <= j1; ++j) {
        for (int64_t i = i0; i <= i1; ++i) {
          if (seen.emplace(CellKey(i, j), true).second) tile_keys.push_back(CellKey(i, j));
        }
      }
    }
  }
  std::vector<std::vector<Facet>> tile_facets(tile_keys.size());
  ParallelFor(0, static_cast<int64_t>(tile_keys.size()), threads, [&](int64_t k) {
    const int64_t key = tile_keys[static_cast<size_t>(k)];
    const int64_t ti = key >> 32;
    const auto tj = static_cast<int64_t>(static_cast<int32_t>(key & 0xFFFFFFFFll));
    const Bounds2d tile{ti * syn.tile_size, (ti + 1) * syn.tile_size, tj * syn.tile_size, (tj + 1) * syn.tile_size};
    std::vector<const IceWedge*> wedges;
    for (const IceWedge& w : subsurface.ice_wedges()) {
      const double h = 0.5 * w.top_width_m;
      if (SegmentMeetsBox(w.a, w.b, {tile.x_min - h, tile.x_max + h, tile.y_min - h, tile.y_max + h})) {
        wedges.push_back(&w);
      }
    }
    tile_facets[static_cast<size_t>(k)] = MakeTableTile(syn, ti, tj, wedges);
  });
  for (size_t k = 0; k < tile_keys.size(); ++k) syn.tiles.emplace(tile_keys[k], std::move(tile_facets[k]));

  // Faces only of the wedges some trace can see (a long traverse's region
  // holds many more).
  for (size_t k = 0; k < subsurface.ice_wedges().size(); ++k) {
    const IceWedge& w = subsurface.ice_wedges()[k];
    const bool seen = std::any_of(antennas.begin(), antennas.end(), [&](const Eigen::Vector3d& a) {
      return DistanceToSegment(a.head<2>(), w.a, w.b) <= WedgeReach(syn, w, a);
    });
    if (seen) MakeWedgeFaces(syn, static_cast<int>(k), &syn.faces);
  }

  // Point reflectors bucketed; the aperture's reach is set by the largest
  // height of any antenna above any point.
  double highest_antenna = -std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& a : antennas) highest_antenna = std::max(highest_antenna, a.z());
  for (size_t k = 0; k < subsurface.point_reflectors().size(); ++k) {
    const Eigen::Vector3d& p = subsurface.point_reflectors()[k].position;
    syn.point_cells[CellKey(static_cast<int64_t>(std::floor(p.x() / kPointCellM)),
                            static_cast<int64_t>(std::floor(p.y() / kPointCellM)))]
        .push_back(static_cast<int>(k));
    syn.deepest_point = std::max(syn.deepest_point, highest_antenna - p.z());
  }

  // The traces.
  std::vector<std::vector<double>> traces(n);
  ParallelFor(0, static_cast<int64_t>(n), threads, [&](int64_t k) {
    const GprTrigger& g = triggers[static_cast<size_t>(k)];
    traces[static_cast<size_t>(k)] = SynthesizeTrace(syn, antennas[static_cast<size_t>(k)], g.boresight_in_site.normalized(), g.trace);
  });

  GprSimResult result;
  result.triggers = triggers;
  GprLine& line = result.line;
  line.text_lines = {"Data Collected with Traverse GPR simulator"};
  line.date = options.date;
  line.points_per_trace = syn.points;
  line.time_zero_point = options.time_zero_sample + 1.0;
  line.time_window_ns = syn.points * syn.dt;
  line.start_position_m = triggers.front().distance_m;
  line.final_position_m = triggers.back().distance_m;
  line.step_m = options.trace_spacing_m;
  line.position_unit = GprPositionUnit::kMetres;
  line.frequency_mhz = options.antenna_frequency_mhz;
  line.antenna_separation_m = 0.0;  // zero-offset model
  line.stacks = 1;
  line.survey_mode = "Reflection";
  line.extra_fields = {{"Simulator seed", fmt::format("{}", options.seed)}};
  line.sample_format = options.sample_format;
  line.traces.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const GprTrigger& g = triggers[k];
    GprTrace& t = line.traces[k];
    t.header.trace_number = g.trace;
    t.header.position_m = AsFloat32(g.distance_m);
    t.header.topography_m = AsFloat32(antennas[k].z());
    t.header.time_window_ns = AsFloat32(line.time_window_ns);
    t.header.stacks = 1.0;
    t.header.gps = antennas[k];  // site frame, metres (the format's GPS words are float64)
    double seconds = std::fmod(g.t, 86400.0);
    if (seconds < 0.0) seconds += 86400.0;
    t.header.time_of_day_s = AsFloat32(seconds);
    t.samples.resize(static_cast<size_t>(syn.points));
    for (int s = 0; s < syn.points; ++s) {
      const double v = traces[k][static_cast<size_t>(s)] * options.counts_per_unit;
      t.samples[static_cast<size_t>(s)] = options.sample_format == Dt1SampleFormat::kInt16
                                              ? static_cast<float>(std::clamp(std::round(v), -32768.0, 32767.0))
                                              : static_cast<float>(v);
    }
    result.stamps.push_back({g.trace, g.t});
  }

  // Ground truth.
  nlohmann::json truth = subsurface.ToJson();
  truth["format"] = "traverse-gpr-truth";
  truth["version"] = 1;
  truth["frame"] = "site: x east, y north, z up [m]; times two-way [ns] after time zero";
  truth["gpr"] = {{"antenna_frequency_mhz", options.antenna_frequency_mhz},
                  {"sample_interval_ns", syn.dt},
                  {"points_per_trace", syn.points},
                  {"time_zero_sample", options.time_zero_sample},
                  {"trace_spacing_m", options.trace_spacing_m},
                  {"attenuation_np_per_m", options.attenuation_np_per_m},
                  {"directivity_exponent", options.directivity_exponent},
                  {"max_incidence_deg", options.max_incidence_deg},
                  {"facet_size_m", options.facet_size_m},
                  {"direct_wave_amplitude", options.direct_wave_amplitude},
                  {"noise_rms", options.noise_rms},
                  {"counts_per_unit", options.counts_per_unit},
                  {"seed", options.seed}};
  const double v1 = subsurface.active_velocity();
  nlohmann::json table = nlohmann::json::array();
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d& a = antennas[k];
    const double table_z = subsurface.TableHeight(a.x(), a.y());
    const Eigen::Vector2d g = subsurface.TableGradient(a.x(), a.y());
    const double normal_distance = (a.z() - table_z) / std::sqrt(1.0 + g.squaredNorm());
    table.push_back({{"trace", triggers[k].trace},
                     {"distance_m", triggers[k].distance_m},
                     {"antenna", Json3(a)},
                     {"table_z", table_z},
                     {"depth_m", a.z() - table_z},
                     {"vertical_time_ns", 2.0 * (a.z() - table_z) / v1},
                     {"time_ns", 2.0 * normal_distance / v1}});
  }
  truth["traces"] = table;

  // Where the line crosses each wedge, and the times of its top and tip there.
  for (size_t w_index = 0; w_index < subsurface.ice_wedges().size(); ++w_index) {
    const IceWedge& w = subsurface.ice_wedges()[w_index];
    nlohmann::json crossings = nlohmann::json::array();
    for (size_t k = 0; k + 1 < n; ++k) {
      const Eigen::Vector2d p = antennas[k].head<2>(), q = antennas[k + 1].head<2>();
      const Eigen::Vector2d r = q - p, s = w.b - w.a;
      const double denom = r.x() * s.y() - r.y() * s.x();
      if (denom == 0.0) continue;
      const Eigen::Vector2d ap = w.a - p;
      const double t_path = (ap.x() * s.y() - ap.y() * s.x()) / denom;
      const double t_wedge = (ap.x() * r.y() - ap.y() * r.x()) / denom;
      if (t_path < 0.0 || t_path >= 1.0 || t_wedge < 0.0 || t_wedge > 1.0) continue;
      const size_t nearest = t_path < 0.5 ? k : k + 1;
      const Eigen::Vector3d& a = antennas[nearest];
      const double s_w = std::clamp((a.head<2>() - w.a).dot(w.along()) / w.length_m(), 0.0, 1.0);
      const Eigen::Vector2d on_line = w.a + s_w * (w.b - w.a);
      const Eigen::Vector3d tip(on_line.x(), on_line.y(), w.TopZ(s_w) - w.height_m);
      // The top edges (the wedge's shoulders) diffract from their points
      // nearest the antenna.
      nlohmann::json edge_times = nlohmann::json::array();
      for (const int side : {+1, -1}) {
        const auto [e0, e1] = w.TopEdge(side);
        const Eigen::Vector3d e = e1 - e0;
        const Eigen::Vector3d nearest_on_edge = e0 + std::clamp((a - e0).dot(e) / e.squaredNorm(), 0.0, 1.0) * e;
        edge_times.push_back(2.0 * OneWayTimeNs(subsurface, a, nearest_on_edge));
      }
      crossings.push_back({{"trace", triggers[nearest].trace},
                           {"distance_m", triggers[k].distance_m + t_path * (triggers[k + 1].distance_m - triggers[k].distance_m)},
                           {"point", Json2(p + t_path * r)},
                           {"top_time_ns", 2.0 * (a.z() - w.TopZ(s_w)) / v1},
                           {"edge_times_ns", edge_times},
                           {"tip", Json3(tip)},
                           {"tip_time_ns", 2.0 * OneWayTimeNs(subsurface, a, tip)}});
    }
    truth["ice_wedges"][w_index]["crossings"] = crossings;
  }

  // Each point reflector's apex: the trace where it arrives first, among
  // those that have it in their aperture.
  const size_t num_points = subsurface.point_reflectors().size();
  std::vector<double> apex_time(num_points, std::numeric_limits<double>::infinity());
  std::vector<size_t> apex_trace(num_points, 0);
  for (size_t k = 0; k < n; ++k) {
    RayContext ctx = MakeRayContext(subsurface, antennas[k]);
    ctx.wedges = WedgesInReach(syn, antennas[k]);
    ForPointsInAperture(syn, antennas[k], triggers[k].boresight_in_site.normalized(),
                        [&](int index, const Eigen::Vector3d&, double, double) {
                          const auto i = static_cast<size_t>(index);
                          const double tau = 2.0 * OneWayTime(ctx, subsurface.point_reflectors()[i].position, nullptr);
                          if (tau < apex_time[i]) {
                            apex_time[i] = tau;
                            apex_trace[i] = k;
                          }
                        });
  }
  for (size_t i = 0; i < num_points; ++i) {
    const PointReflector& p = subsurface.point_reflectors()[i];
    nlohmann::json& entry = truth["point_reflectors"][i];
    entry["depth_m"] = surface.SmoothHeight(p.position.x(), p.position.y()) - p.position.z();
    if (std::isfinite(apex_time[i])) {
      const size_t k = apex_trace[i];
      entry["apex"] = {{"trace", triggers[k].trace},
                       {"distance_m", triggers[k].distance_m},
                       {"offset_m", (p.position - antennas[k]).head<2>().norm()},
                       {"time_ns", apex_time[i]}};
    } else {
      entry["apex"] = nullptr;
    }
  }
  result.truth = std::move(truth);
  return result;
}

}  // namespace traverse::sim
