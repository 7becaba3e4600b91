#include "traverse/sim/orbital.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "traverse/io/json_file.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"
#include "traverse/util/random.h"
#include "traverse/util/thread_pool.h"

namespace traverse::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr uint8_t kOriNoData = 0;
// Shadow rays start this far above the surface along its normal [m], so that
// they do not hit the surface they leave; far below the ORI's sample spacing.
constexpr double kShadowRayOffsetM = 0.005;
// Added to the highest sampled height when bounding shadow rays [m]: covers
// peaks between the samples of the height scan.
constexpr double kShadowTopPadM = 0.25;

// ---------------------------------------------------------------------------
// Deterministic noise: counter-based (util/random.h), every pixel and sample
// gets its own deviates from a hash of (seed, stream, index), so the products
// do not depend on the thread count or the order of evaluation.

uint64_t CounterHash(uint64_t seed, uint64_t stream, uint64_t index) {
  return SplitMix64(seed ^ SplitMix64(stream ^ SplitMix64(index)));
}

double StandardNormal(uint64_t seed, uint64_t stream, uint64_t index) {
  return NormalFromHash(CounterHash(seed, stream, index));
}

// Unit vector toward the sun from its elevation and compass azimuth (clockwise
// from north), in the site frame (x east, y north, z up).
Eigen::Vector3d SunFromElevationAzimuth(double elevation_deg, double azimuth_deg) {
  const double el = elevation_deg * kDegToRad, az = azimuth_deg * kDegToRad;
  return {std::cos(el) * std::sin(az), std::cos(el) * std::cos(az), std::sin(el)};
}

Bounds2d ExtentOf(const Bounds2d& surface_bounds, const OrbitalOptions& options) {
  return options.extent ? *options.extent : surface_bounds;
}

