#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "traverse/camera/cahvor.h"
#include "traverse/camera/pinhole.h"
#include "traverse/camera/stereo_rig.h"
#include "traverse/geometry/se3.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDegree = std::numbers::pi / 180.0;

// ------------------------------------------------------------------ models

PinholeCamera IdealPinhole() { return PinholeCamera(500.0, 500.0, 319.5, 239.5, 640, 480); }

// A realistic wide-angle lens: 65° × 51° field of view, 12 % barrel
// distortion at the corners.
PinholeCamera DistortedPinhole() {
  return PinholeCamera(500.0, 500.0, 319.5, 239.5, 640, 480,
                       {.k1 = -0.28, .k2 = 0.07, .p1 = 1e-4, .p2 = -2e-4, .k3 = 0.0});
}

// MSL Navcam, image NLB_516721703EDR_F0540992CCAM15900M1:
// MODEL_COMPONENT_1..6 of /work/shared/data/msl_navcam/*.LBL, in the
// ROVER_NAV_FRAME. The PDS label reader (io/) is tested against the file.
CahvorParams NavcamParams() {
  CahvorParams p;
  p.type = CahvorType::kCahvor;
  p.c = {1.01824, 0.66285, -1.84556};
  p.a = {-0.00209933, 0.687818, 0.725869};
  p.h = {-1225.78, 346.188, 366.946};
  p.v = {0.102318, -543.602, 1207.06};
  p.o = {-0.00209686, 0.687818, 0.725869};
  p.r = {0.0, 0.000118317, 0.0063923};
  return p;
}
CahvorCamera Navcam() { return CahvorCamera(NavcamParams(), 1024, 1024); }

// A body-mounted camera in the MSL rover nav frame (x forward, y right, z
// down), looking forward and 40° down.
Rigid3d DownLookingPose() {
  const double c = std::cos(40.0 * kDegree);
  const double s = std::sin(40.0 * kDegree);
  Matrix3d rover_from_camera;
  rover_from_camera.col(0) = Vector3d(0.0, 1.0, 0.0);  // right
  rover_from_camera.col(1) = Vector3d(-s, 0.0, c);     // down
  rover_from_camera.col(2) = Vector3d(c, 0.0, s);      // forward
  return Rigid3d(rover_from_camera, Vector3d(1.05, 0.09, -0.78));
}

CahvorParams NarrowCahvParams() {
  return CahvFromPinhole(PinholeCamera(1200.0, 1210.0, 511.3, 508.7, 1024, 1024), DownLookingPose());
}

// Hazcam-like wide-angle model: f = 480 px on 1024 × 1024, O 2 mrad off A,
// strong barrel distortion; pupil terms and linearity for CAHVORE.
CahvorParams HazcamParams(CahvorType type, double linearity) {
  CahvorParams p = CahvFromPinhole(PinholeCamera(480.0, 480.0, 511.5, 511.5, 1024, 1024), DownLookingPose());
  p.type = type;
  p.o = ExpSO3(Vector3d(0.002, -0.001, 0.0)) * p.a;
  p.r = {-1e-4, -0.1, 0.02};
  if (type == CahvorType::kCahvore) {
    p.e = {0.003, 0.01, -0.02};
    p.linearity = linearity;
  }
  return p;
}

// Every model behind one interface, so each invariant is written once.
struct Model {
  int width = 0;
  int height = 0;
  int pixel_step = 1;  // spacing of the round-trip grid
  std::function<std::optional<Vector2d>(const Vector3d&)> project;
  std::function<Matrix2x3d(const Vector3d&)> jacobian;
  std::function<CameraRay(const Vector2d&)> unproject;
};

Model Wrap(const PinholeCamera& cam, int pixel_step) {
  return {cam.width(), cam.height(), pixel_step, [cam](const Vector3d& p) { return cam.Project(p); },
          [cam](const Vector3d& p) { return cam.ProjectionJacobian(p); },
          [cam](const Vector2d& px) { return CameraRay{Vector3d::Zero(), cam.Unproject(px).normalized()}; }};
}

Model Wrap(const CahvorCamera& cam, int pixel_step) {
  return {cam.width(), cam.height(), pixel_step, [cam](const Vector3d& p) { return cam.Project(p); },
          [cam](const Vector3d& p) { return cam.ProjectionJacobian(p); },
          [cam](const Vector2d& px) { return cam.Unproject(px); }};
}

struct ModelCase {
  std::string name;
  std::function<Model()> make;
};
void PrintTo(const ModelCase& c, std::ostream* os) { *os << c.name; }

