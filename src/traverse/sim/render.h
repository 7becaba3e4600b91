// Renders a Surface through a pinhole camera (with its lens distortion) into
// an 8-bit grey image and a ground-truth depth map.
//
//   Terrain terrain(TerrainOptions{});
//   PinholeCamera camera(457.0, 457.0, 319.5, 239.5, 640, 480);
//   Rigid3d site_from_camera = ...;          // camera x right, y down, z forward
//   RenderOptions options;  options.frame = 12;  options.num_threads = 2;
//   RenderedImage r = Render(terrain, camera, site_from_camera, Lighting{}, options);
//   // r.image: CV_8UC1; r.depth: CV_32FC1 z-depth in the camera frame [m], NaN for sky
//
// Geometry. Each pixel's centre ray is camera.Unproject(pixel) (so the image
// matches the calibration, distortion included), cast with
// Surface::IntersectRay; its hit gives the GT depth, exact to the model:
// back-projecting depth(u, v) through the camera lands on the surface.
//
// Shading (scene radiance, in units where a white Lambertian surface facing
// the sun without sky reads sun_irradiance):
//   L = albedo · (E_sun · max(0, n·s) · V + E_sky · (1 + n_z) / 2)
// Lambert's cosine law for the sun with a cast-shadow test V (a shadow ray
// to the sun, Surface::Occluded), and the isotropic-sky irradiance of a
// plane tilted by acos(n_z) (Liu & Jordan, Solar Energy 7(2), 1963), which
// ignores terrain occlusion of the sky. The sky itself is a smooth gradient
// from horizon to zenith with a faint sun glow and low-contrast haze.
//
// Antialiasing. Albedo is prefiltered to the pixel's ground footprint
// (Surface::FilteredAlbedo, frequency clamping); pixels at depth, sky or
// shadow discontinuities among their neighbours (or every pixel, if
// adaptive_supersampling is false) get four more samples on a rotated grid
// (offsets (±1/8, ±3/8) and (±3/8, ∓1/8) px) averaged with the centre. Depth
// always comes from the centre ray alone.
//
// Sensor. A Gaussian optical PSF (psf_sigma_px), then
//   DN = exposure · gain · L + offset + noise,  noise ~ N(0, max(DN, 0)/e_per_DN + σ_read²)
// (shot plus read noise), rounded and clipped to [0, 255]. In kAuto mode the
// exposure puts the mean of exposure · L at auto_target_mean_dn, computed
// before gain and offset, so a requested illumination change stays visible.
// Noise is drawn from a hash of (seed, frame, u, v): the output is identical
// for every num_threads.
#pragma once

#include <cstdint>
#include <numbers>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "traverse/camera/pinhole.h"
#include "traverse/geometry/rigid3.h"
#include "traverse/sim/baked_surface.h"
#include "traverse/sim/surface.h"

namespace traverse::sim {

struct Lighting {
  // Unit vector from the ground toward the sun, site frame (x east, y north, z up).
  Eigen::Vector3d sun_direction = SunDirection(135.0 * std::numbers::pi / 180.0, 35.0 * std::numbers::pi / 180.0);
  // Irradiance from the sun on a surface facing it, relative units, >= 0.
  double sun_irradiance = 1.0;
  // Diffuse irradiance from the whole sky on a horizontal surface, same units, >= 0.
  double sky_irradiance = 0.25;
  // Radiance of the sky at the horizon and at the zenith, same units, >= 0.
  double sky_radiance_horizon = 0.42;
  double sky_radiance_zenith = 0.28;

  // Direction toward a sun at `azimuth_rad` (from +x toward +y) and
  // `elevation_rad` above the horizon.
  static Eigen::Vector3d SunDirection(double azimuth_rad, double elevation_rad);
  // Throws traverse::Error("Lighting", "<field>", ...).
  void Check() const;
};

enum class ExposureMode {
  kFixed,  // DN = exposure_dn · L (before gain, offset, noise)
  kAuto,   // exposure chosen so the mean DN (before gain, offset, noise) is auto_target_mean_dn
};

// What the simulator renders against: the baked height-field pyramid of the
// surface (fast; baked_surface.h) or the surface itself, ray cast exactly
// (the reference).
enum class RenderGeometry { kBaked, kExact };

struct RenderOptions {
  // Threads over image rows; <= 0 uses the hardware concurrency.
  int num_threads = 1;
  // 1: the centre ray only; 4: centre plus four rotated-grid samples.
  int samples_per_pixel = 4;
  // With samples_per_pixel = 4: supersample only pixels at discontinuities.
  bool adaptive_supersampling = true;
  // Cast shadows (a shadow ray per sample); off: every sunward surface is lit.
  bool shadows = true;
  // Standard deviation of the Gaussian optical PSF [px], in [0, 5]; 0: none.
  double psf_sigma_px = 0.5;
  ExposureMode exposure_mode = ExposureMode::kAuto;
  // kFixed: DN per unit radiance, > 0.
  double exposure_dn = 600.0;
  // kAuto: target mean DN, in (0, 255].
  double auto_target_mean_dn = 105.0;
  // Per-frame global illumination change (clouds passing): multiplies the
  // exposed image, then adds the offset [DN]. gain >= 0, offset finite.
  double illumination_gain = 1.0;
  double illumination_offset_dn = 0.0;
  // Read noise σ [DN], >= 0.
  double read_noise_dn = 1.0;
  // Conversion gain for shot noise [e⁻ per DN], >= 0; 0: no shot noise.
  double electrons_per_dn = 20.0;
  // Seed of the sensor noise (with frame) and of the sky haze.
  uint64_t seed = 0;
  int64_t frame = 0;
  // Longest camera ray [m], > 0; rays that hit nothing within it see sky.
  double max_range_m = 2000.0;
  // Throws traverse::Error("RenderOptions", "<field>", ...).
  void Check() const;
};

struct RenderedImage {
  cv::Mat image;  // CV_8UC1, camera.height() × camera.width()
  cv::Mat depth;  // CV_32FC1, z-depth of the pixel centre's hit in the camera frame [m]; NaN for sky
  double exposure_dn = 0.0;  // DN per unit radiance used (before gain)
};

// Throws traverse::Error on bad lighting or options.
RenderedImage Render(const Surface& surface, const PinholeCamera& camera, const Rigid3d& site_from_camera,
                     const Lighting& lighting, const RenderOptions& options);
// The same image model on the baked pyramid of a surface (baked_surface.h):
// geometry, normals and albedo from the level of detail of each ray, depth
// exact to that level's surface. Share one BakedSurface over a traverse.
RenderedImage Render(const BakedSurface& surface, const PinholeCamera& camera, const Rigid3d& site_from_camera,
                     const Lighting& lighting, const RenderOptions& options);

// Sky radiance seen along the unit site-frame direction `dir` (also used for
// camera rays that miss the surface).
double SkyRadiance(const Lighting& lighting, const Eigen::Vector3d& dir, uint64_t seed);

}  // namespace traverse::sim
