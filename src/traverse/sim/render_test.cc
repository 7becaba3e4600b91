// Tests of the renderer (render.h): determinism, exact geometry of the GT
// depth in a stereo pair, Lambertian shading and cast shadows with known
// answers, the sensor model, and realism against the Devon Island reference
// statistics (../shared/data/README.md).
#include "traverse/sim/render.h"

#include <gtest/gtest.h>

#include <opencv2/features2d.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <vector>

#include "traverse/sim/terrain.h"
#include "traverse/util/error.h"

namespace traverse::sim {
namespace {

// Devon-like stereo camera: 70° horizontal field of view.
PinholeCamera DevonCamera(int width = 640, int height = 480) {
  const double f = (width / 2.0) / std::tan(35.0 * std::numbers::pi / 180.0);
  return PinholeCamera(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height);
}

// A camera at (x, y), `height` above the smooth ground, heading `yaw` from
// +x, pitched `pitch_down` below the horizon; `right_offset` moves it along
// its own x axis (the stereo baseline).
Rigid3d CameraPose(const Surface& s, double x, double y, double yaw, double height, double pitch_down,
                   double right_offset = 0.0) {
  const double c = std::cos(pitch_down), sn = std::sin(pitch_down);
  Eigen::Matrix3d r;  // columns: camera x, y, z in a frame heading along +x
  r.col(0) = Eigen::Vector3d(0, -1, 0);
  r.col(1) = Eigen::Vector3d(-sn, 0, -c);
  r.col(2) = Eigen::Vector3d(c, 0, -sn);
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() * r;
  const Eigen::Vector3d t(x, y, s.SmoothHeight(x, y) + height);
  return Rigid3d(rot, t + right_offset * rot.col(0));
}

// A smaller area than the default (the far field beyond ~90 m is sky), to
// keep the tests quick.
TerrainOptions PolygonOptions() {
  TerrainOptions o;
  o.bounds = {-10.0, 80.0, -30.0, 30.0};
  o.margin_m = 10.0;
  return o;
}

// A site-frame point from a pixel and its GT depth.
Eigen::Vector3d BackProject(const PinholeCamera& cam, const Rigid3d& site_from_camera, double u, double v, double depth) {
  return site_from_camera * (cam.Unproject({u, v}) * depth);
}

// The gradient operator of ../shared/tools/image_stats.py: central
// differences / 2, magnitude, 2-pixel border dropped.
double FractionAboveGradient(const cv::Mat& image, double threshold) {
  int above = 0, total = 0;
  for (int v = 2; v < image.rows - 2; ++v) {
    for (int u = 2; u < image.cols - 2; ++u) {
      const double gx = (image.at<uint8_t>(v, u + 1) - image.at<uint8_t>(v, u - 1)) / 2.0;
      const double gy = (image.at<uint8_t>(v + 1, u) - image.at<uint8_t>(v - 1, u)) / 2.0;
      above += std::hypot(gx, gy) > threshold;
      ++total;
    }
  }
  return static_cast<double>(above) / total;
}

bool SameMat(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  const size_t bytes = a.total() * a.elemSize();
  return std::memcmp(a.data, b.data, bytes) == 0;
}

// Renders with the exact caster or through a fresh baked pyramid.
RenderedImage Draw(RenderGeometry geometry, const Surface& surface, const PinholeCamera& cam, const Rigid3d& pose,
                   const Lighting& light, const RenderOptions& o) {
  if (geometry == RenderGeometry::kExact) return Render(surface, cam, pose, light, o);
  const BakedSurface baked(surface);
  return Render(baked, cam, pose, light, o);
}

class RenderBoth : public ::testing::TestWithParam<RenderGeometry> {};
INSTANTIATE_TEST_SUITE_P(Geometry, RenderBoth, ::testing::Values(RenderGeometry::kBaked, RenderGeometry::kExact),
                         [](const auto& info) { return info.param == RenderGeometry::kBaked ? "Baked" : "Exact"; });

TEST(Render, OptionsAndLightingChecked) {
  RenderOptions o;
  o.samples_per_pixel = 3;
  EXPECT_THROW(o.Check(), Error);
  o = RenderOptions();
  o.psf_sigma_px = -1;
  EXPECT_THROW(o.Check(), Error);
  Lighting l;
  l.sun_direction = {0.0, 0.0, 2.0};
  try {
    l.Check();
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.field(), "sun_direction");
  }
  EXPECT_NEAR(Lighting::SunDirection(0.3, 0.4).norm(), 1.0, 1e-15);
  EXPECT_GT(Lighting::SunDirection(0.3, 0.4).z(), 0.0);
}

TEST_P(RenderBoth, DeterministicAcrossThreadCountsAndSeeded) {
  const RenderGeometry g = GetParam();
  const Terrain terrain(PolygonOptions());
  const PinholeCamera cam(110.0, 110.0, 79.5, 59.5, 160, 120, {.k1 = -0.2, .k2 = 0.05});
  const Rigid3d pose = CameraPose(terrain, 3.0, 1.0, 0.2, 1.0, 20.0 * std::numbers::pi / 180);
  RenderOptions o;
  o.seed = 4;
  o.frame = 9;
  const RenderedImage a = Draw(g, terrain, cam, pose, Lighting{}, o);
  const RenderedImage b = Draw(g, terrain, cam, pose, Lighting{}, o);
  o.num_threads = 3;
  const RenderedImage c = Draw(g, terrain, cam, pose, Lighting{}, o);
  EXPECT_TRUE(SameMat(a.image, b.image));
  EXPECT_TRUE(SameMat(a.image, c.image));
  EXPECT_TRUE(SameMat(a.depth, c.depth));
  // Another frame: other noise, same geometry.
  o.frame = 10;
  const RenderedImage d = Draw(g, terrain, cam, pose, Lighting{}, o);
  EXPECT_FALSE(SameMat(a.image, d.image));
  EXPECT_TRUE(SameMat(a.depth, d.depth));
  // Another terrain seed: another scene.
  TerrainOptions other = PolygonOptions();
  other.seed = 99;
  const Terrain terrain2(other);
  const RenderedImage e =
      Draw(g, terrain2, cam, CameraPose(terrain2, 3.0, 1.0, 0.2, 1.0, 20.0 * std::numbers::pi / 180), Lighting{}, o);
  EXPECT_FALSE(SameMat(a.image, e.image));
  ASSERT_EQ(a.image.type(), CV_8UC1);
  ASSERT_EQ(a.depth.type(), CV_32FC1);
  // Sky at the top (NaN depth), ground at the bottom.
  EXPECT_TRUE(std::isnan(a.depth.at<float>(0, 80)));
  EXPECT_FALSE(std::isnan(a.depth.at<float>(119, 80)));
}

TEST(Render, StereoPairDepthIsExactGeometry) {
  // Devon-like rig: 24 cm baseline, 70° HFOV, 640×480, 1 m above ground, 20° down.
  const Terrain terrain(PolygonOptions());
  const PinholeCamera cam = DevonCamera();
  const Rigid3d left = CameraPose(terrain, 12.0, -2.0, 0.1, 1.0, 20.0 * std::numbers::pi / 180);
  const Rigid3d right = CameraPose(terrain, 12.0, -2.0, 0.1, 1.0, 20.0 * std::numbers::pi / 180, 0.24);
  RenderOptions o;  // depth does not depend on shading: one sample, no shadows
  o.samples_per_pixel = 1;
  o.shadows = false;
  o.num_threads = 2;
  const RenderedImage l = Render(terrain, cam, left, Lighting{}, o);
  const RenderedImage r = Render(terrain, cam, right, Lighting{}, o);
  const Rigid3d right_from_site = right.Inverse();
  std::vector<double> errors, disparity_errors;
  int ground = 0, occluded = 0, exact = 0;
  double worst_height = 0.0, worst_height_far = 0.0, worst_ray = 0.0;
  for (int v = 0; v < 480; v += 3) {
    for (int u = 0; u < 640; u += 3) {
      const float depth = l.depth.at<float>(v, u);
      if (std::isnan(depth)) continue;
      ++ground;
      const Eigen::Vector3d x = BackProject(cam, left, u, v, depth);
      // On the surface, up to the float resolution of the stored depth
      // (2⁻²⁴ relative; sub-micrometre within 10 m).
      const double height_error = std::abs(x.z() - terrain.Height(x.x(), x.y()));
      if (depth < 10.0) worst_height = std::max(worst_height, height_error);
      worst_height_far = std::max(worst_height_far, height_error / depth);
      // Seen from the right camera: the first hit along the ray to x is x itself, unless occluded.
      const Eigen::Vector3d to_x = x - right.translation;
      const std::optional<double> t = terrain.IntersectRay(right.translation, to_x.normalized(), to_x.norm() + 1.0);
      ASSERT_TRUE(t);
      if (*t < to_x.norm() - 1e-4) {
        ++occluded;
        continue;
      }
      worst_ray = std::max(worst_ray, std::abs(*t - to_x.norm()));
      ++exact;
      // Against the right image's own GT depth, bilinear at the projection, away from discontinuities.
      const std::optional<Eigen::Vector2d> px = cam.Project(right_from_site * x);
      if (!px || !cam.InImage(*px, 2.0)) continue;
      const int u0 = static_cast<int>(std::floor(px->x())), v0 = static_cast<int>(std::floor(px->y()));
      const double fu = px->x() - u0, fv = px->y() - v0;
      double dmin = 1e9, dmax = -1e9;
      Eigen::Vector3d interp = Eigen::Vector3d::Zero();
      for (int k = 0; k < 4; ++k) {
        const int uu = u0 + (k & 1), vv = v0 + (k >> 1);
        const double d = r.depth.at<float>(vv, uu);
        dmin = std::min(dmin, d);
        dmax = std::max(dmax, d);
        const double w = ((k & 1) ? fu : 1 - fu) * ((k >> 1) ? fv : 1 - fv);
        interp += w * BackProject(cam, right, uu, vv, d);
      }
      if (std::isnan(dmin) || std::isnan(dmax) || dmax - dmin > 0.02 * dmin) continue;
      // 3D error, and the disparity error it amounts to for this rig (f B δ / z²).
      const double z = (right_from_site * x).z();
      const double e = (interp - x).norm();
      if (z < 5.0) errors.push_back(e);
      disparity_errors.push_back(cam.fx() * 0.24 * e / (z * z));
    }
  }
  ASSERT_GT(ground, 10000);
  EXPECT_LT(worst_height, 1e-6);
  EXPECT_LT(worst_height_far, 3e-7);
  EXPECT_LT(worst_ray, 2e-5);  // depth is stored as float: ~1e-7 relative
  EXPECT_GT(exact, 0.9 * ground);
  ASSERT_GT(disparity_errors.size(), 0.6 * ground);
  ASSERT_GT(errors.size(), 0.3 * ground);
  std::sort(errors.begin(), errors.end());
  std::sort(disparity_errors.begin(), disparity_errors.end());
  // Within 5 m: median far below a millimetre, 98 % below a millimetre (the
  // rest at rock rims, where bilinear interpolation of depth is poor).
  EXPECT_LT(errors[errors.size() / 2], 1e-4);
  EXPECT_LT(errors[errors.size() * 98 / 100], 1e-3);
  // Everywhere: sub-pixel in disparity terms.
  EXPECT_LT(disparity_errors[disparity_errors.size() / 2], 0.01);
  EXPECT_LT(disparity_errors[disparity_errors.size() * 99 / 100], 0.1);
  std::printf("stereo: %zu near points, 3D error median %.2g m, 98%% %.2g m; disparity error median %.2g px, 99%% %.2g px\n",
              errors.size(), errors[errors.size() / 2], errors[errors.size() * 98 / 100],
              disparity_errors[disparity_errors.size() / 2], disparity_errors[disparity_errors.size() * 99 / 100]);
  (void)occluded;
}

// The baked renderer's depth, for every camera kind the simulator has: each
// pixel's back-projected depth is where that pixel's ray meets the pyramid
// (the surface it was shaded on), and lies on the terrain to a fraction of
// the pixel's footprint; a second view of the point agrees to a small
// fraction of a pixel.
TEST(Render, BakedDepthLiesOnTheShadedSurfaceForEveryCameraKind) {
  TerrainOptions to = PolygonOptions();
  const Terrain terrain(to);
  const BakedSurface baked(terrain);
  struct Kind {
    const char* name;
    PinholeCamera camera;
    double height, pitch_deg, yaw;
  };
  const Kind kinds[] = {
      {"stereo", DevonCamera(), 1.0, 20.0, 0.1},
      {"side", PinholeCamera(500.0, 500.0, 319.5, 239.5, 640, 480), 0.77, 37.0, std::numbers::pi / 2},
      {"mast", PinholeCamera(800.0, 800.0, 511.5, 383.5, 1024, 768, {.k1 = -0.05}), 1.9, 30.0, -0.3},
      {"narrow", PinholeCamera(2600.0, 2600.0, 319.5, 239.5, 640, 480), 1.9, 10.0, 0.0},
  };
  RenderOptions o;
  o.samples_per_pixel = 1;
  o.shadows = false;
  o.num_threads = 2;
  for (const Kind& k : kinds) {
    const Rigid3d pose = CameraPose(terrain, 12.0, -2.0, k.yaw, k.height, k.pitch_deg * std::numbers::pi / 180);
    const Rigid3d other = CameraPose(terrain, 12.0, -2.0, k.yaw, k.height, k.pitch_deg * std::numbers::pi / 180, 0.24);
    const RenderedImage a = Render(baked, k.camera, pose, Lighting{}, o);
    const RenderedImage b = Render(baked, k.camera, other, Lighting{}, o);
    const double pixel_angle = 1.0 / std::sqrt(k.camera.fx() * k.camera.fy());
    std::vector<double> footprint_errors, pixel_errors;
    int ground = 0;
    double worst_ray = 0.0;
    const int step = k.camera.width() / 80;
    for (int v = 0; v < k.camera.height(); v += step) {
      for (int u = 0; u < k.camera.width(); u += step) {
        const float depth = a.depth.at<float>(v, u);
        if (std::isnan(depth)) continue;
        ++ground;
        const Eigen::Vector3d x = BackProject(k.camera, pose, u, v, depth);
        const Eigen::Vector3d ray = (x - pose.translation).normalized();
        const auto hit = baked.Intersect(pose.translation, ray, o.max_range_m, pixel_angle);
        ASSERT_TRUE(hit) << k.name;
        worst_ray = std::max(worst_ray, (hit->point - x).norm() / hit->t);
        footprint_errors.push_back(std::abs(x.z() - terrain.Height(x.x(), x.y())) / (hit->t * pixel_angle));
        // The other view's depth at the point's projection, away from discontinuities.
        const std::optional<Eigen::Vector2d> px = k.camera.Project(other.Inverse() * x);
        if (!px || !k.camera.InImage(*px, 2.0)) continue;
        const int u0 = static_cast<int>(std::lround(px->x())), v0 = static_cast<int>(std::lround(px->y()));
        const float d2 = b.depth.at<float>(v0, u0);
        if (std::isnan(d2)) continue;
        const Eigen::Vector3d y = BackProject(k.camera, other, u0, v0, d2);
        const std::optional<Eigen::Vector2d> back = k.camera.Project(pose.Inverse() * y);
        if (back) pixel_errors.push_back((*back - Eigen::Vector2d(u, v)).norm());
      }
    }
    ASSERT_GT(ground, 1000) << k.name;
    ASSERT_GT(pixel_errors.size(), ground / 2) << k.name;
    std::sort(footprint_errors.begin(), footprint_errors.end());
    std::sort(pixel_errors.begin(), pixel_errors.end());
    std::printf("%s: %d ground pixels; |z - terrain| / footprint median %.3g, 95%% %.3g; re-projection via the "
                "other view median %.3g px, 90%% %.3g px\n",
                k.name, ground, footprint_errors[footprint_errors.size() / 2],
                footprint_errors[footprint_errors.size() * 95 / 100], pixel_errors[pixel_errors.size() / 2],
                pixel_errors[pixel_errors.size() * 9 / 10]);
    EXPECT_LT(worst_ray, 2e-7) << k.name;  // float depth
    EXPECT_LT(footprint_errors[footprint_errors.size() / 2], 0.02) << k.name;
    EXPECT_LT(footprint_errors[footprint_errors.size() * 95 / 100], 0.3) << k.name;
    // Nearest-pixel round trip: within about half a pixel, as for exact geometry.
    EXPECT_LT(pixel_errors[pixel_errors.size() / 2], 0.45) << k.name;
  }
}

// A plane with one uniform albedo.
class UniformPlane : public PlaneSurface {
 public:
  UniformPlane(double albedo, double z0, double gx, double gy)
      : PlaneSurface({-50, 50, -50, 50}, z0, gx, gy), albedo_(albedo) {}
  double Albedo(double, double) const override { return albedo_; }