std::vector<ModelCase> AllModels() {
  const auto hazcam = [](CahvorType type, double linearity, int step) {
    return [=] { return Wrap(CahvorCamera(HazcamParams(type, linearity), 1024, 1024), step); };
  };
  return {
      {"PinholeIdeal", [] { return Wrap(IdealPinhole(), 1); }},
      {"PinholeBrownConrady", [] { return Wrap(DistortedPinhole(), 1); }},
      {"Cahv", [] { return Wrap(CahvorCamera(NarrowCahvParams(), 1024, 1024), 1); }},
      {"CahvorMslNavcam", [] { return Wrap(Navcam(), 1); }},
      {"CahvorWide", hazcam(CahvorType::kCahvor, 1.0, 2)},
      {"CahvorePerspective", hazcam(CahvorType::kCahvore, 1.0, 2)},
      {"CahvoreFisheye", hazcam(CahvorType::kCahvore, 0.0, 2)},
      {"CahvoreGeneral", hazcam(CahvorType::kCahvore, 0.5, 2)},
  };
}

// Pixel coordinates every `step` pixels, plus the last pixel and both image edges.
std::vector<double> GridCoordinates(int size, int step) {
  std::vector<double> out{-0.5};
  for (int i = 0; i < size; i += step) out.push_back(i);
  if ((size - 1) % step != 0) out.push_back(size - 1);
  out.push_back(size - 0.5);
  return out;
}

class CameraModelTest : public ::testing::TestWithParam<ModelCase> {};

// Pixel -> ray -> points at 1, 5 and 50 m along it -> pixel, over the whole image.
TEST_P(CameraModelTest, ProjectUnprojectRoundTripOverWholeImage) {
  const Model m = GetParam().make();
  double max_error = 0.0;
  double max_direction_norm_error = 0.0;
  Vector2d worst(-1.0, -1.0);
  int64_t count = 0;
  for (const double y : GridCoordinates(m.height, m.pixel_step)) {
    for (const double x : GridCoordinates(m.width, m.pixel_step)) {
      const Vector2d pixel(x, y);
      const CameraRay ray = m.unproject(pixel);
      max_direction_norm_error = std::max(max_direction_norm_error, std::abs(ray.direction.norm() - 1.0));
      for (const double distance : {1.0, 5.0, 50.0}) {
        const std::optional<Vector2d> back = m.project(ray.PointAt(distance));
        const double error = back ? (*back - pixel).norm() : kInf;
        if (!(error <= max_error)) {
          max_error = error;
          worst = pixel;
        }
        ++count;
      }
    }
  }
  std::printf("[ %-19s ] round trip over %lld points: max error %.3g px\n", GetParam().name.c_str(),
              static_cast<long long>(count), max_error);
  RecordProperty("max_round_trip_error_px", std::to_string(max_error));
  EXPECT_LT(max_error, 1e-6) << "worst pixel " << worst.transpose();
  EXPECT_LT(max_direction_norm_error, 1e-12);
}

TEST_P(CameraModelTest, AnalyticJacobianMatchesCentralDifferences) {
  const Model m = GetParam().make();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, m.width - 1.0);
  std::uniform_real_distribution<double> v(0.0, m.height - 1.0);
  std::uniform_real_distribution<double> log_distance(std::log(0.5), std::log(50.0));
  double max_relative_error = 0.0;
  for (int i = 0; i < 500; ++i) {
    const double distance = std::exp(log_distance(rng));
    const Vector3d p = m.unproject(Vector2d(u(rng), v(rng))).PointAt(distance);
    const Matrix2x3d analytic = m.jacobian(p);
    Matrix2x3d numeric;
    const double h = 1e-5 * distance;
    for (int k = 0; k < 3; ++k) {
      const Vector3d dp = h * Vector3d::Unit(k);
      const std::optional<Vector2d> plus = m.project(p + dp);
      const std::optional<Vector2d> minus = m.project(p - dp);
      ASSERT_TRUE(plus && minus) << "point " << p.transpose();
      numeric.col(k) = (*plus - *minus) / (2.0 * h);
    }
    max_relative_error = std::max(max_relative_error, (analytic - numeric).norm() / analytic.norm());
  }
  std::printf("[ %-19s ] Jacobian vs central differences: max relative error %.3g\n", GetParam().name.c_str(),
              max_relative_error);
  EXPECT_LT(max_relative_error, 1e-6);
}

TEST_P(CameraModelTest, PointsBehindDoNotProject) {
  const Model m = GetParam().make();
  const CameraRay ray = m.unproject(Vector2d(m.width / 2.0, m.height / 2.0));
  EXPECT_FALSE(m.project(ray.PointAt(-3.0)).has_value());
}

INSTANTIATE_TEST_SUITE_P(AllModels, CameraModelTest, ::testing::ValuesIn(AllModels()),
                         [](const ::testing::TestParamInfo<ModelCase>& info) { return info.param.name; });