// Bounding box of the image of `box` under f, sampled along its edges (f is
// smooth and nearly rigid, so the extremes lie on the edges, at most a
// micrometre from the samples for boxes of a few hundred metres).
template <typename F>
Bounds2d ImageBounds(const Bounds2d& box, F&& f) {
  constexpr int kSteps = 64;
  Bounds2d out{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
               std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  auto add = [&](double x, double y) {
    const std::optional<Eigen::Vector2d> p = f(Eigen::Vector2d(x, y));
    if (!p) return;
    out.x_min = std::min(out.x_min, p->x());
    out.x_max = std::max(out.x_max, p->x());
    out.y_min = std::min(out.y_min, p->y());
    out.y_max = std::max(out.y_max, p->y());
  };
  for (int k = 0; k <= kSteps; ++k) {
    const double a = static_cast<double>(k) / kSteps;
    const double x = box.x_min + a * (box.x_max - box.x_min), y = box.y_min + a * (box.y_max - box.y_min);
    add(x, box.y_min);
    add(x, box.y_max);
    add(box.x_min, y);
    add(box.x_max, y);
  }
  return out;
}

// North-up grid of square `pixel` metres over the map box, snapped outward to
// whole multiples of the pixel size so products of different resolutions
// share pixel corners.
OrbitalGrid SnappedGrid(const Bounds2d& map_box, double pixel) {
  const double x0 = std::floor(map_box.x_min / pixel) * pixel, x1 = std::ceil(map_box.x_max / pixel) * pixel;
  const double y0 = std::floor(map_box.y_min / pixel) * pixel, y1 = std::ceil(map_box.y_max / pixel) * pixel;
  OrbitalGrid g;
  g.pixel_size_m = pixel;
  g.width = static_cast<int>(std::lround((x1 - x0) / pixel));
  g.height = static_cast<int>(std::lround((y1 - y0) / pixel));
  g.geotransform = {x0, pixel, 0.0, y1, 0.0, -pixel};
  return g;
}

double Uniform01(uint64_t seed, uint64_t stream, uint64_t index) {
  return UniformFromBits(CounterHash(seed, stream, index));
}

// Visits the n × n stratified samples of pixel (i, j) of `grid`, as
// misregistered site positions, until f returns false. Regular: each at the
// centre of its sub-cell. Jittered: each at a uniformly random position in
// its sub-cell (deterministic in the seed and pixel), which turns the aliasing
// of texture finer than the samples into noise instead of moiré (Cook, "Stochastic
// sampling in computer graphics", ACM TOG 5(1), 1986).
struct PixelSampler {
  const OrbitalTruth& truth;
  const OrbitalGrid& grid;
  int n;
  bool jitter = false;
  uint64_t seed = 0;
  template <typename F>
  void ForEachSample(int i, int j, F&& f) const {
    const uint64_t pixel = (static_cast<uint64_t>(j) * grid.width + i) * (n * n);
    for (int l = 0; l < n; ++l) {
      for (int k = 0; k < n; ++k) {
        double du = 0.5, dv = 0.5;
        if (jitter) {
          const uint64_t sample = pixel + l * n + k;
          du = Uniform01(seed, /*stream=*/3, sample);
          dv = Uniform01(seed, /*stream=*/4, sample);
        }
        const Eigen::Vector2d map = PixelToMap(grid.geotransform, i + (k + du) / n, j + (l + dv) / n);
        if (!f(truth.SiteFromMap(map))) return;
      }
    }
  }
};

// Horizontal distance from (x, y) along the unit direction d to the edge of
// the box (infinite for d = 0).
double DistanceToExit(const Bounds2d& b, double x, double y, const Eigen::Vector2d& d) {
  double t = std::numeric_limits<double>::infinity();
  if (d.x() > 1e-12) t = std::min(t, (b.x_max - x) / d.x());
  if (d.x() < -1e-12) t = std::min(t, (b.x_min - x) / d.x());
  if (d.y() > 1e-12) t = std::min(t, (b.y_max - y) / d.y());
  if (d.y() < -1e-12) t = std::min(t, (b.y_min - y) / d.y());
  return std::max(t, 0.0);
}

// Highest surface point within the true ground the grid shows, sampled at
// the grid's pixel spacing: bounds the length of shadow rays.
double HighestHeight(const Surface& surface, const OrbitalTruth& truth, const OrbitalGrid& grid, int threads) {
  const Bounds2d bounds = surface.bounds();
  const Bounds2d map_box{grid.geotransform[0], grid.geotransform[0] + grid.width * grid.pixel_size_m,
                         grid.geotransform[3] - grid.height * grid.pixel_size_m, grid.geotransform[3]};
  const Bounds2d claimed{map_box.x_min - truth.site_origin_in_map.x(), map_box.x_max - truth.site_origin_in_map.x(),
                         map_box.y_min - truth.site_origin_in_map.y(), map_box.y_max - truth.site_origin_in_map.y()};
  Bounds2d shown = ImageBounds(claimed, [&](const Eigen::Vector2d& p) {
    return truth.misregistration.TrueFromMisregistered(p);
  });
  shown.x_min = std::max(shown.x_min, bounds.x_min);
  shown.x_max = std::min(shown.x_max, bounds.x_max);
  shown.y_min = std::max(shown.y_min, bounds.y_min);
  shown.y_max = std::min(shown.y_max, bounds.y_max);
  if (shown.x_min > shown.x_max || shown.y_min > shown.y_max) return -std::numeric_limits<double>::infinity();
  const double step = grid.pixel_size_m;
  const int nx = static_cast<int>(std::ceil((shown.x_max - shown.x_min) / step)) + 1;
  const int ny = static_cast<int>(std::ceil((shown.y_max - shown.y_min) / step)) + 1;
  std::vector<double> row_max(ny, -std::numeric_limits<double>::infinity());
  ParallelFor(0, ny, threads, [&](int64_t r) {
    const double y = std::min(shown.y_min + r * step, shown.y_max);
    double m = -std::numeric_limits<double>::infinity();
    for (int c = 0; c < nx; ++c) {
      const double z = surface.Height(std::min(shown.x_min + c * step, shown.x_max), y);
      if (std::isfinite(z)) m = std::max(m, z);
    }
    row_max[r] = m;
  });
  return *std::max_element(row_max.begin(), row_max.end());
}

GeoRaster EmptyProduct(const OrbitalTruth& truth, const OrbitalGrid& grid, int type) {
  GeoRaster r;
  r.data.create(grid.height, grid.width, type);
  r.geotransform = grid.geotransform;
  r.crs_wkt = truth.crs_wkt;
  r.metadata["TIFFTAG_SOFTWARE"] = "Traverse simulator (traverse::sim::orbital)";
  r.metadata["TRAVERSE_PIXEL_SIZE_M"] = fmt::format("{}", grid.pixel_size_m);
  return r;
}

void CheckRange(bool ok, const char* field, const std::string& expectation, double value) {
  if (!ok) throw OptionError("OrbitalOptions", field, fmt::format("{}, got {}", expectation, value));
}

}  // namespace

// ---------------------------------------------------------------------------
// Options

void OrbitalOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "OrbitalOptions");
  b.Add("orbital-site-lat", &site_latitude_deg, "site_latitude_deg",
        "planetocentric latitude of the site origin [deg]");
  b.Add("orbital-site-lon", &site_longitude_deg, "site_longitude_deg", "east longitude of the site origin [deg]");
  b.Add("orbital-site-elevation", &site_elevation_m, "site_elevation_m", "DTM value of the site's z = 0 [m]");
  b.Add("orbital-ori-pixel", &ori_pixel_size_m, "ori_pixel_size_m", "orthoimage pixel size [m]");
  b.Add("orbital-dtm-pixel", &dtm_pixel_size_m, "dtm_pixel_size_m", "DTM pixel size [m]");
  b.Add("orbital-ori-supersampling", &ori_supersampling, "ori_supersampling", "orthoimage samples per pixel side");
  b.Add("orbital-dtm-supersampling", &dtm_supersampling, "dtm_supersampling", "DTM samples per pixel side");
  b.Add("orbital-margin", &margin_m, "margin_m", "margin around the misregistered scene [m]");
  b.Add("orbital-sun-elevation", &sun_elevation_deg, "sun_elevation_deg", "orbital sun elevation [deg]");
  b.Add("orbital-sun-azimuth", &sun_azimuth_deg, "sun_azimuth_deg", "orbital sun azimuth, clockwise from north [deg]");
  b.Add("orbital-ambient", &ambient, "ambient", "diffuse share of the illumination [0, 1)");
  b.Add("orbital-cast-shadows", &cast_shadows, "cast_shadows", "render cast shadows (true/false)");
  b.Add("orbital-ori-gain", &ori_gain_dn, "ori_gain_dn", "orthoimage DN per unit I/F");
  b.Add("orbital-ori-noise", &ori_noise_dn, "ori_noise_dn", "orthoimage noise sigma [DN]");
  b.Add("orbital-dtm-noise", &dtm_noise_m, "dtm_noise_m", "DTM noise sigma [m]");
  b.Add("orbital-shift-east", &misregistration_shift_east_m, "misregistration_shift_east_m",
        "misregistration shift east [m]");
  b.Add("orbital-shift-north", &misregistration_shift_north_m, "misregistration_shift_north_m",
        "misregistration shift north [m]");
  b.Add("orbital-rotation", &misregistration_rotation_deg, "misregistration_rotation_deg",
        "misregistration rotation, counter-clockwise [deg]");
  b.Add("orbital-quadratic-east", &misregistration_quadratic_east_per_m, "misregistration_quadratic_east_per_m",
        "misregistration east terms of ux^2, ux*uy, uy^2 [1/m], comma-separated")
      ->delimiter(',');
  b.Add("orbital-quadratic-north", &misregistration_quadratic_north_per_m, "misregistration_quadratic_north_per_m",
        "misregistration north terms of ux^2, ux*uy, uy^2 [1/m], comma-separated")
      ->delimiter(',');
  b.Add("orbital-seed", &random_seed, "random_seed", "seed of the orbital products' noise");
}

void OrbitalOptions::Check() const {
  auto finite = [](double v) { return std::isfinite(v); };
  CheckRange(finite(site_latitude_deg) && std::abs(site_latitude_deg) < 89.0, "site_latitude_deg",
             "a latitude in (-89, 89) degrees", site_latitude_deg);
  CheckRange(finite(site_longitude_deg) && site_longitude_deg >= -180.0 && site_longitude_deg <= 360.0,
             "site_longitude_deg", "an east longitude in [-180, 360] degrees", site_longitude_deg);
  CheckRange(finite(site_elevation_m) && std::abs(site_elevation_m) < 30000.0, "site_elevation_m",
             "an elevation within +-30 km", site_elevation_m);
  CheckRange(finite(ori_pixel_size_m) && ori_pixel_size_m > 0.0, "ori_pixel_size_m", "a pixel size > 0 m",
             ori_pixel_size_m);
  CheckRange(finite(dtm_pixel_size_m) && dtm_pixel_size_m > 0.0, "dtm_pixel_size_m", "a pixel size > 0 m",
             dtm_pixel_size_m);
  CheckRange(ori_supersampling >= 1 && ori_supersampling <= 16, "ori_supersampling", "1 to 16", ori_supersampling);
  CheckRange(dtm_supersampling >= 1 && dtm_supersampling <= 16, "dtm_supersampling", "1 to 16", dtm_supersampling);
  CheckRange(finite(margin_m) && margin_m >= 0.0, "margin_m", "a margin >= 0 m", margin_m);
  if (extent && !(extent->x_min < extent->x_max && extent->y_min < extent->y_max)) {
    throw OptionError("OrbitalOptions", "extent", "a non-empty box (x_min < x_max, y_min < y_max)");
  }
  CheckRange(finite(sun_elevation_deg) && sun_elevation_deg >= 1.0 && sun_elevation_deg <= 90.0, "sun_elevation_deg",
             "an elevation in [1, 90] degrees", sun_elevation_deg);
  CheckRange(finite(sun_azimuth_deg) && sun_azimuth_deg >= 0.0 && sun_azimuth_deg <= 360.0, "sun_azimuth_deg",
             "an azimuth in [0, 360] degrees", sun_azimuth_deg);
  CheckRange(finite(ambient) && ambient >= 0.0 && ambient < 1.0, "ambient", "a share in [0, 1)", ambient);
  CheckRange(finite(ori_gain_dn) && ori_gain_dn > 0.0, "ori_gain_dn", "a gain > 0 DN", ori_gain_dn);
  CheckRange(finite(ori_noise_dn) && ori_noise_dn >= 0.0, "ori_noise_dn", "a sigma >= 0 DN", ori_noise_dn);
  CheckRange(finite(dtm_noise_m) && dtm_noise_m >= 0.0, "dtm_noise_m", "a sigma >= 0 m", dtm_noise_m);
  CheckRange(finite(misregistration_shift_east_m), "misregistration_shift_east_m", "a finite shift in metres",
             misregistration_shift_east_m);
  CheckRange(finite(misregistration_shift_north_m), "misregistration_shift_north_m", "a finite shift in metres",
             misregistration_shift_north_m);
  CheckRange(finite(misregistration_rotation_deg) && std::abs(misregistration_rotation_deg) <= 45.0,
             "misregistration_rotation_deg", "a rotation in [-45, 45] degrees", misregistration_rotation_deg);
  for (int k = 0; k < 3; ++k) {
    CheckRange(finite(misregistration_quadratic_east_per_m[k]), "misregistration_quadratic_east_per_m",
               "finite terms in 1/m", misregistration_quadratic_east_per_m[k]);
    CheckRange(finite(misregistration_quadratic_north_per_m[k]), "misregistration_quadratic_north_per_m",
               "finite terms in 1/m", misregistration_quadratic_north_per_m[k]);
  }
}

