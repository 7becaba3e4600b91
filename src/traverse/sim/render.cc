#include "traverse/sim/render.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <optional>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "traverse/sim/noise.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/thread_pool.h"

namespace traverse::sim {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Shadow rays start this far above the hit along the normal [m].
constexpr double kShadowOffset = 1e-6;
// Rotated-grid (RGSS) sample offsets within a pixel [px].
constexpr double kSubsamples[4][2] = {{0.125, -0.375}, {0.375, 0.125}, {-0.125, 0.375}, {-0.375, -0.125}};
// Relative second difference of inverse depth that marks a discontinuity.
constexpr double kInverseDepthJump = 0.02;

void Require(bool ok, const char* type, const char* field, const std::string& expectation) {
  if (!ok) throw Error(type, field, expectation);
}

struct Sample {
  float radiance = 0.0f;
  float depth = kNaN;  // z in the camera frame
  bool sky = true;
  bool shadow = false;
};

// The geometry a Renderer casts against: the surface itself (exact), or its
// baked pyramid (baked_surface.h).
struct ExactGeometry {
  const Surface& surface;
  struct Hit {
    double t;
    Eigen::Vector3d point, normal;
    double albedo;
    int level;
  };
  std::optional<Hit> Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range,
                               double pixel_angle, double footprint_scale) const {
    const std::optional<double> t = surface.IntersectRay(origin, dir, max_range);
    if (!t) return std::nullopt;
    Hit h{*t, origin + *t * dir, Eigen::Vector3d::Zero(), 0.0, 0};
    h.normal = surface.Normal(h.point.x(), h.point.y());
    const double cos_view = std::max(std::abs(h.normal.dot(dir)), 0.05);
    const double footprint = footprint_scale * *t * pixel_angle / std::sqrt(cos_view);
    h.albedo = surface.FilteredAlbedo(h.point.x(), h.point.y(), footprint);
    return h;
  }
  bool Occluded(const Hit& hit, const Eigen::Vector3d& sun, double max_range) const {
    return surface.Occluded(hit.point + kShadowOffset * hit.normal, sun, max_range);
  }
};

struct BakedGeometry {
  const BakedSurface& baked;
  using Hit = BakedSurface::Hit;
  std::optional<Hit> Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range,
                               double pixel_angle, double /*footprint_scale*/) const {
    // Sub-samples see the same levels as their pixel's centre.
    return baked.Intersect(origin, dir, max_range, pixel_angle);
  }
  bool Occluded(const Hit& hit, const Eigen::Vector3d& sun, double max_range) const {
    // Start a small fraction of a texel above the level's surface.
    const double lift = kShadowOffset + 0.02 * baked.Spacing(hit.level);
    return baked.Occluded(hit.point + lift * Eigen::Vector3d::UnitZ(), sun, max_range, hit.level);
  }
};

template <class Geometry>
class Renderer {
 public:
  Renderer(const Geometry& geometry, const PinholeCamera& camera, const Rigid3d& site_from_camera,
           const Lighting& lighting, const RenderOptions& options)
      : geometry_(geometry),
        camera_(camera),
        rotation_(site_from_camera.RotationMatrix()),
        origin_(site_from_camera.translation),
        lighting_(lighting),
        options_(options),
        pixel_angle_(1.0 / std::sqrt(camera.fx() * camera.fy())) {}

  // Normalised undistorted coordinates (x, y) of pixel (u, v), by Newton's
  // method started from `guess` (a neighbouring pixel's solution), falling
  // back to camera.Unproject if it does not converge to 1e-13.
  Eigen::Vector2d Undistort(double u, double v, const Eigen::Vector2d& guess) const {
    const Eigen::Vector2d xd((u - camera_.cx()) / camera_.fx(), (v - camera_.cy()) / camera_.fy());
    if (!camera_.HasDistortion()) return xd;
    Eigen::Vector2d x = guess;
    for (int it = 0; it < 12; ++it) {
      Eigen::Matrix2d j;
      const Eigen::Vector2d r = camera_.Distort(x, &j) - xd;
      if (r.norm() < 1e-15) return x;
      const double det = j(0, 0) * j(1, 1) - j(0, 1) * j(1, 0);
      if (!(std::abs(det) > 1e-12)) break;
      const Eigen::Vector2d step((j(1, 1) * r.x() - j(0, 1) * r.y()) / det, (-j(1, 0) * r.x() + j(0, 0) * r.y()) / det);
      x -= step;
      if (step.norm() < 1e-15) return x;
    }
    if ((camera_.Distort(x) - xd).norm() < 1e-13) return x;
    return camera_.Unproject({u, v}).head<2>();
  }