// ----------------------------------------------------------------- pinhole

std::vector<Vector3d> RandomPointsInView(const PinholeCamera& cam, int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, cam.width() - 0.5);
  std::uniform_real_distribution<double> v(-0.5, cam.height() - 0.5);
  std::uniform_real_distribution<double> depth(0.5, 30.0);
  std::vector<Vector3d> out;
  for (int i = 0; i < n; ++i) out.push_back(cam.Unproject(Vector2d(u(rng), v(rng))) * depth(rng));
  return out;
}

TEST(PinholeCameraTest, ProjectionMatchesOpenCv) {
  const PinholeCamera cam = DistortedPinhole();
  const std::vector<Vector3d> points = RandomPointsInView(cam, 200, 1);
  std::vector<cv::Point3d> object;
  for (const Vector3d& p : points) object.emplace_back(p.x(), p.y(), p.z());
  std::vector<cv::Point2d> image;
  cv::projectPoints(object, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cam.CvCameraMatrix(), cam.CvDistCoeffs(), image);
  for (size_t i = 0; i < points.size(); ++i) {
    const Vector2d px = cam.Project(points[i]).value();
    EXPECT_NEAR(px.x(), image[i].x, 1e-9);
    EXPECT_NEAR(px.y(), image[i].y, 1e-9);
  }
}

TEST(PinholeCameraTest, UndistortionMatchesOpenCv) {
  const PinholeCamera cam = DistortedPinhole();
  std::vector<cv::Point2d> pixels;
  for (int v = 0; v < cam.height(); v += 37) {
    for (int u = 0; u < cam.width(); u += 41) pixels.emplace_back(u, v);
  }
  pixels.emplace_back(-0.5, -0.5);  // the corner, where the distortion is largest
  std::vector<cv::Point2d> normalised;
  cv::undistortPoints(pixels, normalised, cam.CvCameraMatrix(), cam.CvDistCoeffs(), cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT, 500, 0.0));
  for (size_t i = 0; i < pixels.size(); ++i) {
    const Vector3d ray = cam.Unproject(Vector2d(pixels[i].x, pixels[i].y));
    EXPECT_NEAR(ray.x(), normalised[i].x, 1e-10);
    EXPECT_NEAR(ray.y(), normalised[i].y, 1e-10);
    EXPECT_EQ(ray.z(), 1.0);
  }
}

TEST(PinholeCameraTest, DistortionJacobianMatchesCentralDifferences) {
  const PinholeCamera cam = DistortedPinhole();
  for (const Vector2d& x : {Vector2d(0.0, 0.0), Vector2d(0.3, -0.2), Vector2d(-0.8, 0.6)}) {
    Eigen::Matrix2d analytic;
    cam.Distort(x, &analytic);
    const double h = 1e-6;
    for (int k = 0; k < 2; ++k) {
      const Vector2d d = h * Vector2d::Unit(k);
      const Vector2d numeric = (cam.Distort(x + d) - cam.Distort(x - d)) / (2.0 * h);
      EXPECT_LT((analytic.col(k) - numeric).norm(), 1e-9);
    }
  }
}

TEST(PinholeCameraTest, RejectsPointsBehindAndBeyondTheDistortionFold) {
  // Radial map r (1 - 0.5 r²) peaks at r² = 1 / 1.5.
  const PinholeCamera cam(500.0, 500.0, 319.5, 239.5, 640, 480, {.k1 = -0.5});
  EXPECT_NEAR(cam.max_undistorted_radius(), std::sqrt(1.0 / 1.5), 1e-12);
  EXPECT_TRUE(cam.Project(Vector3d(0.8, 0.0, 1.0)).has_value());
  EXPECT_FALSE(cam.Project(Vector3d(0.9, 0.0, 1.0)).has_value());
  EXPECT_FALSE(cam.Project(Vector3d(0.0, 0.0, 0.0)).has_value());
  EXPECT_FALSE(cam.Project(Vector3d(0.1, 0.1, -1.0)).has_value());
  EXPECT_TRUE(std::isinf(DistortedPinhole().max_undistorted_radius()));  // 1 - 0.84 s + 0.35 s² > 0
  EXPECT_TRUE(std::isinf(IdealPinhole().max_undistorted_radius()));
}

