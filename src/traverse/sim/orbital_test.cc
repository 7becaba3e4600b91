#include "traverse/sim/orbital.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "test_support.h"
#include "traverse/io/geotiff.h"
#include "traverse/io/json_file.h"
#include "traverse/util/options.h"
#include "traverse/util/thread_pool.h"

namespace traverse::sim {
namespace {

using ::testing::HasSubstr;
using ::traverse::testing::ErrorMessage;
using ::traverse::testing::TempDir;

// A flat plane of uniform albedo with dark disks (albedo ramps linearly over
// 10 cm at the rim, so Albedo stays continuous): point-like features whose
// image centroids are the disks' centres.
class DiskSurface : public PlaneSurface {
 public:
  DiskSurface(Bounds2d bounds, std::vector<Eigen::Vector2d> centres, double radius)
      : PlaneSurface(bounds), centres_(std::move(centres)), radius_(radius) {}
  double Albedo(double x, double y) const override {
    double a = kBackground;
    for (const Eigen::Vector2d& c : centres_) {
      const double d = (Eigen::Vector2d(x, y) - c).norm();
      const double inside = std::clamp((radius_ + 0.05 - d) / 0.1, 0.0, 1.0);
      a = std::min(a, kBackground + inside * (kDisk - kBackground));
    }
    return a;
  }
  static constexpr double kBackground = 0.5, kDisk = 0.05;

 private:
  std::vector<Eigen::Vector2d> centres_;
  double radius_;
};

// Smooth analytic relief with a closed-form height everywhere.
class WavySurface : public Surface {
 public:
  explicit WavySurface(Bounds2d bounds) : bounds_(bounds) {}
  Bounds2d bounds() const override { return bounds_; }
  double Height(double x, double y) const override {
    const double sx = std::sin(2 * std::numbers::pi * x / 37.0), cy = std::cos(2 * std::numbers::pi * y / 23.0);
    return 2.0 * sx * cy + 0.03 * x - 0.01 * y;
  }
  double SmoothHeight(double x, double y) const override { return Height(x, y); }
  Eigen::Vector2d SmoothGradient(double x, double y) const override {
    const double ax = 2 * std::numbers::pi * x / 37.0, ay = 2 * std::numbers::pi * y / 23.0;
    return {2.0 * (2 * std::numbers::pi / 37.0) * std::cos(ax) * std::cos(ay) + 0.03,
            -2.0 * (2 * std::numbers::pi / 23.0) * std::sin(ax) * std::sin(ay) - 0.01};
  }
  double Albedo(double, double) const override { return 0.3; }