  // Shades the ray through normalised coordinates xn; `footprint_scale`
  // scales the texture filter (1 for a pixel, 0.5 for a sub-sample).
  Sample Shade(const Eigen::Vector2d& xn, double footprint_scale) const {
    Sample s;
    const Eigen::Vector3d ray_cam = Eigen::Vector3d(xn.x(), xn.y(), 1.0).normalized();
    const Eigen::Vector3d dir = rotation_ * ray_cam;
    const auto hit = geometry_.Intersect(origin_, dir, options_.max_range_m, pixel_angle_, footprint_scale);
    if (!hit) {
      s.radiance = static_cast<float>(SkyRadiance(lighting_, dir, options_.seed));
      return s;
    }
    s.sky = false;
    s.depth = static_cast<float>(hit->t * ray_cam.z());
    const Eigen::Vector3d& n = hit->normal;
    const Eigen::Vector3d& l = lighting_.sun_direction;
    const double ndotl = n.dot(l);
    double direct = 0.0;
    if (ndotl > 0.0 && lighting_.sun_irradiance > 0.0) {
      const bool shadowed = options_.shadows && geometry_.Occluded(*hit, l, options_.max_range_m);
      s.shadow = shadowed;
      if (!shadowed) direct = lighting_.sun_irradiance * ndotl;
    } else {
      s.shadow = true;
    }
    const double sky = lighting_.sky_irradiance * 0.5 * (1.0 + n.z());
    s.radiance = static_cast<float>(hit->albedo * (direct + sky));
    return s;
  }

  const PinholeCamera& camera() const { return camera_; }

 private:
  const Geometry& geometry_;
  const PinholeCamera& camera_;
  Eigen::Matrix3d rotation_;
  Eigen::Vector3d origin_;
  const Lighting& lighting_;
  const RenderOptions& options_;
  double pixel_angle_;  // radians per pixel at the centre
};

}  // namespace

Eigen::Vector3d Lighting::SunDirection(double azimuth_rad, double elevation_rad) {
  return {std::cos(elevation_rad) * std::cos(azimuth_rad), std::cos(elevation_rad) * std::sin(azimuth_rad),
          std::sin(elevation_rad)};
}

void Lighting::Check() const {
  Require(sun_direction.allFinite() && std::abs(sun_direction.norm() - 1.0) < 1e-6, "Lighting", "sun_direction",
          fmt::format("a unit vector, got norm {}", sun_direction.norm()));
  Require(std::isfinite(sun_irradiance) && sun_irradiance >= 0.0, "Lighting", "sun_irradiance",
          fmt::format("a non-negative irradiance, got {}", sun_irradiance));
  Require(std::isfinite(sky_irradiance) && sky_irradiance >= 0.0, "Lighting", "sky_irradiance",
          fmt::format("a non-negative irradiance, got {}", sky_irradiance));
  Require(std::isfinite(sky_radiance_horizon) && sky_radiance_horizon >= 0.0, "Lighting", "sky_radiance_horizon",
          fmt::format("a non-negative radiance, got {}", sky_radiance_horizon));
  Require(std::isfinite(sky_radiance_zenith) && sky_radiance_zenith >= 0.0, "Lighting", "sky_radiance_zenith",
          fmt::format("a non-negative radiance, got {}", sky_radiance_zenith));
}