// ---------------------------------------------------------------------------
// Misregistration

namespace {

// Quadratic part q(u) and the Jacobian of T at u = p - c.
Eigen::Vector2d Quadratic(const Misregistration& m, const Eigen::Vector2d& u) {
  const Eigen::Vector3d mono(u.x() * u.x(), u.x() * u.y(), u.y() * u.y());
  const Eigen::Vector3d a(m.quadratic_east_per_m.data()), b(m.quadratic_north_per_m.data());
  return {a.dot(mono), b.dot(mono)};
}

Eigen::Matrix2d Rotation(double deg) { return Eigen::Rotation2Dd(deg * kDegToRad).toRotationMatrix(); }

Eigen::Matrix2d Jacobian(const Misregistration& m, const Eigen::Vector2d& u) {
  const auto& a = m.quadratic_east_per_m;
  const auto& b = m.quadratic_north_per_m;
  Eigen::Matrix2d dq;
  dq << 2 * a[0] * u.x() + a[1] * u.y(), a[1] * u.x() + 2 * a[2] * u.y(),  //
      2 * b[0] * u.x() + b[1] * u.y(), b[1] * u.x() + 2 * b[2] * u.y();
  return Rotation(m.rotation_deg) + dq;
}

bool HasQuadratic(const Misregistration& m) {
  for (int k = 0; k < 3; ++k) {
    if (m.quadratic_east_per_m[k] != 0.0 || m.quadratic_north_per_m[k] != 0.0) return true;
  }
  return false;
}

}  // namespace

Eigen::Vector2d Misregistration::MisregisteredFromTrue(const Eigen::Vector2d& p_true) const {
  const Eigen::Vector2d u = p_true - center_m;
  return center_m + Rotation(rotation_deg) * u + shift_m + Quadratic(*this, u);
}

std::optional<Eigen::Vector2d> Misregistration::TrueFromMisregistered(const Eigen::Vector2d& p_mis) const {
  // Rigid part in closed form: u = R^T (p' - c - s); it is the answer
  // without quadratic terms and Newton's starting point with them.
  const Eigen::Matrix2d r = Rotation(rotation_deg);
  Eigen::Vector2d u = r.transpose() * (p_mis - center_m - shift_m);
  if (!HasQuadratic(*this)) return center_m + u;
  const Eigen::Vector2d target = p_mis - center_m - shift_m;
  for (int iter = 0; iter < 30; ++iter) {
    const Eigen::Vector2d residual = r * u + Quadratic(*this, u) - target;
    if (residual.norm() < 1e-9) return center_m + u;
    const Eigen::Matrix2d j = Jacobian(*this, u);
    const double det = j.determinant();
    if (!(std::abs(det) > 1e-6)) return std::nullopt;
    u -= j.inverse() * residual;
    if (!u.allFinite()) return std::nullopt;
  }
  return std::nullopt;
}