 private:
  Bounds2d bounds_;
};

// A flat plane with a 2 m Gaussian hill at the origin; uniform albedo.
class HillSurface : public PlaneSurface {
 public:
  explicit HillSurface(Bounds2d bounds) : PlaneSurface(bounds) {}
  double Height(double x, double y) const override { return 2.0 * std::exp(-(x * x + y * y) / (2 * 0.6 * 0.6)); }
  double SmoothHeight(double x, double y) const override { return Height(x, y); }
  double Albedo(double, double) const override { return 0.4; }
  Eigen::Vector3d Normal(double x, double y) const override { return Surface::Normal(x, y); }
};

OrbitalOptions TestOptions() {
  OrbitalOptions o;
  o.margin_m = 2.0;
  o.misregistration_shift_east_m = 3.2;
  o.misregistration_shift_north_m = -1.7;
  o.misregistration_rotation_deg = 0.8;
  // Large enough to matter over a 60 m scene: up to ~1 m at its corners.
  o.misregistration_quadratic_east_per_m = {4e-4, -3e-4, 6e-4};
  o.misregistration_quadratic_north_per_m = {-2e-4, 5e-4, 3e-4};
  o.random_seed = 7;
  return o;
}

Misregistration ZeroMisregistration() { return {}; }

// Intensity-weighted centroid of the darkening below `background` in a
// window of `half` pixels around the continuous GDAL pixel `around`; GDAL
// corner convention (pixel (i, j) has its centre at (i + 0.5, j + 0.5)).
Eigen::Vector2d DarkCentroid(const cv::Mat& img, const Eigen::Vector2d& around, int half, double background) {
  const int ci = static_cast<int>(std::floor(around.x())), cj = static_cast<int>(std::floor(around.y()));
  double sw = 0.0, sx = 0.0, sy = 0.0;
  for (int j = std::max(0, cj - half); j <= std::min(img.rows - 1, cj + half); ++j) {
    for (int i = std::max(0, ci - half); i <= std::min(img.cols - 1, ci + half); ++i) {
      const double w = std::max(0.0, background - img.at<uint8_t>(j, i));
      sw += w;
      sx += w * (i + 0.5);
      sy += w * (j + 0.5);
    }
  }
  return sw > 0 ? Eigen::Vector2d(sx / sw, sy / sw) : Eigen::Vector2d::Constant(NAN);
}

double MedianValid(const cv::Mat& img) {
  std::vector<uint8_t> v;
  for (int j = 0; j < img.rows; ++j) {
    for (int i = 0; i < img.cols; ++i) {
      if (img.at<uint8_t>(j, i) != 0) v.push_back(img.at<uint8_t>(j, i));
    }
  }
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Bilinear DTM value at a continuous GDAL pixel position.
double Bilinear(const cv::Mat& dtm, const Eigen::Vector2d& px) {
  const double x = px.x() - 0.5, y = px.y() - 0.5;  // to pixel-centre coordinates
  const int i = static_cast<int>(std::floor(x)), j = static_cast<int>(std::floor(y));
  const double fx = x - i, fy = y - j;
  auto at = [&](int jj, int ii) { return static_cast<double>(dtm.at<float>(jj, ii)); };
  return (1 - fy) * ((1 - fx) * at(j, i) + fx * at(j, i + 1)) + fy * ((1 - fx) * at(j + 1, i) + fx * at(j + 1, i + 1));
}

using testing::RunCommand;

// ---------------------------------------------------------------------------

TEST(OrbitalTest, MisregistrationDirectionAndInverse) {
  Misregistration m;
  m.center_m = {10.0, -5.0};
  m.shift_m = {3.0, -2.0};
  // Pure shift: the ground at p is shown at p + s.
  EXPECT_EQ(m.MisregisteredFromTrue({0.0, 0.0}), Eigen::Vector2d(3.0, -2.0));
  // Rotation about the centre, counter-clockwise: 90° takes east to north.
  m.shift_m.setZero();
  m.rotation_deg = 90.0;
  const Eigen::Vector2d r = m.MisregisteredFromTrue({11.0, -5.0});
  EXPECT_NEAR(r.x(), 10.0, 1e-12);
  EXPECT_NEAR(r.y(), -4.0, 1e-12);
  // Quadratic terms: u = (2, 1) adds (a0 4 + a1 2 + a2 1, b0 4 + b1 2 + b2 1).
  m.rotation_deg = 0.0;
  m.quadratic_east_per_m = {1e-3, 2e-3, 3e-3};
  m.quadratic_north_per_m = {-1e-3, 0.0, 5e-3};
  const Eigen::Vector2d q = m.MisregisteredFromTrue({12.0, -4.0});
  EXPECT_NEAR(q.x(), 12.0 + 0.004 + 0.004 + 0.003, 1e-12);
  EXPECT_NEAR(q.y(), -4.0 - 0.004 + 0.005, 1e-12);

  // T⁻¹(T(p)) = p with every term at once.
  m.shift_m = {3.2, -1.7};
  m.rotation_deg = 0.8;
  m.quadratic_east_per_m = {4e-4, -3e-4, 6e-4};
  m.quadratic_north_per_m = {-2e-4, 5e-4, 3e-4};
  for (double x : {-200.0, -31.0, 0.0, 10.0, 57.5, 210.0}) {
    for (double y : {-40.0, -3.0, 0.0, 12.0, 40.0}) {
      const std::optional<Eigen::Vector2d> back = m.TrueFromMisregistered(m.MisregisteredFromTrue({x, y}));
      ASSERT_TRUE(back.has_value());
      EXPECT_NEAR(back->x(), x, 1e-8);
      EXPECT_NEAR(back->y(), y, 1e-8);
    }
  }
  EXPECT_FALSE(m.IsIdentity());
  EXPECT_TRUE(ZeroMisregistration().IsIdentity());
}

TEST(OrbitalTest, TruthPlacesTheSiteAndSnapsTheGrids) {
  OrbitalOptions o;
  o.misregistration_shift_east_m = o.misregistration_shift_north_m = o.misregistration_rotation_deg = 0.0;
  const OrbitalTruth t = MakeOrbitalTruth(Bounds2d{-210, 210, -40, 40}, o);
  // The site origin is at the given latitude/longitude.
  const LatLon origin = t.LatLonFromSite({0.0, 0.0});
  EXPECT_NEAR(origin.lat_deg, o.site_latitude_deg, 1e-9);
  EXPECT_NEAR(origin.lon_deg, o.site_longitude_deg, 1e-9);
  EXPECT_NEAR(t.site_origin_in_map.x(), 0.0, 1e-6);  // on the central meridian
  EXPECT_NEAR(t.site_origin_in_map.y(), kMarsSphereRadiusM * o.site_latitude_deg * std::numbers::pi / 180.0, 1e-6);
  // 1 km north of the site is 1000 / R radians of latitude further north.
  EXPECT_NEAR(t.LatLonFromSite({0.0, 1000.0}).lat_deg - o.site_latitude_deg,
              1000.0 / kMarsSphereRadiusM * 180 / std::numbers::pi, 1e-9);
  const Eigen::Vector2d back = t.SiteFromLatLon(t.LatLonFromSite({123.0, -45.0}));
  EXPECT_NEAR(back.x(), 123.0, 1e-6);
  EXPECT_NEAR(back.y(), -45.0, 1e-6);

  // 420 m x 80 m + 10 m margins at 0.25 m and 1 m, snapped to whole pixels.
  EXPECT_GE(t.ori.width, 1760);
  EXPECT_LE(t.ori.width, 1761);
  EXPECT_GE(t.ori.height, 400);
  EXPECT_LE(t.ori.height, 401);
  EXPECT_GE(t.dtm.width, 440);
  EXPECT_LE(t.dtm.width, 441);
  for (const OrbitalGrid* g : {&t.ori, &t.dtm}) {
    EXPECT_EQ(std::fmod(g->geotransform[0], g->pixel_size_m), 0.0);
    EXPECT_EQ(std::fmod(g->geotransform[3], g->pixel_size_m), 0.0);
    EXPECT_EQ(g->geotransform[1], g->pixel_size_m);
    EXPECT_EQ(g->geotransform[5], -g->pixel_size_m);
  }
  // With no misregistration a site point is at its own map position.
  const Eigen::Vector2d px = t.PixelOfTrueSite(OrbitalProduct::kOri, {12.3, -4.5});
  const Eigen::Vector2d map = PixelToMap(t.ori.geotransform, px.x(), px.y());
  EXPECT_NEAR(map.x() - t.site_origin_in_map.x(), 12.3, 1e-9);
  EXPECT_NEAR(map.y() - t.site_origin_in_map.y(), -4.5, 1e-9);
}

TEST(OrbitalTest, DarkDisksAppearWhereTheTruthPredicts) {
  const std::vector<Eigen::Vector2d> disks = {{-22, -9}, {0, 0}, {14.5, 9.25}, {24, -11}, {-25, 11}};
  const DiskSurface surface(Bounds2d{-30, 30, -15, 15}, disks, 0.75);
  const OrbitalOptions o = TestOptions();  // noise on (1.5 DN)
  const OrbitalTruth truth = MakeOrbitalTruth(surface.bounds(), o);
  const GeoRaster ori = RenderOrthoimage(surface, o);
  ASSERT_EQ(ori.data.type(), CV_8UC1);
  ASSERT_EQ(ori.data.cols, truth.ori.width);
  ASSERT_EQ(ori.geotransform, truth.ori.geotransform);
  const double background = MedianValid(ori.data);
  // Flat ground: albedo × (ambient + (1 - ambient) sin(elevation)) × gain.
  const double sun_sine = std::sin(o.sun_elevation_deg * std::numbers::pi / 180);
  EXPECT_NEAR(background, o.ori_gain_dn * 0.5 * (o.ambient + (1 - o.ambient) * sun_sine), 1.0);
  for (const Eigen::Vector2d& d : disks) {
    const Eigen::Vector2d predicted = truth.PixelOfTrueSite(OrbitalProduct::kOri, d);
    const Eigen::Vector2d found = DarkCentroid(ori.data, predicted, 6, background - 4.0);
    // 0.25 px: a half-pixel slip between corner and centre conventions fails.
    EXPECT_LT((found - predicted).norm(), 0.25) << "disk at " << d.transpose() << ": predicted "
                                               << predicted.transpose() << ", found " << found.transpose();
    // ... and far from where it would be without the misregistration.
    const Eigen::Vector2d naive_map = truth.MapFromSite(d);
    const Eigen::Vector2d naive = MapToPixel(truth.ori.geotransform, naive_map.x(), naive_map.y());
    EXPECT_GT((naive - predicted).norm(), 10.0);
    // The pixel shows the true ground under it.
    const std::optional<Eigen::Vector2d> shown = truth.TrueSiteOfPixel(OrbitalProduct::kOri, found.x(), found.y());
    ASSERT_TRUE(shown.has_value());
    EXPECT_LT((*shown - d).norm(), 0.5 * o.ori_pixel_size_m);
  }
}

TEST(OrbitalTest, ZeroMisregistrationIsTheIdentity) {
  const std::vector<Eigen::Vector2d> disks = {{-7.3, 2.1}, {5.6, -3.9}};
  const DiskSurface surface(Bounds2d{-12, 12, -8, 8}, disks, 0.6);
  OrbitalOptions o = TestOptions();
  o.misregistration_shift_east_m = o.misregistration_shift_north_m = o.misregistration_rotation_deg = 0.0;
  o.misregistration_quadratic_east_per_m = o.misregistration_quadratic_north_per_m = {0.0, 0.0, 0.0};
  const OrbitalTruth truth = MakeOrbitalTruth(surface.bounds(), o);
  EXPECT_TRUE(truth.misregistration.IsIdentity());
  const GeoRaster ori = RenderOrthoimage(surface, o);
  const double background = MedianValid(ori.data);
  for (const Eigen::Vector2d& d : disks) {
    const Eigen::Vector2d map = truth.MapFromSite(d);
    const Eigen::Vector2d expected = MapToPixel(ori.geotransform, map.x(), map.y());
    EXPECT_EQ(truth.PixelOfTrueSite(OrbitalProduct::kOri, d), expected);
    EXPECT_LT((DarkCentroid(ori.data, expected, 5, background - 4.0) - expected).norm(), 0.25);
  }
  const std::optional<Eigen::Vector2d> p = truth.TrueSiteOfPixel(OrbitalProduct::kDtm, 3.5, 4.5);
  ASSERT_TRUE(p.has_value());
  EXPECT_EQ(*p, truth.SiteFromMap(PixelToMap(truth.dtm.geotransform, 3.5, 4.5)));
}

TEST(OrbitalTest, DtmIsTheAreaAveragedHeightAtTheMisregisteredLocation) {
  const WavySurface surface(Bounds2d{-30, 30, -15, 15});
  OrbitalOptions o = TestOptions();
  o.dtm_noise_m = 0.0;
  const OrbitalTruth truth = MakeOrbitalTruth(surface.bounds(), o);
  const GeoRaster dtm = RenderDtm(surface, o);
  ASSERT_EQ(dtm.data.type(), CV_32FC1);
  ASSERT_EQ(dtm.nodata, static_cast<double>(kDtmNoData));

  // Every pixel: the surface under its centre, through T⁻¹. The box average
  // differs from the centre value by at most ½ A (kx² + ky²) σ², σ² <= 1/12 m²
  // the samples' second moment over a 1 m cell (< 1 cm here); Float32 at
  // -4500 m resolves 0.5 mm.
  const double kx = 2 * std::numbers::pi / 37.0, ky = 2 * std::numbers::pi / 23.0;
  const double bound = 0.5 * 2.0 * (kx * kx + ky * ky) / 12.0 + 1e-3;
  int valid = 0, nodata = 0;
  double worst = 0.0;
  for (int j = 0; j < dtm.data.rows; ++j) {
    for (int i = 0; i < dtm.data.cols; ++i) {
      const float v = dtm.data.at<float>(j, i);
      const std::optional<Eigen::Vector2d> p = truth.TrueSiteOfPixel(OrbitalProduct::kDtm, i + 0.5, j + 0.5);
      ASSERT_TRUE(p.has_value());
      if (v == kDtmNoData) {
        ++nodata;
        continue;
      }
      ++valid;
      worst = std::max(worst, std::abs(v - (o.site_elevation_m + surface.Height(p->x(), p->y()))));
    }
  }
  EXPECT_LT(worst, bound);
  EXPECT_GT(valid, 58 * 28);
  EXPECT_GT(nodata, 0) << "the margin beyond the surface's bounds is nodata";

  // Known ground points, read where the truth says they appear.
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(0, 0), Eigen::Vector2d(-20.5, 7.25), Eigen::Vector2d(18, -9)}) {
    const double expected = o.site_elevation_m + surface.Height(p.x(), p.y());
    // Bilinear interpolation adds up to |∂²z| h² / 8 per axis (h = 1 m).
    EXPECT_NEAR(Bilinear(dtm.data, truth.PixelOfTrueSite(OrbitalProduct::kDtm, p)), expected,
                bound + 2.0 * (kx * kx + ky * ky) / 8.0);
    // Read without the misregistration, the height is wrong by decimetres.
    const Eigen::Vector2d naive_map = truth.MapFromSite(p);
    EXPECT_GT(std::abs(Bilinear(dtm.data, MapToPixel(dtm.geotransform, naive_map.x(), naive_map.y())) - expected), 0.1);
  }
}

TEST(OrbitalTest, DtmOfAPlaneIsExact) {
  // The box average of a plane is its value at the footprint centre, and the
  // affine part of T⁻¹ keeps centres: exact up to Float32.
  const PlaneSurface plane(Bounds2d{-20, 20, -10, 10}, 0.1, 0.05, -0.02);
  OrbitalOptions o = TestOptions();
  o.misregistration_quadratic_east_per_m = o.misregistration_quadratic_north_per_m = {0.0, 0.0, 0.0};
  o.dtm_noise_m = 0.0;
  o.site_elevation_m = 0.0;
  const OrbitalTruth truth = MakeOrbitalTruth(plane.bounds(), o);
  const GeoRaster dtm = RenderDtm(plane, o);
  int valid = 0;
  for (int j = 0; j < dtm.data.rows; ++j) {
    for (int i = 0; i < dtm.data.cols; ++i) {
      if (dtm.data.at<float>(j, i) == kDtmNoData) continue;
      ++valid;
      const Eigen::Vector2d p = *truth.TrueSiteOfPixel(OrbitalProduct::kDtm, i + 0.5, j + 0.5);
      ASSERT_NEAR(dtm.data.at<float>(j, i), plane.Height(p.x(), p.y()), 2e-6) << i << "," << j;
    }
  }
  EXPECT_GT(valid, 38 * 18);
}

TEST(OrbitalTest, CastShadowsFallAwayFromTheSun) {
  const HillSurface hill(Bounds2d{-8, 8, -6, 6});
  OrbitalOptions o = TestOptions();
  o.margin_m = 1.0;
  o.ori_noise_dn = 0.0;
  o.sun_elevation_deg = 30.0;
  o.sun_azimuth_deg = 90.0;  // the sun in the east: shadows fall west
  const OrbitalTruth truth = MakeOrbitalTruth(hill.bounds(), o);
  const GeoRaster ori = RenderOrthoimage(hill, o);
  auto dn_at = [&](const GeoRaster& img, double x, double y) {
    const Eigen::Vector2d px = truth.PixelOfTrueSite(OrbitalProduct::kOri, {x, y});
    return static_cast<double>(img.data.at<uint8_t>(static_cast<int>(px.y()), static_cast<int>(px.x())));
  };
  const double shadow_dn = o.ori_gain_dn * 0.4 * o.ambient;                           // ≈ 24
  const double lit_dn = o.ori_gain_dn * 0.4 * (o.ambient + (1 - o.ambient) * 0.5);  // ≈ 92
  // The hill (2 m, top flat within 0.3 m of the axis) shades the ground up to
  // ~3 m west of its top at 30° elevation; east and north of it is lit.
  EXPECT_NEAR(dn_at(ori, -2.0, 0.0), shadow_dn, 2.0);
  EXPECT_NEAR(dn_at(ori, -2.8, 0.0), shadow_dn, 2.0);
  EXPECT_NEAR(dn_at(ori, -5.0, 0.0), lit_dn, 2.0);
  EXPECT_NEAR(dn_at(ori, 3.0, 0.0), lit_dn, 2.0);
  EXPECT_NEAR(dn_at(ori, -2.0, 3.0), lit_dn, 2.0);

  o.cast_shadows = false;
  const GeoRaster no_shadows = RenderOrthoimage(hill, o);
  EXPECT_NEAR(dn_at(no_shadows, -2.8, 0.0), lit_dn, 2.0);
}

TEST(OrbitalTest, DeterministicForEveryThreadCount) {
  const PlaneSurface surface(Bounds2d{-15, 15, -6, 6});
  OrbitalOptions o = TestOptions();
  o.num_threads = 1;
  const GeoRaster a = RenderOrthoimage(surface, o), da = RenderDtm(surface, o);
  o.num_threads = 2;
  const GeoRaster b = RenderOrthoimage(surface, o), db = RenderDtm(surface, o);
  EXPECT_EQ(cv::norm(a.data, b.data, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(da.data, db.data, cv::NORM_INF), 0.0);
  o.random_seed = 8;
  EXPECT_GT(cv::norm(a.data, RenderOrthoimage(surface, o).data, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(da.data, RenderDtm(surface, o).data, cv::NORM_INF), 0.0);
}

TEST(OrbitalTest, WritesProductsThatGdalinfoReads) {
  const PlaneSurface surface(Bounds2d{-20, 20, -8, 8}, 0.0, 0.01, 0.0);
  const OrbitalOptions o = TestOptions();
  TempDir dir;
  const OrbitalTruth truth = WriteOrbitalProducts(dir.path(), surface, o);
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir / "orbital")) files.push_back(e.path().filename());
  std::sort(files.begin(), files.end());
  EXPECT_EQ(files, (std::vector<std::string>{"dtm.tif", "misregistration.json", "ori.tif"}));

  // Read back: identical to a fresh render, with the Mars CRS.
  const GeoRaster ori = ReadGeoTiff(dir / "orbital/ori.tif"), dtm = ReadGeoTiff(dir / "orbital/dtm.tif");
  EXPECT_EQ(cv::norm(ori.data, RenderOrthoimage(surface, o).data, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(dtm.data, RenderDtm(surface, o).data, cv::NORM_INF), 0.0);
  EXPECT_TRUE(SameCrs(ori.crs_wkt, MarsEquirectangularWkt(o.site_latitude_deg, o.site_longitude_deg)));
  EXPECT_EQ(ori.geotransform, truth.ori.geotransform);
  EXPECT_EQ(dtm.geotransform, truth.dtm.geotransform);
  EXPECT_EQ(ori.metadata.at("TRAVERSE_PRODUCT"), "ORI");
  EXPECT_EQ(dtm.metadata.at("TRAVERSE_PRODUCT"), "DTM");

  // The JSON truth reads back to the same mapping.
  const OrbitalTruth back = ReadOrbitalTruth(dir / "orbital/misregistration.json");
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(0, 0), Eigen::Vector2d(-17.25, 6.5)}) {
    EXPECT_EQ(back.PixelOfTrueSite(OrbitalProduct::kOri, p), truth.PixelOfTrueSite(OrbitalProduct::kOri, p));
    EXPECT_EQ(back.PixelOfTrueSite(OrbitalProduct::kDtm, p), truth.PixelOfTrueSite(OrbitalProduct::kDtm, p));
  }
  EXPECT_TRUE(SameCrs(back.crs_wkt, truth.crs_wkt));
  // Its checkpoints follow the documented formula.
  const nlohmann::json j = ReadJsonFile(dir / "orbital/misregistration.json");
  for (const nlohmann::json& c : j.at("checkpoints")) {
    const Eigen::Vector2d p(c.at("site_true_m")[0].get<double>(), c.at("site_true_m")[1].get<double>());
    const Eigen::Vector2d ori_px = truth.PixelOfTrueSite(OrbitalProduct::kOri, p);
    EXPECT_EQ(c.at("ori_pixel")[0].get<double>(), ori_px.x());
    EXPECT_EQ(c.at("ori_pixel")[1].get<double>(), ori_px.y());
  }