void RenderOptions::Check() const {
  Require(samples_per_pixel == 1 || samples_per_pixel == 4, "RenderOptions", "samples_per_pixel",
          fmt::format("1 or 4, got {}", samples_per_pixel));
  Require(psf_sigma_px >= 0.0 && psf_sigma_px <= 5.0, "RenderOptions", "psf_sigma_px",
          fmt::format("a PSF σ in [0, 5] px, got {}", psf_sigma_px));
  Require(std::isfinite(exposure_dn) && exposure_dn > 0.0, "RenderOptions", "exposure_dn",
          fmt::format("a positive exposure in DN per unit radiance, got {}", exposure_dn));
  Require(auto_target_mean_dn > 0.0 && auto_target_mean_dn <= 255.0, "RenderOptions", "auto_target_mean_dn",
          fmt::format("a mean in (0, 255] DN, got {}", auto_target_mean_dn));
  Require(std::isfinite(illumination_gain) && illumination_gain >= 0.0, "RenderOptions", "illumination_gain",
          fmt::format("a non-negative gain, got {}", illumination_gain));
  Require(std::isfinite(illumination_offset_dn), "RenderOptions", "illumination_offset_dn",
          fmt::format("a finite offset in DN, got {}", illumination_offset_dn));
  Require(std::isfinite(read_noise_dn) && read_noise_dn >= 0.0, "RenderOptions", "read_noise_dn",
          fmt::format("a non-negative σ in DN, got {}", read_noise_dn));
  Require(std::isfinite(electrons_per_dn) && electrons_per_dn >= 0.0, "RenderOptions", "electrons_per_dn",
          fmt::format("a non-negative conversion gain, got {}", electrons_per_dn));
  Require(max_range_m > 0.0, "RenderOptions", "max_range_m", fmt::format("a positive range in metres, got {}", max_range_m));
}

double SkyRadiance(const Lighting& lighting, const Eigen::Vector3d& dir, uint64_t seed) {
  const double up = std::clamp(dir.z(), 0.0, 1.0);
  const double e = std::asin(up) / (0.5 * std::numbers::pi);  // 0 at the horizon, 1 at the zenith
  double l = lighting.sky_radiance_zenith + (lighting.sky_radiance_horizon - lighting.sky_radiance_zenith) *
                                                (1.0 - e) * (1.0 - e);
  // Sun glow and haze: smooth functions of the direction.
  const double c = std::max(0.0, dir.dot(lighting.sun_direction));
  l *= 1.0 + 0.25 * std::pow(c, 8.0);
  const double px = dir.x() / (up + 0.3), py = dir.y() / (up + 0.3);
  const double haze = GradientNoise(2.0 * px, 2.0 * py, seed ^ 0x5ca1ab1eULL) +
                      0.5 * GradientNoise(5.0 * px, 5.0 * py, seed ^ 0x5ca1ab1fULL);
  l *= 1.0 + 0.04 * haze;
  return l;
}