bool Misregistration::IsIdentity() const {
  return shift_m.isZero() && rotation_deg == 0.0 && !HasQuadratic(*this);
}

// ---------------------------------------------------------------------------
// Truth

Eigen::Vector2d OrbitalTruth::PixelOfTrueSite(OrbitalProduct product, const Eigen::Vector2d& p_true) const {
  const Eigen::Vector2d map = MapFromSite(misregistration.MisregisteredFromTrue(p_true));
  return MapToPixel(grid(product).geotransform, map.x(), map.y());
}

std::optional<Eigen::Vector2d> OrbitalTruth::TrueSiteOfPixel(OrbitalProduct product, double col, double row) const {
  return misregistration.TrueFromMisregistered(SiteFromMap(PixelToMap(grid(product).geotransform, col, row)));
}

LatLon OrbitalTruth::LatLonFromSite(const Eigen::Vector2d& p_site) const {
  const Eigen::Vector2d map = MapFromSite(p_site);
  return MapProjection(crs_wkt).LatLonFromMap(map.x(), map.y());
}

Eigen::Vector2d OrbitalTruth::SiteFromLatLon(const LatLon& lat_lon) const {
  return SiteFromMap(MapProjection(crs_wkt).MapFromLatLon(lat_lon.lat_deg, lat_lon.lon_deg));
}

OrbitalTruth MakeOrbitalTruth(const Bounds2d& surface_bounds, const OrbitalOptions& options) {
  options.Check();
  const Bounds2d extent = ExtentOf(surface_bounds, options);
  TRV_CHECK(extent.x_min < extent.x_max && extent.y_min < extent.y_max) << "empty scene bounds";

  OrbitalTruth t;
  t.site_latitude_deg = options.site_latitude_deg;
  t.site_longitude_deg = options.site_longitude_deg;
  t.site_elevation_m = options.site_elevation_m;
  t.crs_wkt = MarsEquirectangularWkt(options.site_latitude_deg, options.site_longitude_deg);
  t.site_origin_in_map = MapProjection(t.crs_wkt).MapFromLatLon(options.site_latitude_deg, options.site_longitude_deg);
  t.sun_elevation_deg = options.sun_elevation_deg;
  t.sun_azimuth_deg = options.sun_azimuth_deg;

  Misregistration& m = t.misregistration;
  m.center_m = {0.5 * (extent.x_min + extent.x_max), 0.5 * (extent.y_min + extent.y_max)};
  m.shift_m = {options.misregistration_shift_east_m, options.misregistration_shift_north_m};
  m.rotation_deg = options.misregistration_rotation_deg;
  m.quadratic_east_per_m = options.misregistration_quadratic_east_per_m;
  m.quadratic_north_per_m = options.misregistration_quadratic_north_per_m;

  // The products show the misregistered image of the extent, plus the margin.
  const Bounds2d shown = ImageBounds(extent, [&](const Eigen::Vector2d& p) {
    return std::optional<Eigen::Vector2d>(m.MisregisteredFromTrue(p));
  });
  const Bounds2d map_box{shown.x_min - options.margin_m + t.site_origin_in_map.x(),
                         shown.x_max + options.margin_m + t.site_origin_in_map.x(),
                         shown.y_min - options.margin_m + t.site_origin_in_map.y(),
                         shown.y_max + options.margin_m + t.site_origin_in_map.y()};
  t.ori = SnappedGrid(map_box, options.ori_pixel_size_m);
  t.dtm = SnappedGrid(map_box, options.dtm_pixel_size_m);

  // T must be a diffeomorphism over what the products show: a positive
  // Jacobian well away from zero, and T⁻¹ found, at the grid's corners.
  for (const OrbitalGrid* g : {&t.ori, &t.dtm}) {
    for (double col : {0.0, 0.5 * g->width, 1.0 * g->width}) {
      for (double row : {0.0, 0.5 * g->height, 1.0 * g->height}) {
        const std::optional<Eigen::Vector2d> p = t.TrueSiteOfPixel(
            g == &t.ori ? OrbitalProduct::kOri : OrbitalProduct::kDtm, col, row);
        if (!p || Jacobian(m, *p - m.center_m).determinant() < 0.5) {
          throw OptionError("OrbitalOptions",
                            {"misregistration_quadratic_east_per_m", "misregistration_quadratic_north_per_m"},
                            "quadratic misregistration terms small enough for the transform to be invertible over the "
                            "products (Jacobian determinant > 0.5)");
        }
      }
    }
  }
  if (int64_t{t.ori.width} * t.ori.height > (int64_t{1} << 28)) {
    throw OptionError("OrbitalOptions", "ori_pixel_size_m",
                      fmt::format("an orthoimage under 2^28 pixels, got {} x {}", t.ori.width, t.ori.height));
  }
  return t;
}