  // An independent reader: the gdalinfo program, CRS from the GeoKeys only.
  if (std::system("command -v gdalinfo >/dev/null 2>&1") != 0) GTEST_SKIP() << "gdalinfo not on PATH";
  const std::string ori_info = RunCommand("gdalinfo -nomd '" + (dir / "orbital/ori.tif").string() + "'");
  EXPECT_THAT(ori_info, HasSubstr("3396190,0"));
  EXPECT_THAT(ori_info, HasSubstr("METHOD[\"Equidistant Cylindrical\""));
  EXPECT_THAT(ori_info, HasSubstr("PARAMETER[\"Latitude of 1st standard parallel\",-4.5895"));
  EXPECT_THAT(ori_info, HasSubstr("Pixel Size = (0.250000000000000,-0.250000000000000)"));
  EXPECT_THAT(ori_info, HasSubstr("Type=Byte"));
  EXPECT_THAT(ori_info, HasSubstr("NoData Value=0"));
  const std::string dtm_info = RunCommand("gdalinfo -nomd '" + (dir / "orbital/dtm.tif").string() + "'");
  EXPECT_THAT(dtm_info, HasSubstr("3396190,0"));
  EXPECT_THAT(dtm_info, HasSubstr("Pixel Size = (1.000000000000000,-1.000000000000000)"));
  EXPECT_THAT(dtm_info, HasSubstr("Type=Float32"));
  EXPECT_THAT(dtm_info, HasSubstr("NoData Value=-32767"));
  // gdalinfo's corner coordinates put the products at Gale (137°E, 4°S).
  EXPECT_THAT(ori_info, HasSubstr("137d26'"));
  EXPECT_THAT(ori_info, HasSubstr("4d35'"));
}