TEST(PinholeCameraTest, MatricesAndImageBounds) {
  const PinholeCamera cam = DistortedPinhole();
  const cv::Mat k = cam.CvCameraMatrix();
  const cv::Mat d = cam.CvDistCoeffs();
  ASSERT_EQ(k.type(), CV_64F);
  ASSERT_EQ(d.total(), 5u);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(k.at<double>(r, c), cam.K()(r, c));
  }
  EXPECT_EQ(d.at<double>(0), -0.28);
  EXPECT_EQ(d.at<double>(1), 0.07);
  EXPECT_EQ(d.at<double>(2), 1e-4);
  EXPECT_EQ(d.at<double>(3), -2e-4);
  EXPECT_EQ(d.at<double>(4), 0.0);
  EXPECT_TRUE(cam.InImage({-0.5, -0.5}));
  EXPECT_FALSE(cam.InImage({-0.51, 10.0}));
  EXPECT_FALSE(cam.InImage({639.5, 10.0}));
  EXPECT_TRUE(cam.InImage({639.49, 479.49}));
  EXPECT_TRUE(cam.InImage({10.0, 10.0}, 10.0));
  EXPECT_FALSE(cam.InImage({9.0, 10.0}, 10.0));
  EXPECT_FALSE(cam.InImage({std::nan(""), 10.0}));
}

Error CatchError(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e;
  }
  ADD_FAILURE() << "expected traverse::Error";
  return Error("", "", "");
}

TEST(PinholeCameraTest, BadParametersThrowNamingTheField) {
  const auto make = [](double fx, double fy, double cx, int width, int height, BrownConrady d = {}) {
    return [=] { PinholeCamera(fx, fy, cx, 240.0, width, height, d, "calib.yaml"); };
  };
  EXPECT_EQ(CatchError(make(0.0, 500, 320, 640, 480)).field(), "fx");
  EXPECT_EQ(CatchError(make(500, -1.0, 320, 640, 480)).field(), "fy");
  EXPECT_EQ(CatchError(make(std::nan(""), 500, 320, 640, 480)).field(), "fx");
  EXPECT_EQ(CatchError(make(500, 500, kInf, 640, 480)).field(), "cx");
  EXPECT_EQ(CatchError(make(500, 500, 320, 0, 480)).field(), "width");
  EXPECT_EQ(CatchError(make(500, 500, 320, 640, -2)).field(), "height");
  EXPECT_EQ(CatchError(make(500, 500, 320, 640, 480, {.p2 = std::nan("")})).field(), "p2");
  EXPECT_EQ(CatchError(make(0.0, 500, 320, 640, 480)).file(), "calib.yaml");
}

// ------------------------------------------------------------------- CAHVOR

TEST(CahvorCameraTest, NavcamOpticalAxisAndPrincipalPoint) {
  const CahvorParams p = NavcamParams();
  const CahvorCamera cam = Navcam();
  const Vector2d axis_pixel(p.o.dot(p.h) / p.o.dot(p.a), p.o.dot(p.v) / p.o.dot(p.a));
  const CahvLinearization lin = cam.Linearize();
  for (const double k : {0.5, 2.0, 10.0, 1000.0}) {
    // No distortion on O: exact up to rounding.
    EXPECT_LT((cam.Project(p.c + k * p.o).value() - axis_pixel).norm(), 1e-9) << k;
    // A is 3 µrad from O; the distortion there is ~1e-12 px.
    EXPECT_LT((cam.Project(p.c + k * p.a).value() - Vector2d(lin.hc, lin.vc)).norm(), 1e-6) << k;
  }
  // The label's |A| is 1 - 7.6e-6; C + k A projects to A·H / |A|², 0.004 px
  // from A·H. Linearize() uses the normalised A, so it agrees with Project().
  EXPECT_NEAR(lin.hc, p.a.dot(p.h) / p.a.squaredNorm(), 1e-9);
  // The Navcam model: f ≈ 1222 px, principal point near the centre.
  EXPECT_NEAR(lin.hs, 1222.0, 5.0);
  EXPECT_NEAR(lin.vs, 1222.0, 5.0);
  EXPECT_NEAR(lin.hc, 512.0, 10.0);
  EXPECT_NEAR(lin.vc, 512.0, 15.0);
  // Unprojecting the axis pixel gives O itself.
  EXPECT_LT((cam.Unproject(axis_pixel).direction - p.o.normalized()).norm(), 1e-12);
}