// ---------------------------------------------------------------------------
// Rendering

namespace {

// The renderers, for a truth made by MakeOrbitalTruth(surface.bounds(), options).
GeoRaster RenderOrthoimageFor(const Surface& surface, const OrbitalTruth& truth, const OrbitalOptions& options) {
  const OrbitalGrid& grid = truth.ori;
  const int threads = ResolveThreadCount(options.num_threads);
  const Bounds2d bounds = surface.bounds();
  const Eigen::Vector3d sun = SunFromElevationAzimuth(options.sun_elevation_deg, options.sun_azimuth_deg);
  const Eigen::Vector2d sun_horizontal =
      sun.head<2>().norm() > 1e-12 ? Eigen::Vector2d(sun.head<2>().normalized()) : Eigen::Vector2d::Zero();
  const double cos_el = std::cos(options.sun_elevation_deg * kDegToRad);
  const double sin_el = sun.z();
  const double z_top =
      options.cast_shadows ? HighestHeight(surface, truth, grid, threads) + kShadowTopPadM : 0.0;

  // Whether the ray from surface point p (normal n) toward the sun reaches it.
  auto lit = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& n) {
    if (!options.cast_shadows) return true;
    // Beyond these the ray is above every surface point, or off the surface.
    const double rise = (z_top - p.z()) / sin_el;
    const double exit = cos_el > 1e-12 ? DistanceToExit(bounds, p.x(), p.y(), sun_horizontal) / cos_el
                                       : std::numeric_limits<double>::infinity();
    const double range = std::min(rise, exit);
    if (!(range > 0.0)) return true;
    return !surface.Occluded(p + kShadowRayOffsetM * n, sun, range);
  };

  GeoRaster out = EmptyProduct(truth, grid, CV_8UC1);
  out.nodata = kOriNoData;
  const PixelSampler sampler{truth, grid, options.ori_supersampling, /*jitter=*/true, options.random_seed};
  const double inv_samples = 1.0 / (options.ori_supersampling * options.ori_supersampling);
  // Albedo prefiltered to the sample spacing (detail finer than a sample
  // would alias); the n × n box sum then integrates the pixel.
  const double sample_footprint_m = grid.pixel_size_m / options.ori_supersampling;
  ParallelFor(0, grid.height, threads, [&](int64_t j) {
    uint8_t* row = out.data.ptr<uint8_t>(static_cast<int>(j));
    for (int i = 0; i < grid.width; ++i) {
      double radiance = 0.0;
      bool valid = true;
      sampler.ForEachSample(i, static_cast<int>(j), [&](const Eigen::Vector2d& p_mis) {
        const std::optional<Eigen::Vector2d> p = truth.misregistration.TrueFromMisregistered(p_mis);
        if (!p || !bounds.Contains(p->x(), p->y())) return valid = false;
        const double z = surface.Height(p->x(), p->y());
        const double albedo = surface.FilteredAlbedo(p->x(), p->y(), sample_footprint_m);
        const Eigen::Vector3d n = surface.Normal(p->x(), p->y());
        if (!std::isfinite(z) || !std::isfinite(albedo) || !n.allFinite()) return valid = false;
        const double cos_i = n.dot(sun);
        double direct = 0.0;
        if (cos_i > 0.0 && lit(Eigen::Vector3d(p->x(), p->y(), z), n)) direct = cos_i;
        radiance += albedo * (options.ambient + (1.0 - options.ambient) * direct);
        return true;
      });
      if (!valid) {
        row[i] = kOriNoData;
        continue;
      }
      const uint64_t index = static_cast<uint64_t>(j) * grid.width + i;
      const double dn = options.ori_gain_dn * radiance * inv_samples +
                        options.ori_noise_dn * StandardNormal(options.random_seed, /*stream=*/1, index);
      row[i] = static_cast<uint8_t>(std::clamp(std::lround(dn), 1L, 255L));
    }
  });

  out.metadata["TIFFTAG_IMAGEDESCRIPTION"] = "Traverse simulated nadir orthoimage (ORI), 8-bit DN, 0 = no data";
  out.metadata["TRAVERSE_PRODUCT"] = "ORI";
  out.metadata["SUN_ELEVATION_DEG"] = fmt::format("{}", options.sun_elevation_deg);
  out.metadata["SUN_AZIMUTH_DEG"] = fmt::format("{}", options.sun_azimuth_deg);
  return out;
}