TEST(OrbitalTest, RejectsBadOptionsAndTruthFiles) {
  OrbitalOptions o;
  o.sun_elevation_deg = 0.0;
  EXPECT_THAT(ErrorMessage([&] { o.Check(); }),
              HasSubstr("OrbitalOptions: sun_elevation_deg: expected an elevation in [1, 90]"));
  o = OrbitalOptions();
  o.ori_supersampling = 0;
  EXPECT_THAT(ErrorMessage([&] { o.Check(); }), HasSubstr("OrbitalOptions: ori_supersampling"));
  o = OrbitalOptions();
  o.site_latitude_deg = 95.0;
  EXPECT_THAT(ErrorMessage([&] { o.Check(); }), HasSubstr("OrbitalOptions: site_latitude_deg"));
  o = OrbitalOptions();
  o.misregistration_quadratic_east_per_m = {0.05, 0.0, 0.0};  // folds the map over within 10 m
  EXPECT_THAT(ErrorMessage([&] { MakeOrbitalTruth(Bounds2d{-50, 50, -20, 20}, o); }),
              HasSubstr("invertible over the products"));

  {  // Bound to the command line, the same errors name the flags.
    CLI::App app;
    OrbitalOptions bound;
    OptionsBinder binder(&app);
    bound.Bind(binder);
    bound.sun_elevation_deg = 0.0;
    EXPECT_THAT(ErrorMessage([&] { bound.Check(); }),
                HasSubstr("--orbital-sun-elevation: expected an elevation in [1, 90]"));
    bound = OrbitalOptions();
    bound.misregistration_quadratic_east_per_m = {0.05, 0.0, 0.0};
    EXPECT_THAT(ErrorMessage([&] {
                  MakeOrbitalTruth(Bounds2d{-50, 50, -20, 20}, bound);
                }),
                HasSubstr("--orbital-quadratic-east"));
  }

  TempDir dir;
  ::traverse::testing::WriteText(dir / "m.json", R"({"format": "traverse.orbital_misregistration", "version": 1,
      "site": {"latitude_deg": 1, "longitude_deg": 2, "elevation_m": 0, "origin_in_map_m": [0]}})");
  EXPECT_THAT(ErrorMessage([&] { ReadOrbitalTruth(dir / "m.json"); }),
              HasSubstr("m.json: site.origin_in_map_m: expected"));
  ::traverse::testing::WriteText(dir / "n.json", R"({"format": "something else", "version": 1})");
  EXPECT_THAT(ErrorMessage([&] { ReadOrbitalTruth(dir / "n.json"); }), HasSubstr("n.json: format: expected"));
}