TEST(CahvorCameraTest, CahvoreWithoutPupilAtLinearityOneIsCahvor) {
  const CahvorParams cahvor = HazcamParams(CahvorType::kCahvor, 1.0);
  CahvorParams cahvore = cahvor;
  cahvore.type = CahvorType::kCahvore;
  cahvore.e = Vector3d::Zero();
  cahvore.linearity = 1.0;
  const CahvorCamera a(cahvor, 1024, 1024);
  const CahvorCamera b(cahvore, 1024, 1024);
  double max_pixel = 0.0;
  double max_direction = 0.0;
  double max_jacobian = 0.0;
  for (const double y : GridCoordinates(1024, 16)) {
    for (const double x : GridCoordinates(1024, 16)) {
      const CameraRay ra = a.Unproject({x, y});
      const CameraRay rb = b.Unproject({x, y});
      EXPECT_EQ(ra.origin, rb.origin);
      max_direction = std::max(max_direction, (ra.direction - rb.direction).norm());
      const Vector3d p = ra.PointAt(3.0);
      Matrix2x3d ja, jb;
      max_pixel = std::max(max_pixel, (a.Project(p, &ja).value() - b.Project(p, &jb).value()).norm());
      max_jacobian = std::max(max_jacobian, (ja - jb).norm() / ja.norm());
    }
  }
  EXPECT_LT(max_pixel, 1e-9);
  EXPECT_LT(max_direction, 1e-13);
  EXPECT_LT(max_jacobian, 1e-10);
}

TEST(CahvorCameraTest, LinearizedCahvIsThePinholeCamera) {
  const PinholeCamera pinhole(1200.0, 1210.0, 511.3, 508.7, 1024, 1024);
  const CahvorCamera cam(CahvFromPinhole(pinhole, DownLookingPose()), 1024, 1024);
  const CahvLinearization lin = cam.Linearize();
  EXPECT_NEAR(lin.hs, 1200.0, 1e-9);
  EXPECT_NEAR(lin.vs, 1210.0, 1e-9);
  EXPECT_NEAR(lin.hc, 511.3, 1e-9);
  EXPECT_NEAR(lin.vc, 508.7, 1e-9);
  EXPECT_NEAR(lin.non_orthogonality, 0.0, 1e-12);
  EXPECT_LT((lin.reference_from_camera.ToMatrix() - DownLookingPose().ToMatrix()).norm(), 1e-12);
  const Rigid3d camera_from_reference = lin.reference_from_camera.Inverse();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> coord(-20.0, 20.0);
  int compared = 0;
  for (int i = 0; i < 1000; ++i) {
    const Vector3d p(coord(rng), coord(rng), coord(rng));
    const std::optional<Vector2d> cahv = cam.Project(p);
    const std::optional<Vector2d> pin = lin.camera.Project(camera_from_reference * p);
    ASSERT_EQ(cahv.has_value(), pin.has_value()) << p.transpose();
    if (!cahv) continue;
    ++compared;
    EXPECT_LT((*cahv - *pin).norm(), 1e-9 * std::max(1.0, cahv->norm()));
  }
  EXPECT_GT(compared, 300);
}

TEST(CahvorCameraTest, LinearizedNavcamAgreesNearTheCentre) {
  const CahvorCamera cam = Navcam();
  const CahvLinearization lin = cam.Linearize();
  std::printf("[ CahvorMslNavcam     ] H'-V' non-orthogonality %.3g rad\n", lin.non_orthogonality);
  EXPECT_LT(std::abs(lin.non_orthogonality), 1e-3);
  EXPECT_EQ(lin.camera.width(), 1024);
  EXPECT_FALSE(lin.camera.HasDistortion());
  const Rigid3d camera_from_reference = lin.reference_from_camera.Inverse();
  double max_near = 0.0;  // within 50 px of the principal point
  double max_all = 0.0;
  for (int y = 0; y < 1024; y += 8) {
    for (int x = 0; x < 1024; x += 8) {
      const Vector2d pixel(x, y);
      const Vector3d p = cam.Unproject(pixel).PointAt(10.0);
      const double error = (lin.camera.Project(camera_from_reference * p).value() - pixel).norm();
      max_all = std::max(max_all, error);
      if ((pixel - Vector2d(lin.hc, lin.vc)).norm() < 50.0) max_near = std::max(max_near, error);
    }
  }
  std::printf("[ CahvorMslNavcam     ] linearised vs CAHVOR: %.3g px within 50 px of centre, %.3g px overall\n",
              max_near, max_all);
  // Near the centre only the residual skew (|angle| · radius) and r1 τ remain.
  EXPECT_LT(max_near, 50.0 * std::abs(lin.non_orthogonality) + 1e-3);
}

TEST(CahvorCameraTest, FisheyeSeesBeyondNinetyDegrees) {
  const CahvorParams p = HazcamParams(CahvorType::kCahvore, 0.0);
  const CahvorCamera cam(p, 1024, 1024);
  // Towards the image corner, the only place the field exceeds 90°.
  const Matrix3d axes = cam.Linearize().reference_from_camera.RotationMatrix();
  const Vector3d sideways = (axes.col(0) + axes.col(1)).normalized();
  const double angle = 93.0 * kDegree;
  const Vector3d point = p.c + 4.0 * (std::cos(angle) * p.o + std::sin(angle) * sideways);
  const std::optional<Vector2d> px = cam.Project(point);
  ASSERT_TRUE(px.has_value());
  EXPECT_TRUE(cam.InImage(*px)) << px->transpose();
  const CameraRay ray = cam.Unproject(*px);
  EXPECT_GT(std::acos(ray.direction.dot(p.o)), 90.0 * kDegree);
  // The same point through the perspective CAHVORE does not project.
  EXPECT_FALSE(CahvorCamera(HazcamParams(CahvorType::kCahvore, 1.0), 1024, 1024).Project(point).has_value());
}