namespace {

// Calls fn(v) for every row, threads taking interleaved rows (t, t + T, ...)
// so that the costly ground rows are shared evenly; rows are independent.
void ForEachRow(int height, int num_threads, const std::function<void(int64_t)>& fn) {
  const int threads = std::max(1, std::min(ResolveThreadCount(num_threads), height));
  ParallelFor(0, threads, threads, [&](int64_t t) {
    for (int64_t v = t; v < height; v += threads) fn(v);
  });
}

template <class Geometry>
RenderedImage RenderWith(const Geometry& geometry, const PinholeCamera& camera, const Rigid3d& site_from_camera,
                         const Lighting& lighting, const RenderOptions& options) {
  lighting.Check();
  options.Check();
  const int width = camera.width();
  const int height = camera.height();
  const Renderer<Geometry> renderer(geometry, camera, site_from_camera, lighting, options);

  // Pass 1: centre rays.
  std::vector<Sample> centre(static_cast<size_t>(width) * height);
  std::vector<Eigen::Vector2d> normalised(static_cast<size_t>(width) * height);
  ForEachRow(height, options.num_threads, [&](int64_t v) {
    Eigen::Vector2d guess = camera.Unproject({0.0, static_cast<double>(v)}).head<2>();
    for (int u = 0; u < width; ++u) {
      const size_t k = static_cast<size_t>(v) * width + u;
      guess = renderer.Undistort(u, static_cast<double>(v), guess);
      normalised[k] = guess;
      centre[k] = renderer.Shade(guess, 1.0);
    }
  });

  // Pass 2: supersampling where needed.
  cv::Mat radiance(height, width, CV_32FC1);
  const bool supersample = options.samples_per_pixel == 4;
  ForEachRow(height, options.num_threads, [&](int64_t v) {
    float* out = radiance.ptr<float>(static_cast<int>(v));
    for (int u = 0; u < width; ++u) {
      const size_t k = static_cast<size_t>(v) * width + u;
      const Sample& c = centre[k];
      bool need = supersample && !options.adaptive_supersampling;
      if (supersample && !need) {
        const auto at = [&](int du, int dv) -> const Sample& {
          const int uu = std::clamp(u + du, 0, width - 1), vv = std::clamp(static_cast<int>(v) + dv, 0, height - 1);
          return centre[static_cast<size_t>(vv) * width + uu];
        };
        for (const auto& [du, dv] : {std::pair{-1, 0}, std::pair{1, 0}, std::pair{0, -1}, std::pair{0, 1}}) {
          const Sample& n = at(du, dv);
          if (n.sky != c.sky || n.shadow != c.shadow) need = true;
        }
        if (!need && !c.sky) {
          const double id = 1.0 / c.depth;
          for (const auto& [du, dv] : {std::pair{1, 0}, std::pair{0, 1}}) {
            const Sample& a = at(-du, -dv);
            const Sample& b = at(du, dv);
            if (a.sky || b.sky) continue;
            if (std::abs(1.0 / a.depth - 2.0 * id + 1.0 / b.depth) > kInverseDepthJump * id) need = true;
          }
        }
      }
      if (!need) {
        out[u] = c.radiance;
        continue;
      }
      double sum = c.radiance;
      for (const auto& o : kSubsamples) {
        const Eigen::Vector2d xn = renderer.Undistort(u + o[0], static_cast<double>(v) + o[1], normalised[k]);
        sum += renderer.Shade(xn, 0.5).radiance;
      }
      out[u] = static_cast<float>(sum / 5.0);
    }
  });

  // Optics.
  if (options.psf_sigma_px > 0.0) {
    const int half = std::max(1, static_cast<int>(std::ceil(3.0 * options.psf_sigma_px)));
    cv::GaussianBlur(radiance, radiance, cv::Size(2 * half + 1, 2 * half + 1), options.psf_sigma_px,
                     options.psf_sigma_px, cv::BORDER_REPLICATE);
  }

  // Exposure.
  RenderedImage result;
  double exposure = options.exposure_dn;
  if (options.exposure_mode == ExposureMode::kAuto) {
    double sum = 0.0;
    for (int v = 0; v < height; ++v) {
      const float* row = radiance.ptr<float>(v);
      double row_sum = 0.0;
      for (int u = 0; u < width; ++u) row_sum += row[u];
      sum += row_sum;
    }
    const double mean = sum / (static_cast<double>(width) * height);
    exposure = mean > 0.0 ? options.auto_target_mean_dn / mean : options.exposure_dn;
  }
  result.exposure_dn = exposure;

  // Sensor: gain, offset, shot and read noise, quantisation.
  result.image.create(height, width, CV_8UC1);
  result.depth.create(height, width, CV_32FC1);
  const uint64_t frame_seed = HashCoords(options.seed, options.frame);
  const double scale = exposure * options.illumination_gain;
  ForEachRow(height, options.num_threads, [&](int64_t v) {
    const float* in = radiance.ptr<float>(static_cast<int>(v));
    uint8_t* out = result.image.ptr<uint8_t>(static_cast<int>(v));
    float* depth = result.depth.ptr<float>(static_cast<int>(v));
    for (int u = 0; u < width; ++u) {
      double dn = scale * in[u] + options.illumination_offset_dn;
      double var = options.read_noise_dn * options.read_noise_dn;
      if (options.electrons_per_dn > 0.0) var += std::max(dn, 0.0) / options.electrons_per_dn;
      if (var > 0.0) dn += std::sqrt(var) * NormalFromHash32(HashCoords(frame_seed, u, v));
      out[u] = static_cast<uint8_t>(std::clamp(std::lround(dn), 0L, 255L));
      depth[u] = centre[static_cast<size_t>(v) * width + u].depth;
    }
  });
  return result;
}

}  // namespace

RenderedImage Render(const Surface& surface, const PinholeCamera& camera, const Rigid3d& site_from_camera,
                     const Lighting& lighting, const RenderOptions& options) {
  return RenderWith(ExactGeometry{surface}, camera, site_from_camera, lighting, options);
}

RenderedImage Render(const BakedSurface& surface, const PinholeCamera& camera, const Rigid3d& site_from_camera,
                     const Lighting& lighting, const RenderOptions& options) {
  return RenderWith(BakedGeometry{surface}, camera, site_from_camera, lighting, options);
}

}  // namespace traverse::sim