GeoRaster RenderDtmFor(const Surface& surface, const OrbitalTruth& truth, const OrbitalOptions& options) {
  const OrbitalGrid& grid = truth.dtm;
  const Bounds2d bounds = surface.bounds();
  GeoRaster out = EmptyProduct(truth, grid, CV_32FC1);
  out.nodata = kDtmNoData;
  const PixelSampler sampler{truth, grid, options.dtm_supersampling};
  const double inv_samples = 1.0 / (options.dtm_supersampling * options.dtm_supersampling);
  ParallelFor(0, grid.height, ResolveThreadCount(options.num_threads), [&](int64_t j) {
    float* row = out.data.ptr<float>(static_cast<int>(j));
    for (int i = 0; i < grid.width; ++i) {
      double sum = 0.0;
      bool valid = true;
      sampler.ForEachSample(i, static_cast<int>(j), [&](const Eigen::Vector2d& p_mis) {
        const std::optional<Eigen::Vector2d> p = truth.misregistration.TrueFromMisregistered(p_mis);
        if (!p || !bounds.Contains(p->x(), p->y())) return valid = false;
        const double z = surface.Height(p->x(), p->y());
        if (!std::isfinite(z)) return valid = false;
        sum += z;
        return true;
      });
      if (!valid) {
        row[i] = kDtmNoData;
        continue;
      }
      const uint64_t index = static_cast<uint64_t>(j) * grid.width + i;
      row[i] = static_cast<float>(options.site_elevation_m + sum * inv_samples +
                                  options.dtm_noise_m * StandardNormal(options.random_seed, /*stream=*/2, index));
    }
  });
  out.metadata["TIFFTAG_IMAGEDESCRIPTION"] =
      "Traverse simulated digital terrain model (DTM), Float32 heights in metres";
  out.metadata["TRAVERSE_PRODUCT"] = "DTM";
  out.metadata["TRAVERSE_HEIGHT_UNIT"] = "metre";
  return out;
}

}  // namespace

GeoRaster RenderOrthoimage(const Surface& surface, const OrbitalOptions& options) {
  return RenderOrthoimageFor(surface, MakeOrbitalTruth(surface.bounds(), options), options);
}

GeoRaster RenderDtm(const Surface& surface, const OrbitalOptions& options) {
  return RenderDtmFor(surface, MakeOrbitalTruth(surface.bounds(), options), options);
}

// ---------------------------------------------------------------------------
// Files

namespace {

nlohmann::json GridToJson(const OrbitalGrid& g, const std::string& file) {
  return {{"file", file},
          {"width", g.width},
          {"height", g.height},
          {"pixel_size_m", g.pixel_size_m},
          {"geotransform", g.geotransform}};
}

OrbitalGrid GridFromJson(const JsonReader& node) {
  OrbitalGrid g;
  const int64_t width = node.Int("width"), height = node.Int("height");
  if (width < 1 || width > (1 << 20)) node.Fail("width", "a width in pixels in [1, 2^20]");
  if (height < 1 || height > (1 << 20)) node.Fail("height", "a height in pixels in [1, 2^20]");
  g.width = static_cast<int>(width);
  g.height = static_cast<int>(height);
  g.pixel_size_m = node.PositiveDouble("pixel_size_m");
  const std::vector<double> gt = node.Doubles("geotransform", 6);
  std::copy(gt.begin(), gt.end(), g.geotransform.begin());
  if (gt[1] * gt[5] - gt[2] * gt[4] == 0.0) node.Fail("geotransform", "an invertible geotransform");
  return g;
}

nlohmann::json Vec(const Eigen::Vector2d& v) { return nlohmann::json::array({v.x(), v.y()}); }

}  // namespace