// θ below 1e-8 takes the χ/L -> 1/ζ limit; pixels and Jacobians must be
// continuous across it, down to a point exactly on O.
TEST(CahvorCameraTest, CahvoreSmallAngleLimitIsContinuous) {
  for (const double linearity : {1.0, 0.5, 0.0, -0.5}) {
    const CahvorParams p = HazcamParams(CahvorType::kCahvore, linearity);
    const CahvorCamera cam(p, 1024, 1024);
    const Vector3d n = p.o.cross(p.h).normalized();
    const auto point = [&](double theta) { return p.c + 5.0 * (std::cos(theta) * p.o + std::sin(theta) * n); };
    Matrix2x3d j0;
    const Vector2d px0 = cam.Project(point(0.0), &j0).value();
    for (const double theta : {1e-10, 3e-9, 2e-8, 1e-6, 1e-4}) {
      Matrix2x3d j;
      const Vector2d px = cam.Project(point(theta), &j).value();
      const Vector2d predicted = px0 + j0 * (point(theta) - point(0.0));
      EXPECT_LT((px - predicted).norm(), 1e-9 + 1e3 * theta * theta) << linearity << " " << theta;
      EXPECT_LT((j - j0).norm() / j0.norm(), 1e-9 + 10.0 * theta) << linearity << " " << theta;
    }
    const double h = 1e-5;
    for (int k = 0; k < 3; ++k) {
      const Vector3d dp = h * Vector3d::Unit(k);
      const Vector2d numeric = (cam.Project(point(0.0) + dp).value() - cam.Project(point(0.0) - dp).value()) / (2 * h);
      EXPECT_LT((numeric - j0.col(k)).norm() / j0.norm(), 1e-7) << linearity;
    }
  }
}

// A strong barrel term folds the model inside the image: pixels beyond the
// fold back-project to the edge of the valid field, and points beyond it do
// not project (they would land back inside the image).
TEST(CahvorCameraTest, PixelsBeyondTheFoldGiveTheFieldEdge) {
  CahvorParams p = HazcamParams(CahvorType::kCahvor, 1.0);
  p.r = {0.0, -0.3, 0.0};  // D(t) = t - 0.3 t³ peaks at t = 1/√0.9
  const CahvorCamera cam(p, 1024, 1024);
  const double t_max = 1.0 / std::sqrt(0.9);
  const CameraRay corner = cam.Unproject({-0.5, -0.5});
  ASSERT_TRUE(corner.direction.allFinite());
  const double angle = std::acos(corner.direction.dot(p.o.normalized()));
  EXPECT_NEAR(std::tan(angle), t_max, 1e-9);
  const Vector3d n = p.o.cross(p.h).normalized();
  EXPECT_TRUE(cam.Project(p.c + p.o + 0.99 * t_max * n).has_value());
  EXPECT_FALSE(cam.Project(p.c + p.o + 1.01 * t_max * n).has_value());
}

TEST(PinholeCameraTest, PixelsBeyondTheFoldStayFinite) {
  const PinholeCamera cam(500.0, 500.0, 319.5, 239.5, 640, 480, {.k1 = -0.5});
  const Vector3d ray = cam.Unproject({-0.5, -0.5});
  ASSERT_TRUE(ray.allFinite());
  EXPECT_LE(ray.head<2>().norm(), cam.max_undistorted_radius());
}

TEST(CahvorCameraTest, UnnormalisedAxisKeepsTheLabelsProjection) {
  CahvorParams p = NavcamParams();
  p.type = CahvorType::kCahv;
  p.a *= 1.0005;
  const CahvorCamera cam(p, 1024, 1024);
  const Vector3d point(4.0, 3.0, 1.0);
  const Vector3d d = point - p.c;
  const Vector2d expected(d.dot(p.h) / d.dot(p.a), d.dot(p.v) / d.dot(p.a));
  EXPECT_LT((cam.Project(point).value() - expected).norm(), 1e-9);
}