 private:
  double albedo_;
};

RenderOptions ExactOptions() {
  RenderOptions o;
  o.exposure_mode = ExposureMode::kFixed;
  o.exposure_dn = 400.0;
  o.read_noise_dn = 0.0;
  o.electrons_per_dn = 0.0;
  o.psf_sigma_px = 0.0;
  o.max_range_m = 20.0;
  return o;
}

TEST_P(RenderBoth, LambertianPlaneIntensity) {
  const RenderGeometry g = GetParam();
  const PinholeCamera cam(60.0, 60.0, 31.5, 23.5, 64, 48);
  for (const auto& [gx, gy] : {std::pair{0.0, 0.0}, std::pair{0.2, -0.1}}) {
    const UniformPlane plane(0.4, 0.0, gx, gy);
    const Rigid3d pose = CameraPose(plane, 0.0, 0.0, 0.0, 1.5, 60.0 * std::numbers::pi / 180);
    Lighting light;
    light.sun_direction = Lighting::SunDirection(0.7, 40.0 * std::numbers::pi / 180);
    const RenderOptions o = ExactOptions();
    const RenderedImage img = Draw(g, plane, cam, pose, light, o);
    const Eigen::Vector3d n = Eigen::Vector3d(-gx, -gy, 1.0).normalized();
    const double expected = o.exposure_dn * 0.4 *
                            (light.sun_irradiance * n.dot(light.sun_direction) + light.sky_irradiance * 0.5 * (1 + n.z()));
    for (int v = 0; v < 48; ++v) {
      for (int u = 0; u < 64; ++u) {
        ASSERT_FALSE(std::isnan(img.depth.at<float>(v, u)));
        ASSERT_NEAR(img.image.at<uint8_t>(v, u), expected, 0.5 + 1e-9) << u << "," << v;
      }
    }
  }
}

// A plane with a smooth 0.5 m mound at the origin that shades the ground behind it.
class PlaneWithMound : public Surface {
 public:
  Bounds2d bounds() const override { return {-20, 20, -20, 20}; }
  double Height(double x, double y) const override { return 0.5 * std::exp(-(x * x + y * y) / (2 * 0.15 * 0.15)); }
  double SmoothHeight(double x, double y) const override { return Height(x, y); }
  Eigen::Vector2d SmoothGradient(double x, double y) const override {
    const double h = Height(x, y) / (0.15 * 0.15);
    return {-x * h, -y * h};
  }
  double Albedo(double, double) const override { return 0.5; }
};

TEST_P(RenderBoth, CastShadowDarkensByTheDirectFraction) {
  const RenderGeometry g = GetParam();
  const PlaneWithMound surface;
  const PinholeCamera cam(120.0, 120.0, 47.5, 47.5, 96, 96);
  // Looking straight down from 3 m.
  const Rigid3d pose(Eigen::Matrix3d(Eigen::Vector3d(1, -1, -1).asDiagonal()), Eigen::Vector3d(0, 0, 3));
  Lighting light;
  light.sun_direction = Lighting::SunDirection(0.0, 35.0 * std::numbers::pi / 180);  // sun toward +x
  RenderOptions o = ExactOptions();
  o.samples_per_pixel = 1;
  const RenderedImage img = Draw(g, surface, cam, pose, light, o);
  // Expected DN at the pixel nearest to (x, y), from the surface point that
  // pixel sees (its GT depth) and the normal there.
  struct Pixel {
    double dn, lit, shadowed;
  };
  const auto at = [&](const RenderedImage& r, double x, double y) {
    const Eigen::Vector2d px = *cam.Project(pose.Inverse() * Eigen::Vector3d(x, y, surface.Height(x, y)));
    const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
    const Eigen::Vector3d p = BackProject(cam, pose, u, v, r.depth.at<float>(v, u));
    const Eigen::Vector3d n = surface.Normal(p.x(), p.y());
    const double sky = o.exposure_dn * 0.5 * light.sky_irradiance * 0.5 * (1.0 + n.z());
    return Pixel{static_cast<double>(r.image.at<uint8_t>(v, u)),
                 sky + o.exposure_dn * 0.5 * light.sun_irradiance * std::max(0.0, n.dot(light.sun_direction)), sky};
  };
  // (−0.5, 0): the ray toward the sun passes over the mound's top at
  // 0.5 tan 35° = 0.35 m < 0.5 m, so it is shadowed; (+0.6, 0) is lit.
  const Pixel shadowed = at(img, -0.5, 0.0), lit = at(img, 0.6, 0.0);
  EXPECT_NEAR(lit.dn, lit.lit, 0.5 + 1e-6);
  EXPECT_NEAR(shadowed.dn, shadowed.shadowed, 0.5 + 1e-6);
  // Darker by the direct-light fraction: ~ E_sky / (E_sun sin 35° + E_sky).
  EXPECT_NEAR(shadowed.dn / lit.dn,
              light.sky_irradiance / (std::sin(35.0 * std::numbers::pi / 180) + light.sky_irradiance), 0.02);
  // Without shadows the same point is lit.
  o.shadows = false;
  const RenderedImage unshadowed = Draw(g, surface, cam, pose, light, o);
  const Pixel again = at(unshadowed, -0.5, 0.0);
  EXPECT_NEAR(again.dn, again.lit, 0.5 + 1e-6);
}

TEST(Render, SensorNoiseGainAndAutoExposure) {
  const UniformPlane plane(0.3, 0.0, 0.0, 0.0);
  const PinholeCamera cam(60.0, 60.0, 31.5, 23.5, 64, 48);
  const Rigid3d pose = CameraPose(plane, 0.0, 0.0, 0.0, 1.5, 60.0 * std::numbers::pi / 180);
  RenderOptions o = ExactOptions();
  const double clean = Render(plane, cam, pose, Lighting{}, o).image.at<uint8_t>(20, 20);
  // Shot + read noise: σ² = DN / (e⁻/DN) + σ_read².
  o.read_noise_dn = 2.0;
  o.electrons_per_dn = 10.0;
  const cv::Mat noisy = Render(plane, cam, pose, Lighting{}, o).image;
  cv::Scalar mean, stddev;
  cv::meanStdDev(noisy, mean, stddev);
  EXPECT_NEAR(mean[0], clean, 0.5);
  EXPECT_NEAR(stddev[0], std::sqrt(clean / 10.0 + 4.0), 0.12 * std::sqrt(clean / 10.0 + 4.0));
  // Auto exposure hits its target; a requested gain and offset survive it.
  o = ExactOptions();
  o.exposure_mode = ExposureMode::kAuto;
  o.auto_target_mean_dn = 90.0;
  const RenderedImage base = Render(plane, cam, pose, Lighting{}, o);
  EXPECT_NEAR(cv::mean(base.image)[0], 90.0, 0.6);
  o.illumination_gain = 0.7;
  o.illumination_offset_dn = 5.0;
  const RenderedImage dimmer = Render(plane, cam, pose, Lighting{}, o);
  EXPECT_NEAR(cv::mean(dimmer.image)[0], 0.7 * 90.0 + 5.0, 0.6);
  EXPECT_DOUBLE_EQ(dimmer.exposure_dn, base.exposure_dn);
}

TEST_P(RenderBoth, PolygonTerrainLooksLikeDevonIsland) {
  const RenderGeometry g = GetParam();
  // Reference (../shared/data/README.md, Devon Island, 640×480): ORB 4961,
  // FAST20 10101 keypoints, 51.8 % pixels with |g| > 12. Within a factor of two.
  TerrainOptions to = PolygonOptions();
  to.bounds.x_max = 250.0;  // a horizon a few hundred metres away, as in the Devon images
  to.margin_m = 40.0;
  const Terrain terrain(to);
  const PinholeCamera cam = DevonCamera();
  RenderOptions o;
  o.num_threads = 2;
  const RenderedImage img =
      Draw(g, terrain, cam, CameraPose(terrain, 40.0, 3.0, -0.2, 1.0, 20.0 * std::numbers::pi / 180), Lighting{}, o);
  const double g12 = FractionAboveGradient(img.image, 12.0);
  EXPECT_GT(g12, 0.518 / 2);
  EXPECT_LT(g12, std::min(1.0, 0.518 * 2));
  std::vector<cv::KeyPoint> orb, fast;
  cv::ORB::create(5000)->detect(img.image, orb);
  cv::FastFeatureDetector::create(20)->detect(img.image, fast);
  EXPECT_GT(orb.size(), 4961u / 2);  // ORB is capped at 5000 as in image_stats.py
  EXPECT_GT(fast.size(), 10101u / 2);
  EXPECT_LT(fast.size(), 10101u * 2);
  // Sky at the top, well exposed.
  int sky_rows = 0;
  for (int v = 0; v < 480 && std::isnan(img.depth.at<float>(v, 320)); ++v) ++sky_rows;
  EXPECT_GT(sky_rows, 40);
  EXPECT_LT(sky_rows, 120);
  const double mean = cv::mean(img.image)[0];
  EXPECT_GT(mean, 80.0);
  EXPECT_LT(mean, 140.0);
}

TEST_P(RenderBoth, FlatGroundSideCameraHasDenseTexture) {
  const RenderGeometry g = GetParam();
  // Monocular side camera: 0.77 m above flat pavement, 37° down. Direct VO
  // needs ~16 000 pixels with |g| > 12 in a 640×480 image.
  TerrainOptions to;
  to.kind = TerrainKind::kFlat;
  to.bounds = {-20.0, 60.0, -20.0, 20.0};
  to.margin_m = 10.0;
  const Terrain flat(to);
  const PinholeCamera cam(500.0, 500.0, 319.5, 239.5, 640, 480);
  RenderOptions o;
  o.num_threads = 2;
  const RenderedImage img = Draw(g, 
      flat, cam, CameraPose(flat, 5.0, 0.0, std::numbers::pi / 2, 0.77, 37.0 * std::numbers::pi / 180), Lighting{}, o);
  const double g12 = FractionAboveGradient(img.image, 12.0);
  EXPECT_GT(g12 * 636 * 476, 16000.0);
  // Every part of the image is textured: each 80×80 block has high-gradient pixels.
  for (int by = 0; by < 6; ++by) {
    for (int bx = 0; bx < 8; ++bx) {
      EXPECT_GT(FractionAboveGradient(img.image(cv::Rect(bx * 80, by * 80, 80, 80)), 12.0), 0.05) << bx << "," << by;
    }
  }
}

}  // namespace
}  // namespace traverse::sim