nlohmann::json OrbitalTruthToJson(const OrbitalTruth& t) {
  const Misregistration& m = t.misregistration;
  nlohmann::json j;
  j["format"] = "traverse.orbital_misregistration";
  j["version"] = 1;
  j["site"] = {{"latitude_deg", t.site_latitude_deg},
               {"longitude_deg", t.site_longitude_deg},
               {"elevation_m", t.site_elevation_m},
               {"origin_in_map_m", Vec(t.site_origin_in_map)}};
  j["crs_wkt"] = t.crs_wkt;
  j["transform"] = {
      {"definition",
       "u = p - center; T(p) = center + R(rotation) u + shift + [qe0 ux^2 + qe1 ux uy + qe2 uy^2, "
       "qn0 ux^2 + qn1 ux uy + qn2 uy^2]; p = TRUE site position (x east, y north, m); the products show the "
       "ground at p at the map position of the misregistered site position T(p); map = site + "
       "site.origin_in_map_m"},
      {"center_m", Vec(m.center_m)},
      {"shift_m", Vec(m.shift_m)},
      {"rotation_deg", m.rotation_deg},
      {"quadratic_east_per_m", m.quadratic_east_per_m},
      {"quadratic_north_per_m", m.quadratic_north_per_m}};
  j["sun"] = {{"elevation_deg", t.sun_elevation_deg}, {"azimuth_deg", t.sun_azimuth_deg}};
  j["products"] = {{"ori", GridToJson(t.ori, "ori.tif")}, {"dtm", GridToJson(t.dtm, "dtm.tif")}};
  // Worked examples, so any reimplementation of the convention can be checked.
  nlohmann::json checks = nlohmann::json::array();
  const Eigen::Vector2d c = m.center_m;
  const MapProjection projection(t.crs_wkt);
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(0, 0), Eigen::Vector2d(c.x() - 100.0, c.y() - 20.0),
                                   Eigen::Vector2d(c.x() + 100.0, c.y() + 20.0)}) {
    const Eigen::Vector2d p_mis = m.MisregisteredFromTrue(p);
    const Eigen::Vector2d map_true = t.MapFromSite(p);
    const LatLon ll = projection.LatLonFromMap(map_true.x(), map_true.y());
    checks.push_back({{"site_true_m", Vec(p)},
                      {"site_misregistered_m", Vec(p_mis)},
                      {"map_misregistered_m", Vec(t.MapFromSite(p_mis))},
                      {"ori_pixel", Vec(t.PixelOfTrueSite(OrbitalProduct::kOri, p))},
                      {"dtm_pixel", Vec(t.PixelOfTrueSite(OrbitalProduct::kDtm, p))},
                      {"true_latitude_deg", ll.lat_deg},
                      {"true_longitude_deg", ll.lon_deg}});
  }
  j["checkpoints"] = checks;
  return j;
}

OrbitalTruth ReadOrbitalTruth(const std::filesystem::path& path) {
  const JsonDocument doc(path);
  const JsonReader root = doc.Root();
  if (root.String("format") != "traverse.orbital_misregistration") {
    root.Fail("format", "\"traverse.orbital_misregistration\"");
  }
  if (root.Int("version") != 1) root.Fail("version", "version 1");
  OrbitalTruth t;
  const JsonReader site = root["site"];
  t.site_latitude_deg = site.Double("latitude_deg");
  t.site_longitude_deg = site.Double("longitude_deg");
  t.site_elevation_m = site.Double("elevation_m");
  const std::vector<double> origin = site.Doubles("origin_in_map_m", 2);
  t.site_origin_in_map = {origin[0], origin[1]};
  t.crs_wkt = root.String("crs_wkt");
  try {
    const MapProjection check(t.crs_wkt);
  } catch (const Error&) {
    root.Fail("crs_wkt", "a projected CRS GDAL can parse");
  }

  const JsonReader tr = root["transform"];
  const std::vector<double> center = tr.Doubles("center_m", 2), shift = tr.Doubles("shift_m", 2);
  Misregistration& m = t.misregistration;
  m.center_m = {center[0], center[1]};
  m.shift_m = {shift[0], shift[1]};
  m.rotation_deg = tr.Double("rotation_deg");
  const std::vector<double> qe = tr.Doubles("quadratic_east_per_m", 3), qn = tr.Doubles("quadratic_north_per_m", 3);
  std::copy(qe.begin(), qe.end(), m.quadratic_east_per_m.begin());
  std::copy(qn.begin(), qn.end(), m.quadratic_north_per_m.begin());

  const JsonReader sun = root["sun"];
  t.sun_elevation_deg = sun.Double("elevation_deg");
  t.sun_azimuth_deg = sun.Double("azimuth_deg");
  t.ori = GridFromJson(root["products"]["ori"]);
  t.dtm = GridFromJson(root["products"]["dtm"]);
  return t;
}

OrbitalTruth WriteOrbitalProducts(const std::filesystem::path& out_dir, const Surface& surface,
                                  const OrbitalOptions& options) {
  const OrbitalTruth truth = MakeOrbitalTruth(surface.bounds(), options);
  const std::filesystem::path dir = out_dir / "orbital";
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw Error(dir.string(), "", "a folder that can be created (" + ec.message() + ")");
  WriteGeoTiff(dir / "ori.tif", RenderOrthoimageFor(surface, truth, options));
  WriteGeoTiff(dir / "dtm.tif", RenderDtmFor(surface, truth, options));
  WriteJsonFile(dir / "misregistration.json", OrbitalTruthToJson(truth));
  return truth;
}

}  // namespace traverse::sim