TEST(CahvorCameraTest, BadParametersThrowNamingTheField) {
  const auto field = [](const CahvorParams& p, int width = 1024, int height = 1024) {
    return CatchError([&] { CahvorCamera(p, width, height, "label.LBL"); }).field();
  };
  CahvorParams p = NavcamParams();
  EXPECT_EQ(field(p, 0), "width");
  EXPECT_EQ(field(p, 1024, -1), "height");
  p.a *= 1.01;
  EXPECT_EQ(field(p), "A");
  p = NavcamParams();
  p.o *= 0.9;
  EXPECT_EQ(field(p), "O");
  p.type = CahvorType::kCahv;  // CAHV ignores O
  EXPECT_NO_THROW(CahvorCamera(p, 1024, 1024));
  p = NavcamParams();
  p.o = -p.o;
  EXPECT_EQ(field(p), "O");
  p = NavcamParams();
  p.h = 700.0 * p.a;  // hs = 0
  EXPECT_EQ(field(p), "H");
  p = NavcamParams();
  p.v = -p.v;  // left-handed image
  EXPECT_EQ(field(p), "V");
  p = NavcamParams();
  p.c.y() = std::nan("");
  EXPECT_EQ(field(p), "C");
  p = NavcamParams();
  p.r.x() = -1.0;
  EXPECT_EQ(field(p), "R");
  p = HazcamParams(CahvorType::kCahvore, 0.0);
  p.linearity = kInf;
  EXPECT_EQ(field(p), "linearity");
  p = HazcamParams(CahvorType::kCahvore, 0.0);
  p.e.z() = std::nan("");
  EXPECT_EQ(field(p), "E");
}

// ------------------------------------------------------------------- stereo

StereoRig TestRig() {
  const PinholeCamera left = DistortedPinhole();
  const PinholeCamera right(505.0, 504.0, 318.0, 242.0, 640, 480,
                            {.k1 = -0.27, .k2 = 0.065, .p1 = -1e-4, .p2 = 1e-4, .k3 = 0.001});
  const Eigen::Quaterniond right_from_left_rotation = ExpSO3(Vector3d(0.01, -0.02, 0.005));
  const Vector3d right_centre_in_left(0.12, 0.003, -0.002);
  return StereoRig{left, right, Rigid3d(right_from_left_rotation, -(right_from_left_rotation * right_centre_in_left))};
}