TEST(OrbitalTest, RendersAHiriseScaleScene) {
  // The size of a simulated traverse scene: 420 m x 80 m at 0.25 m. Timing is
  // printed (benchmarks belong in bench/), not asserted.
  const PlaneSurface surface(Bounds2d{-210, 210, -40, 40});
  const OrbitalOptions o;
  const auto start = std::chrono::steady_clock::now();
  const GeoRaster ori = RenderOrthoimage(surface, o);
  const auto mid = std::chrono::steady_clock::now();
  const GeoRaster dtm = RenderDtm(surface, o);
  const auto end = std::chrono::steady_clock::now();
  EXPECT_GE(ori.data.cols, 1680 + 2 * 40);
  EXPECT_GE(ori.data.rows, 320 + 2 * 40);
  EXPECT_GE(dtm.data.cols, 420 + 2 * 10);
  const double ori_s = std::chrono::duration<double>(mid - start).count();
  const double dtm_s = std::chrono::duration<double>(end - mid).count();
  std::printf("[ orbital  ] ORI %d x %d (%d samples/px) in %.2f s, DTM %d x %d in %.2f s, %d threads\n",
              ori.data.cols, ori.data.rows, o.ori_supersampling * o.ori_supersampling, ori_s, dtm.data.cols,
              dtm.data.rows, dtm_s, ResolveThreadCount(o.num_threads));
  RecordProperty("ori_seconds", std::to_string(ori_s));
  RecordProperty("dtm_seconds", std::to_string(dtm_s));
}

}  // namespace
}  // namespace traverse::sim