TEST(StereoRigTest, RectifiedRowsAgreeAndTriangulationRecoversThePoint) {
  const StereoRig rig = TestRig();
  const RectifiedStereo rect = rig.Rectify();
  EXPECT_NEAR(rect.baseline, rig.Baseline(), 1e-12);
  EXPECT_NEAR(rig.Baseline(), Vector3d(0.12, 0.003, -0.002).norm(), 1e-15);
  EXPECT_FALSE(rect.left.HasDistortion() || rect.right.HasDistortion());
  EXPECT_EQ(rect.left.K(), rect.right.K());  // CALIB_ZERO_DISPARITY
  // The rectified right frame is the rect frame shifted by +B along x.
  const Matrix3d relative = rect.rect_from_right * rig.right_from_left.RotationMatrix() * rect.rect_from_left.transpose();
  EXPECT_LT((relative - Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_LT((rect.rect_from_right * rig.right_from_left.translation - Vector3d(-rect.baseline, 0, 0)).norm(), 1e-12);

  double max_row_difference = 0.0;
  double max_relative_error = 0.0;
  for (const Vector3d& p_in_left : RandomPointsInView(rig.left, 500, 11)) {
    const Vector3d p_in_rect = rect.rect_from_left * p_in_left;
    const Vector3d p_in_right_rect = rect.rect_from_right * (rig.right_from_left * p_in_left);
    const Vector2d left_px = rect.left.Project(p_in_rect).value();
    const Vector2d right_px = rect.right.Project(p_in_right_rect).value();
    max_row_difference = std::max(max_row_difference, std::abs(left_px.y() - right_px.y()));
    const Vector3d triangulated = rect.Triangulate(left_px.x(), left_px.y(), right_px.x()).value();
    max_relative_error = std::max(max_relative_error, (triangulated - p_in_rect).norm() / p_in_rect.norm());
    // The raw pixel, undistorted and rotated, lands on the same rectified pixel.
    const Vector3d ray = rect.rect_from_left * rig.left.Unproject(rig.left.Project(p_in_left).value());
    EXPECT_LT((rect.left.Project(ray).value() - left_px).norm(), 1e-7);
  }
  std::printf("[ StereoRig           ] rectified row difference %.3g px, triangulation relative error %.3g\n",
              max_row_difference, max_relative_error);
  EXPECT_LT(max_row_difference, 1e-6);
  EXPECT_LT(max_relative_error, 1e-9);
}

TEST(StereoRigTest, RemapTablesAgreeWithTheCameraModels) {
  const StereoRig rig = TestRig();
  const RectifiedStereo rect = rig.Rectify();
  ASSERT_EQ(rect.left_map_x.type(), CV_32FC1);
  ASSERT_EQ(rect.right_map_y.size(), cv::Size(640, 480));
  double max_error = 0.0;
  int compared = 0;
  for (int v = 0; v < 480; v += 8) {
    for (int u = 0; u < 640; u += 8) {
      const Vector3d in_left = rect.rect_from_left.transpose() * rect.left.Unproject(Vector2d(u, v));
      const Vector3d in_right = rect.rect_from_right.transpose() * rect.right.Unproject(Vector2d(u, v));
      const Vector2d expected_left = rig.left.Project(in_left).value();
      const Vector2d expected_right = rig.right.Project(in_right).value();
      max_error = std::max(max_error, (expected_left - Vector2d(rect.left_map_x.at<float>(v, u),
                                                                rect.left_map_y.at<float>(v, u))).norm());
      max_error = std::max(max_error, (expected_right - Vector2d(rect.right_map_x.at<float>(v, u),
                                                                 rect.right_map_y.at<float>(v, u))).norm());
      compared += 2;
    }
  }
  std::printf("[ StereoRig           ] remap tables vs camera models: %.3g px\n", max_error);
  EXPECT_EQ(compared, 2 * 80 * 60);
  EXPECT_LT(max_error, 1e-3);  // float32 tables
}

TEST(StereoRigTest, RectifyImagesUsesEachSidesTables) {
  const RectifiedStereo rect = TestRig().Rectify();
  // Linear ramps survive bilinear resampling exactly: left = column, right = row.
  cv::Mat left(480, 640, CV_32F), right(480, 640, CV_32F);
  for (int v = 0; v < 480; ++v) {
    for (int u = 0; u < 640; ++u) {
      left.at<float>(v, u) = static_cast<float>(u);
      right.at<float>(v, u) = static_cast<float>(v);
    }
  }
  cv::Mat left_rect, right_rect;
  rect.RectifyImages(left, right, &left_rect, &right_rect);
  ASSERT_EQ(left_rect.size(), left.size());
  for (int v = 10; v < 470; v += 20) {
    for (int u = 10; u < 630; u += 20) {
      // cv::remap rounds float maps to 1/32 px (INTER_BITS = 5).
      EXPECT_NEAR(left_rect.at<float>(v, u), rect.left_map_x.at<float>(v, u), 1.0 / 32.0);
      EXPECT_NEAR(right_rect.at<float>(v, u), rect.right_map_y.at<float>(v, u), 1.0 / 32.0);
    }
  }
  EXPECT_THROW(rect.RectifyImages(left, right.rowRange(0, 400), &left_rect, &right_rect), Error);
}

TEST(StereoRigTest, DisparityAndDepth) {
  const RectifiedStereo rect = TestRig().Rectify();
  for (const double z : {0.4, 3.0, 45.0}) {
    const double d = rect.DepthToDisparity(z);
    EXPECT_NEAR(d, rect.left.fx() * rect.baseline / z, 1e-12);
    EXPECT_NEAR(rect.DisparityToDepth(d), z, 1e-13 * z);
  }
  EXPECT_EQ(rect.DepthToDisparity(kInf), 0.0);
  EXPECT_EQ(rect.DisparityToDepth(0.0), kInf);
  EXPECT_EQ(rect.DisparityToDepth(-1.0), kInf);
  EXPECT_FALSE(rect.Triangulate(100.0, 50.0, 100.0).has_value());
  EXPECT_FALSE(rect.Triangulate(100.0, 50.0, 101.0).has_value());
  // Q maps (u, v, d) to the same point as Triangulate.
  const Eigen::Vector4d h = rect.q * Eigen::Vector4d(400.0, 200.0, 25.0, 1.0);
  EXPECT_LT((h.head<3>() / h.w() - rect.Triangulate(400.0, 200.0, 375.0).value()).norm(), 1e-9);
}

TEST(StereoRigTest, InvalidRigsThrow) {
  StereoRig rig = TestRig();
  rig.right_from_left.translation.setZero();
  EXPECT_THROW(rig.Rectify(), Error);
  rig = TestRig();
  rig.right_from_left.translation = -rig.right_from_left.translation;  // right camera on the left
  EXPECT_THROW(rig.Rectify(), Error);
  rig = TestRig();
  rig.right_from_left.translation = Vector3d(0.0, -0.12, 0.0);  // vertical rig
  EXPECT_THROW(rig.Rectify(), Error);
  rig = TestRig();
  rig.right = PinholeCamera(505.0, 504.0, 318.0, 242.0, 640, 400);
  EXPECT_THROW(rig.Rectify(), Error);
}

}  // namespace
}  // namespace traverse
