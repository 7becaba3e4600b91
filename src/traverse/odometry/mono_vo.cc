#include "traverse/odometry/mono_vo.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "traverse/geometry/se3.h"
#include "traverse/image/pyramid.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"
#include "traverse/util/stopwatch.h"

namespace traverse {
namespace {


// One pyramid level of a frame: intensity and central-difference gradients,
// interleaved (I, gx, gy) per pixel so one bilinear lookup reads all three.
struct Level {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;  // intrinsics of this level
  double scale = 1.0;                     // level-0 pixels per level pixel
  std::vector<float> igg;                 // 3 floats per pixel, row-major
};

// Fills `levels` (reusing its buffers from frame to frame).
void BuildLevels(const cv::Mat& grey, const PinholeCamera& camera, int num_levels, double blur_sigma,
                 std::vector<Level>* out) {
  cv::Mat f;
  grey.convertTo(f, CV_32F);
  if (blur_sigma > 0) cv::GaussianBlur(f, f, cv::Size(0, 0), blur_sigma, blur_sigma, cv::BORDER_REFLECT_101);
  PyramidOptions po;
  po.num_levels = num_levels;
  po.min_size = 16;
  const ImagePyramid pyramid(f, po);
  std::vector<Level>& levels = *out;
  levels.resize(static_cast<size_t>(pyramid.num_levels()));
  for (int l = 0; l < pyramid.num_levels(); ++l) {
    const cv::Mat& img = pyramid.level(l);
    Level& lv = levels[static_cast<size_t>(l)];
    lv.width = img.cols;
    lv.height = img.rows;
    const double sx = pyramid.scale_x(l), sy = pyramid.scale_y(l);
    lv.scale = sx;
    lv.fx = camera.fx() / sx;
    lv.fy = camera.fy() / sy;
    lv.cx = (camera.cx() + 0.5) / sx - 0.5;
    lv.cy = (camera.cy() + 0.5) / sy - 0.5;
    lv.igg.resize(static_cast<size_t>(img.cols) * img.rows * 3);  // every element is written below
    const int w = img.cols, h = img.rows;
    for (int v = 0; v < h; ++v) {
      const float* row = img.ptr<float>(v);
      const float* up = img.ptr<float>(std::max(v - 1, 0));
      const float* down = img.ptr<float>(std::min(v + 1, h - 1));
      const float dy_scale = (v == 0 || v == h - 1) ? 1.0f : 0.5f;
      float* out = lv.igg.data() + static_cast<size_t>(v) * w * 3;
      for (int u = 0; u < w; ++u) {
        const int ul = std::max(u - 1, 0), ur = std::min(u + 1, w - 1);
        const float dx_scale = (u == 0 || u == w - 1) ? 1.0f : 0.5f;
        out[3 * u] = row[u];
        out[3 * u + 1] = (row[ur] - row[ul]) * dx_scale;
        out[3 * u + 2] = (down[u] - up[u]) * dy_scale;
      }
    }
  }
}

// Bilinear lookup of (I, gx, gy); requires 0 <= u < width - 1, 0 <= v < height - 1.
inline void Sample(const Level& lv, float u, float v, float* out) {
  const int u0 = static_cast<int>(u), v0 = static_cast<int>(v);
  const float fu = u - u0, fv = v - v0;
  const float w00 = (1 - fu) * (1 - fv), w10 = fu * (1 - fv), w01 = (1 - fu) * fv, w11 = fu * fv;
  const float* p = lv.igg.data() + (static_cast<size_t>(v0) * lv.width + u0) * 3;
  const float* q = p + static_cast<size_t>(lv.width) * 3;
  for (int c = 0; c < 3; ++c) out[c] = w00 * p[c] + w10 * p[3 + c] + w01 * q[c] + w11 * q[3 + c];
}

// Observation points of one level, structure of arrays.
struct Points {
  std::vector<float> x, y, z;    // on the model, reference camera frame
  std::vector<float> i0, gx, gy; // stored intensity and gradient
  std::vector<uint8_t> triangle; // 0: (v0 v1 v2), 1: (v0 v2 v3)
  std::vector<float> b1, b2;     // barycentric coordinates of v1/v2 (tri 0) or v2/v3 (tri 1); b0 = 1 - b1 - b2
  float mean_i0 = 0.0f;          // mean stored intensity
  size_t size() const { return x.size(); }
};

// Mean Huber cost of residual magnitudes (threshold k; 0: least squares).
double RobustCost(const std::vector<float>& abs_residuals, double k) {
  if (abs_residuals.empty()) return std::numeric_limits<double>::infinity();
  double c = 0.0;
  for (float r : abs_residuals) c += (k > 0 && r > k) ? k * (r - 0.5 * k) : 0.5 * r * r;
  return c / static_cast<double>(abs_residuals.size());
}

// Unknowns of one step: the motion (6), the plane's tilt (2, optional), the
// gain and offset (2, optional).
constexpr int kMaxParams = 10;
using Hessian = Eigen::Matrix<double, kMaxParams, kMaxParams>;
using Gradient = Eigen::Matrix<double, kMaxParams, 1>;

// A plane at the seed plane's distance from the camera: its normal and two
// unit directions perpendicular to it (the tilt's parameter directions).
struct PlaneTilt {
  Eigen::Vector3d normal, b1, b2;
};

// A search estimates from this many of the grid's best starts.
constexpr size_t kSearchStarts = 3;

// A step whose residual RMS exceeds this multiple of the recent steps' is
// estimated again from the searched starts.
constexpr double kRetryResidualFactor = 1.5;

// The model is re-seeded before its image would be scaled by more than this
// factor (either way) relative to the reference image.
constexpr double kMaxModelScaleChange = 1.2;

// Coarse pyramid levels with fewer observation points are not used.
constexpr size_t kMinLevelPoints = 200;

double ImageStddev(const cv::Mat& grey) {
  cv::Scalar mean, sd;
  cv::meanStdDev(grey, mean, sd);
  return sd[0];
}

}  // namespace

// ---------------------------------------------------------------------------
// Plane and patch.

CameraPlane PlaneFromRover(const Rigid3d& rover_from_camera, double ground_height_m, const std::string& source) {
  // Rover-frame plane z = h; X_r = R X_c + t  =>  (Rᵀ e_z)·X_c = h − t_z.
  const Eigen::Vector3d n_up = rover_from_camera.rotation.conjugate() * Eigen::Vector3d::UnitZ();
  const double height = rover_from_camera.translation.z() - ground_height_m;
  if (!(height > 1e-3) || !std::isfinite(height)) {
    throw Error(source, "rover_from_camera",
                fmt::format("a camera above the ground plane z = {} m (rover frame); it is {:.3f} m above it, so the "
                            "plane is not in front of the camera",
                            ground_height_m, height));
  }
  return CameraPlane{-n_up, height};
}

CameraPlane PlaneFromChessboard(const cv::Mat& image, const PinholeCamera& camera, int inner_cols, int inner_rows,
                                double square_m, const std::string& source) {
  if (image.empty()) throw Error(source, "", "a readable image of the ground target");
  if (inner_cols < 2 || inner_rows < 2) {
    throw OptionError("OdometryRunOptions", {"target_cols", "target_rows"},
                      fmt::format("at least 2x2 inner corners, got {}x{}", inner_cols, inner_rows));
  }
  if (!(square_m > 0.0)) {
    throw OptionError("OdometryRunOptions", "target_square_m",
                      fmt::format("a positive square size [m], got {}", square_m));
  }
  cv::Mat grey = image;
  if (grey.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  std::vector<cv::Point2f> corners;
  const cv::Size pattern(inner_cols, inner_rows);
  if (!cv::findChessboardCorners(grey, pattern, corners,
                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
    throw Error(source, "", fmt::format("a chessboard with {}x{} inner corners in view", inner_cols, inner_rows));
  }
  cv::cornerSubPix(grey, corners, cv::Size(5, 5), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
  std::vector<cv::Point3f> object;
  for (int r = 0; r < inner_rows; ++r) {
    for (int c = 0; c < inner_cols; ++c) {
      object.emplace_back(static_cast<float>(c * square_m), static_cast<float>(r * square_m), 0.0f);
    }
  }
  // The detector's corner order may be mirrored with respect to the board
  // model (it fixes the order only up to the pattern's symmetries): fit both
  // orders and keep the one that reprojects.
  cv::Mat rvec, tvec;
  double best_rms = std::numeric_limits<double>::infinity();
  for (int mirrored = 0; mirrored < 2; ++mirrored) {
    std::vector<cv::Point2f> ordered = corners;
    if (mirrored) {
      for (int r = 0; r < inner_rows; ++r) {
        std::reverse(ordered.begin() + r * inner_cols, ordered.begin() + (r + 1) * inner_cols);
      }
    }
    cv::Mat rv, tv;
    if (!cv::solvePnP(object, ordered, camera.CvCameraMatrix(), camera.CvDistCoeffs(), rv, tv, false,
                      cv::SOLVEPNP_IPPE)) {
      continue;
    }
    std::vector<cv::Point2f> reprojected;
    cv::projectPoints(object, rv, tv, camera.CvCameraMatrix(), camera.CvDistCoeffs(), reprojected);
    double sq = 0.0;
    for (size_t i = 0; i < ordered.size(); ++i) {
      const cv::Point2f d = reprojected[i] - ordered[i];
      sq += d.dot(d);
    }
    const double rms = std::sqrt(sq / static_cast<double>(ordered.size()));
    if (rms < best_rms) {
      best_rms = rms;
      rvec = rv;
      tvec = tv;
    }
  }
  if (!(best_rms < 1.0)) {
    throw Error(source, "", fmt::format("a flat chessboard (its corners reproject to {:.2f} px RMS, > 1 px)", best_rms));
  }
  cv::Mat rot;
  cv::Rodrigues(rvec, rot);
  Eigen::Vector3d n(rot.at<double>(0, 2), rot.at<double>(1, 2), rot.at<double>(2, 2));
  const Eigen::Vector3d t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  double d = n.dot(t);
  if (d < 0) {
    n = -n;
    d = -d;
  }
  if (!(d > 1e-3)) throw Error(source, "", "a chessboard plane in front of the camera");
  return CameraPlane{n.normalized(), d};
}

void GroundPatchOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "GroundPatchOptions");
  b.Add("patch-width", &width_m, "width_m", "mono: surface model width across the line of sight [m]");
  b.Add("patch-depth", &depth_m, "depth_m", "mono: surface model depth along the line of sight, on the ground [m]");
  b.Add("patch-distance", &distance_m, "distance_m",
        "mono: horizontal distance from the camera to the model's centre [m] (0: where the optical axis meets the "
        "ground)");
}

void GroundPatchOptions::Check() const {
  if (!(width_m > 0.0) || !std::isfinite(width_m)) {
    throw OptionError("GroundPatchOptions", "width_m", fmt::format("a positive width [m], got {}", width_m));
  }
  if (!(depth_m > 0.0) || !std::isfinite(depth_m)) {
    throw OptionError("GroundPatchOptions", "depth_m", fmt::format("a positive depth [m], got {}", depth_m));
  }
  if (!(distance_m >= 0.0) || !std::isfinite(distance_m)) {
    throw OptionError("GroundPatchOptions", "distance_m", fmt::format("a distance >= 0 [m], got {}", distance_m));
  }
}

GroundPatch MakeGroundPatch(const CameraPlane& plane, const PinholeCamera& camera, const GroundPatchOptions& o) {
  o.Check();
  const Eigen::Vector3d n = plane.normal.normalized();
  const Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  // Line of sight on the plane: the optical axis projected onto it.
  Eigen::Vector3d forward = axis - axis.dot(n) * n;
  if (forward.norm() < 1e-6) forward = Eigen::Vector3d::UnitY() - n.y() * n;  // looking straight down
  forward.normalize();
  const Eigen::Vector3d foot = plane.distance * n;  // the camera's foot point on the plane
  Eigen::Vector3d centre;
  if (o.distance_m > 0.0) {
    centre = foot + o.distance_m * forward;
  } else {
    // Where the optical axis meets the plane; it must look down at it.
    if (!(n.z() > 0.05)) {
      throw OptionError("GroundPatchOptions", "distance_m",
                        "a distance to the model for a camera whose optical axis does not meet the ground in front of "
                        "it");
    }
    centre = (plane.distance / n.z()) * axis;
  }
  // Across the line of sight, towards the image's right.
  Eigen::Vector3d across = n.cross(forward).normalized();
  if (across.x() < 0) across = -across;
  const Eigen::Vector3d a = 0.5 * o.width_m * across, d = 0.5 * o.depth_m * forward;
  GroundPatch patch;
  patch.plane = CameraPlane{n, plane.distance};
  // v0 near-left, v1 near-right, v2 far-right, v3 far-left (image left/right).
  patch.vertices = {centre - a - d, centre + a - d, centre + a + d, centre - a + d};
  for (size_t i = 0; i < 4; ++i) {
    const Eigen::Vector3d& v = patch.vertices[i];
    const std::string which = fmt::format("surface model vertex {} at ({:.2f}, {:.2f}, {:.2f}) m in the camera frame", i,
                                          v.x(), v.y(), v.z());
    if (!(v.z() > 1e-3)) {
      throw OptionError("GroundPatchOptions", "distance_m", which + " in front of the camera (the plane is behind it)");
    }
    const Eigen::Vector2d px = camera.ProjectUnchecked(v);
    if (!camera.InImage(px, 1.0)) {
      throw OptionError("GroundPatchOptions", {"width_m", "depth_m", "distance_m"},
                        which + fmt::format(" inside the {}x{} image, it projects to ({:.0f}, {:.0f})", camera.width(),
                                            camera.height(), px.x(), px.y()));
    }
  }
  return patch;
}

// ---------------------------------------------------------------------------
// Options and step report.

void MonoVoOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "MonoVoOptions");
  patch.Bind(b);
  b.Add("min-gradient", &min_gradient, "min_gradient",
        "mono: observation points have a gradient magnitude above this [DN/px]");
  b.Add("max-points", &max_points, "max_points",
        "mono: at most this many observation points at full resolution (0: all)");
  b.Add("min-points", &min_points, "min_points",
        "mono: a model with fewer observation points is unusable (textureless)");
  b.Add("mono-blur", &blur_sigma_px, "blur_sigma_px",
        "mono: Gaussian blur of every frame before the gradients and interpolation [px] (0: none)");
  b.Add("mono-levels", &pyramid_levels, "pyramid_levels",
        "mono: pyramid levels, coarse to fine (1: full resolution only)");
  b.Add("mono-iterations", &max_iterations, "max_iterations", "mono: Gauss-Newton iterations per level at most");
  b.Add("mono-convergence", &convergence_px, "convergence_px",
        "mono: converged when a step moves the model by less than this [px]");
  b.Add("mono-huber", &huber_k, "huber_k", "mono: Huber threshold in robust sigmas (0: plain least squares)");
  b.Add("mono-gain", &estimate_gain, "estimate_gain", "mono: estimate a global gain and offset (illumination change)");
  b.Add("mono-search", &search_range, "search_range",
        "mono: without a prior, search the start along the direction of travel up to this fraction of the "
        "model's distance (0: off)");
  b.Add("mono-search-yaw", &search_yaw_deg, "search_yaw_deg",
        "mono: the start search also turns about the rover's up axis by up to this angle [deg] (0: translations "
        "only)");
  b.Add("mono-retry", &retry_outliers, "retry_outliers",
        "mono: estimate a step again from the searched start when its residual is over 1.5x the recent steps'");
  b.Add("mono-max-residual", &max_residual_dn, "max_residual_dn",
        "mono: a step with a larger final residual RMS failed [DN]");
  b.Add("mono-plane-tilt", &plane_tilt_sigma_deg, "plane_tilt_sigma_deg",
        "mono: estimate the plane's bank and grade in every step, prior sigma about the seed plane [deg] (0: the "
        "plane is fixed)");
}

void MonoVoOptions::Check() const {
  constexpr const char* kOwner = "MonoVoOptions";
  patch.Check();
  if (!(min_gradient >= 0.0f))
    throw OptionError(kOwner, "min_gradient", fmt::format("a gradient >= 0, got {}", min_gradient));
  if (max_points < 0) throw OptionError(kOwner, "max_points", fmt::format("a count >= 0, got {}", max_points));
  if (min_points < 10) throw OptionError(kOwner, "min_points", fmt::format("at least 10 points, got {}", min_points));
  if (max_points > 0 && max_points < min_points) {
    throw OptionError(kOwner, "max_points",
                      fmt::format("0 or at least min_points ({}), got {}", min_points, max_points));
  }
  if (!(blur_sigma_px >= 0.0 && blur_sigma_px <= 5.0)) {
    throw OptionError(kOwner, "blur_sigma_px", fmt::format("a blur of 0 to 5 px, got {}", blur_sigma_px));
  }
  if (pyramid_levels < 1 || pyramid_levels > 8) {
    throw OptionError(kOwner, "pyramid_levels", fmt::format("1 to 8 levels, got {}", pyramid_levels));
  }
  if (max_iterations < 1)
    throw OptionError(kOwner, "max_iterations", fmt::format("at least 1, got {}", max_iterations));
  if (!(convergence_px > 0.0)) {
    throw OptionError(kOwner, "convergence_px", fmt::format("a positive tolerance [px], got {}", convergence_px));
  }
  if (!(huber_k >= 0.0)) throw OptionError(kOwner, "huber_k", fmt::format("a threshold >= 0, got {}", huber_k));
  if (!(search_range >= 0.0 && search_range <= 1.0)) {
    throw OptionError(kOwner, "search_range", fmt::format("a fraction of 0 to 1, got {}", search_range));
  }
  if (!(search_yaw_deg >= 0.0 && search_yaw_deg <= 30.0)) {
    throw OptionError(kOwner, "search_yaw_deg", fmt::format("an angle of 0 to 30 deg, got {}", search_yaw_deg));
  }
  if (!(max_residual_dn > 0.0)) {
    throw OptionError(kOwner, "max_residual_dn", fmt::format("a positive residual [DN], got {}", max_residual_dn));
  }
  if (!(min_visible_fraction > 0.0 && min_visible_fraction <= 1.0)) {
    throw OptionError(kOwner, "min_visible_fraction",
                      fmt::format("a fraction in (0, 1], got {}", min_visible_fraction));
  }
  if (!(min_image_stddev >= 0.0)) {
    throw OptionError(kOwner, "min_image_stddev", fmt::format("a non-negative spread [DN], got {}", min_image_stddev));
  }
  if (!(plane_tilt_sigma_deg == 0.0 || (plane_tilt_sigma_deg >= 0.01 && plane_tilt_sigma_deg <= 30.0))) {
    throw OptionError(kOwner, "plane_tilt_sigma_deg",
                      fmt::format("0 (off) or a prior sigma of 0.01 to 30 deg, got {}", plane_tilt_sigma_deg));
  }
}

nlohmann::json MonoVoStep::ToJson() const {
  nlohmann::json j = {{"ok", ok},
                      {"points", points},
                      {"visible", visible},
                      {"iterations", iterations},
                      {"level_iterations", level_iterations},
                      {"residual_rms_dn", residual_rms_dn},
                      {"gain", gain},
                      {"offset_dn", offset_dn},
                      {"ms", ms_total}};
  if (!ok && !first) j["reason"] = reason;
  if (reference_id >= 0) j["reference"] = reference_id;
  if (reseeded) j["reseeded"] = true;
  if (searched) j["searched_start"] = true;
  if (retried) j["retried"] = true;
  if (plane_tilt_deg) j["plane_tilt_deg"] = {plane_tilt_deg->x(), plane_tilt_deg->y()};
  return j;
}

// ---------------------------------------------------------------------------
// The estimator.

struct MonoVisualOdometry::State {
  PinholeCamera camera;
  GroundPatch seed;
  MonoVoOptions options;

  bool has_reference = false;
  int64_t reference_id = -1;
  std::vector<Points> points;  // per level
  Rigid3d cur_from_ref;        // of the last frame processed successfully
  std::optional<Rigid3d> velocity;  // cur_from_prev of the last successful step
  int frames_since_good = 1;   // frames since the last successful estimate (for the extrapolation)
  double gain = 1.0, offset = 0.0;
  std::optional<Eigen::Vector3d> travel_direction;  // unit, camera frame
  Eigen::Vector3d up = -Eigen::Vector3d::UnitY();   // the rover's up axis, camera frame
  bool lost = false;  // the last step failed: search the next start
  double typical_rms = 0.0;  // running mean of the accepted steps' residual RMS [DN]
  std::vector<Level> levels;  // the current frame's pyramid (buffers reused)

  State(const PinholeCamera& c, const GroundPatch& s, const MonoVoOptions& o) : camera(c), seed(s), options(o) {}

  // Selects observation points on the seed model from the frame's levels;
  // false (and no change) when there are too few.
  bool Seed(const std::vector<Level>& levels, int64_t id, std::string* why) {
    std::vector<Points> selected(levels.size());
    const auto& vtx = seed.vertices;
    const Eigen::Vector3d A = vtx[1] - vtx[0], B = vtx[3] - vtx[0];
    // Local coordinates (α, β) of a point X = v0 + αA + βB on the rectangle.
    Eigen::Matrix<double, 2, 3> to_local;
    {
      Eigen::Matrix<double, 3, 2> basis;
      basis << A, B;
      to_local = (basis.transpose() * basis).inverse() * basis.transpose();
    }
    const Eigen::Vector3d n = seed.plane.normal;
    const double thr2 = static_cast<double>(options.min_gradient) * options.min_gradient;
    for (size_t l = 0; l < levels.size(); ++l) {
      const Level& lv = levels[l];
      // Bounding box of the projected model at this level.
      double umin = 1e30, umax = -1e30, vmin = 1e30, vmax = -1e30;
      for (const Eigen::Vector3d& v : vtx) {
        const double u = lv.fx * v.x() / v.z() + lv.cx, w = lv.fy * v.y() / v.z() + lv.cy;
        umin = std::min(umin, u);
        umax = std::max(umax, u);
        vmin = std::min(vmin, w);
        vmax = std::max(vmax, w);
      }
      const int u0 = std::max(1, static_cast<int>(std::floor(umin))), u1 = std::min(lv.width - 2, static_cast<int>(std::ceil(umax)));
      const int v0 = std::max(1, static_cast<int>(std::floor(vmin))), v1 = std::min(lv.height - 2, static_cast<int>(std::ceil(vmax)));
      Points& p = selected[l];
      for (int v = v0; v <= v1; ++v) {
        for (int u = u0; u <= u1; ++u) {
          const float* s = lv.igg.data() + (static_cast<size_t>(v) * lv.width + u) * 3;
          if (static_cast<double>(s[1]) * s[1] + static_cast<double>(s[2]) * s[2] <= thr2) continue;
          const Eigen::Vector3d ray((u - lv.cx) / lv.fx, (v - lv.cy) / lv.fy, 1.0);
          const double nr = n.dot(ray);
          if (!(nr > 1e-9)) continue;
          const Eigen::Vector3d X = (seed.plane.distance / nr) * ray;
          const Eigen::Vector2d ab = to_local * (X - vtx[0]);
          if (ab.x() < 0 || ab.x() > 1 || ab.y() < 0 || ab.y() > 1) continue;
          const bool tri0 = ab.x() >= ab.y();
          p.x.push_back(static_cast<float>(X.x()));
          p.y.push_back(static_cast<float>(X.y()));
          p.z.push_back(static_cast<float>(X.z()));
          p.i0.push_back(s[0]);
          p.gx.push_back(s[1]);
          p.gy.push_back(s[2]);
          p.triangle.push_back(tri0 ? 0 : 1);
          p.b1.push_back(static_cast<float>(tri0 ? ab.x() - ab.y() : ab.x()));
          p.b2.push_back(static_cast<float>(tri0 ? ab.y() : ab.y() - ab.x()));
        }
      }
      // Evenly thin to the budget (full resolution: max_points; level l: a 4^l share).
      if (options.max_points > 0) {
        const size_t budget = std::max<size_t>(static_cast<size_t>(options.max_points) >> (2 * l), 50);
        if (p.size() > budget) {
          Points q;
          const double stride = static_cast<double>(p.size()) / budget;
          for (size_t k = 0; k < budget; ++k) {
            const size_t i = static_cast<size_t>(k * stride);
            q.x.push_back(p.x[i]); q.y.push_back(p.y[i]); q.z.push_back(p.z[i]);
            q.i0.push_back(p.i0[i]); q.gx.push_back(p.gx[i]); q.gy.push_back(p.gy[i]);
            q.triangle.push_back(p.triangle[i]); q.b1.push_back(p.b1[i]); q.b2.push_back(p.b2[i]);
          }
          p = std::move(q);
        }
      }
    }
    for (Points& p : selected) {
      double m = 0.0;
      for (float v : p.i0) m += v;
      p.mean_i0 = p.size() > 0 ? static_cast<float>(m / static_cast<double>(p.size())) : 0.0f;
    }
    if (selected[0].size() < static_cast<size_t>(options.min_points)) {
      *why = fmt::format("textureless: {} observation points on the surface model (gradient > {} DN/px), fewer than {}",
                         selected[0].size(), options.min_gradient, options.min_points);
      return false;
    }
    // Coarse levels with too few points are not used.
    while (selected.size() > 1 && selected.back().size() < kMinLevelPoints) selected.pop_back();
    points = std::move(selected);
    has_reference = true;
    reference_id = id;
    cur_from_ref = Rigid3d();
    gain = 1.0;
    offset = 0.0;
    return true;
  }


  // The linear scale of the model's image at `cur_from_ref_pose` relative
  // to the reference image: the square root of the ratio of the projected
  // quadrilateral's areas (NaN if a vertex is behind the camera), with the
  // model on the plane of `normal`.
  double ModelImageScale(const Rigid3d& cur_from_ref_pose, const Eigen::Vector3d& normal) const {
    auto area = [&](const Rigid3d& pose) {
      std::array<Eigen::Vector2d, 4> q;
      for (size_t i = 0; i < 4; ++i) {
        const Eigen::Vector3d c = pose * TiltedVertex(seed.vertices[i], normal);
        if (!(c.z() > 1e-6)) return std::numeric_limits<double>::quiet_NaN();
        q[i] = camera.ProjectUnchecked(c);
      }
      double twice = 0.0;  // shoelace
      for (size_t i = 0; i < 4; ++i) {
        const Eigen::Vector2d& a = q[i];
        const Eigen::Vector2d& b = q[(i + 1) % 4];
        twice += a.x() * b.y() - a.y() * b.x();
      }
      return 0.5 * std::abs(twice);
    };
    return std::sqrt(area(cur_from_ref_pose) / area(Rigid3d()));
  }

  // Enough of the step's points projected into the image for its estimate to count.
  bool EnoughVisible(const MonoVoStep& step) const {
    return step.visible >= options.min_visible_fraction * step.points && step.visible >= options.min_points / 2;
  }

  bool VerticesInView(const Rigid3d& cur_from_ref_pose, const Eigen::Vector3d& normal) const {
    for (const Eigen::Vector3d& v : seed.vertices) {
      const Eigen::Vector3d c = cur_from_ref_pose * TiltedVertex(v, normal);
      if (!(c.z() > 1e-3)) return false;
      if (!camera.InImage(camera.ProjectUnchecked(c), 1.0)) return false;
    }
    return true;
  }

  struct Evaluation {
    int visible = 0;
    double rms = 0.0;    // plain residual RMS over visible points [DN]
    double sigma = 0.0;  // robust sigma of the residuals (1.4826 · MAD)
    double moment_gain = 1.0, moment_offset = 0.0;
  };

  // One pass over the points of `l`: residuals at pose T, gain a, offset b;
  // accumulates the normal equations when asked (H, g over the motion, then
  // the plane's tilt when `tilt` is given, then gain and offset when
  // `gain_terms`). With `tilt`, the points lie on the plane of that normal at
  // the seed plane's distance, on their stored rays.
  Evaluation Accumulate(const Level& lv, const Points& p, const Rigid3d& T, double a, double b, double huber,
                        bool gain_terms, const PlaneTilt* tilt, Hessian* H, Gradient* g,
                        std::vector<float>* abs_residuals) const {
    const Eigen::Matrix3f R = T.RotationMatrix().cast<float>();
    const Eigen::Vector3f t = T.translation.cast<float>();
    const float fx = static_cast<float>(lv.fx), fy = static_cast<float>(lv.fy);
    const float cx = static_cast<float>(lv.cx), cy = static_cast<float>(lv.cy);
    const float umax = static_cast<float>(lv.width - 1), vmax = static_cast<float>(lv.height - 1);
    const float af = static_cast<float>(a), bf = static_cast<float>(b), hk = static_cast<float>(huber);
    const float mean_i0 = p.mean_i0;
    constexpr int kTri = kMaxParams * (kMaxParams + 1) / 2;
    float h[kTri] = {0};  // upper triangle in float blocks, flushed to double per chunk
    double hd[kTri] = {0}, gd[kMaxParams] = {0};
    float gf[kMaxParams] = {0};
    // Tilted plane: X = X₀ · d / (n·X₀) for the stored X₀ (on the seed
    // plane, so on the point's ray); the tilt directions b₁, b₂ ⟂ n.
    const bool tilted = tilt != nullptr;
    Eigen::Vector3f tn = Eigen::Vector3f::Zero(), tb1 = tn, tb2 = tn;
    float td = 1.0f;
    if (tilted) {
      tn = tilt->normal.cast<float>();
      tb1 = tilt->b1.cast<float>();
      tb2 = tilt->b2.cast<float>();
      td = static_cast<float>(seed.plane.distance);
    }
    Evaluation ev;
    double sq = 0.0;
    double s0 = 0.0, s00 = 0.0, s1 = 0.0, s11 = 0.0;
    abs_residuals->clear();
    const size_t n = p.size();
    int in_chunk = 0;
    const int nvar = 6 + (tilted ? 2 : 0) + (gain_terms ? 2 : 0);
    auto flush = [&] {
      for (int k = 0; k < kTri; ++k) {
        hd[k] += h[k];
        h[k] = 0;
      }
      for (int k = 0; k < kMaxParams; ++k) {
        gd[k] += gf[k];
        gf[k] = 0;
      }
      in_chunk = 0;
    };
    for (size_t i = 0; i < n; ++i) {
      float px = p.x[i], py = p.y[i], pz = p.z[i];
      if (tilted) {
        const float nx = tn.x() * px + tn.y() * py + tn.z() * pz;
        if (!(nx > 1e-6f)) continue;
        const float k = td / nx;
        px *= k;
        py *= k;
        pz *= k;
      }
      const float X = R(0, 0) * px + R(0, 1) * py + R(0, 2) * pz + t.x();
      const float Y = R(1, 0) * px + R(1, 1) * py + R(1, 2) * pz + t.y();
      const float Z = R(2, 0) * px + R(2, 1) * py + R(2, 2) * pz + t.z();
      if (!(Z > 1e-4f)) continue;
      const float iz = 1.0f / Z;
      const float u = fx * X * iz + cx, v = fy * Y * iz + cy;
      if (!(u >= 0.0f && u < umax && v >= 0.0f && v < vmax)) continue;
      float s[3];
      Sample(lv, u, v, s);
      const float e = p.i0[i] - (af * s[0] + bf);
      s0 += p.i0[i];
      s00 += static_cast<double>(p.i0[i]) * p.i0[i];
      s1 += s[0];
      s11 += static_cast<double>(s[0]) * s[0];
      const float ae = std::fabs(e);
      abs_residuals->push_back(ae);
      ++ev.visible;
      sq += static_cast<double>(e) * e;
      const float w = (hk > 0.0f && ae > hk) ? hk / ae : 1.0f;
      if (H == nullptr) continue;
      float J[kMaxParams];
      MotionObservationRow(fx, fy, X, Y, Z, 0.5f * (p.gx[i] + af * s[1]), 0.5f * (p.gy[i] + af * s[2]), J);
      int next = 6;
      if (tilted) {
        PlaneTiltObservationRow(J, X - t.x(), Y - t.y(), Z - t.z(), tb1.x() * px + tb1.y() * py + tb1.z() * pz,
                                tb2.x() * px + tb2.y() * py + tb2.z() * pz, td, J + next);
        next += 2;
      }
      if (gain_terms) {
        // Gain about the reference mean, so gain and offset are nearly orthogonal.
        J[next++] = s[0] - mean_i0;
        J[next++] = 1.0f;
      }
      int k = 0;
      for (int r = 0; r < nvar; ++r) {
        const float wr = w * J[r];
        for (int c = r; c < nvar; ++c) h[k++] += wr * J[c];
        gf[r] += wr * e;
      }
      if (++in_chunk == 256) flush();
    }
    flush();
    if (H != nullptr) {
      H->setZero();
      g->setZero();
      int k = 0;
      for (int r = 0; r < nvar; ++r) {
        for (int c = r; c < nvar; ++c) (*H)(r, c) = (*H)(c, r) = hd[k++];
        (*g)(r) = gd[r];
      }
    }
    if (ev.visible > 0) {
      ev.rms = std::sqrt(sq / ev.visible);
      auto mid = abs_residuals->begin() + static_cast<long>(abs_residuals->size() / 2);
      std::nth_element(abs_residuals->begin(), mid, abs_residuals->end());
      ev.sigma = 1.4826 * *mid;
      // Gain and offset that match the first two moments of the sampled
      // intensities to the stored ones (photometric normalisation).
      const double m0 = s0 / ev.visible, m1 = s1 / ev.visible;
      const double v0 = std::max(s00 / ev.visible - m0 * m0, 0.0), v1 = std::max(s11 / ev.visible - m1 * m1, 0.0);
      ev.moment_gain = v1 > 1e-6 ? std::sqrt(v0 / v1) : 1.0;
      ev.moment_offset = m0 - ev.moment_gain * m1;
    }
    return ev;
  }

  // The `count` best starts among `centres` and, about each, the grid of
  // translations along `direction` (camera frame) of up to ±search_range ×
  // the model's distance and turns about `up` of up to ±search_yaw_deg, by
  // the robust cost on the coarsest level after photometric normalisation;
  // no two are neighbours on the grid. Best first.
  std::vector<Rigid3d> SearchStarts(const std::vector<Level>& levels, const std::vector<Rigid3d>& centres,
                                    const Eigen::Vector3d& direction, const Eigen::Vector3d& up, size_t count) const {
    const int top = static_cast<int>(std::min(points.size(), levels.size())) - 1;
    const Level& lv = levels[static_cast<size_t>(top)];
    const Points& p = points[static_cast<size_t>(top)];
    const Eigen::Vector3d centre = 0.25 * (seed.vertices[0] + seed.vertices[1] + seed.vertices[2] + seed.vertices[3]);
    const double range = options.search_range * centre.norm();
    const int n = 8;
    const int m = options.search_yaw_deg > 0 ? 2 : 0;
    const double yaw_step = m > 0 ? options.search_yaw_deg * std::numbers::pi / 180.0 / m : 0.0;
    struct Candidate {
      Rigid3d pose;
      int centre, turn, shift;  // grid position (the centre itself: turn = shift = 0)
      double cost = std::numeric_limits<double>::infinity();
    };
    std::vector<Candidate> candidates;
    for (size_t c = 0; c < centres.size(); ++c) {
      const Rigid3d& around = centres[c];
      for (int j = -m; j <= m; ++j) {
        const Eigen::Quaterniond turn(Eigen::AngleAxisd(yaw_step * j, up));
        for (int i = -n; i <= n; ++i) {
          candidates.push_back({Rigid3d(turn * around.rotation, turn * around.translation + (range * i / n) * direction),
                                static_cast<int>(c), j, i});
        }
      }
    }
    std::vector<float> abs_res;
    for (Candidate& k : candidates) {
      const Evaluation ev = Accumulate(lv, p, k.pose, 1.0, 0.0, 0.0, false, nullptr, nullptr, nullptr, &abs_res);
      if (ev.visible < static_cast<int>(options.min_visible_fraction * p.size()) || ev.visible < 10) continue;
      const Evaluation norm =
          Accumulate(lv, p, k.pose, ev.moment_gain, ev.moment_offset, 0.0, false, nullptr, nullptr, nullptr, &abs_res);
      k.cost = RobustCost(abs_res, options.huber_k > 0 ? options.huber_k * std::max(norm.sigma, 0.5) : 0.0);
    }
    std::stable_sort(candidates.begin(), candidates.end(),
                     [](const Candidate& x, const Candidate& y) { return x.cost < y.cost; });
    std::vector<Rigid3d> best;
    std::vector<const Candidate*> taken;
    for (const Candidate& k : candidates) {
      if (best.size() >= count || !std::isfinite(k.cost)) break;
      bool neighbour = false;
      for (const Candidate* t : taken) {
        neighbour = neighbour || (t->centre == k.centre && std::abs(t->turn - k.turn) <= 1 && std::abs(t->shift - k.shift) <= 1);
      }
      if (neighbour) continue;
      taken.push_back(&k);
      best.push_back(k.pose);
    }
    if (best.empty()) best.push_back(centres.front());
    return best;
  }

  // The seed model's vertex on the plane of normal n (at the seed's distance).
  Eigen::Vector3d TiltedVertex(const Eigen::Vector3d& v, const Eigen::Vector3d& n) const {
    return v * (seed.plane.distance / n.dot(v));
  }

  // Largest image displacement [level-0 px] of a model vertex between two
  // poses (and plane normals).
  double VertexShift(const Rigid3d& a, const Eigen::Vector3d& na, const Rigid3d& b, const Eigen::Vector3d& nb) const {
    double m = 0.0;
    for (const Eigen::Vector3d& v : seed.vertices) {
      const Eigen::Vector3d pa = a * TiltedVertex(v, na), pb = b * TiltedVertex(v, nb);
      if (pa.z() <= 1e-6 || pb.z() <= 1e-6) return std::numeric_limits<double>::infinity();
      m = std::max(m, (camera.ProjectUnchecked(pa) - camera.ProjectUnchecked(pb)).norm());
    }
    return m;
  }

  // The plane's tilt from the seed plane: its normal and two unit directions
  // perpendicular to it (across and along the line of sight).
  PlaneTilt MakeTilt(const Eigen::Vector3d& normal) const {
    PlaneTilt t;
    t.normal = normal.normalized();
    const Eigen::Vector3d across = (seed.vertices[1] - seed.vertices[0]).normalized();
    t.b1 = (across - across.dot(t.normal) * t.normal).normalized();
    t.b2 = t.normal.cross(t.b1);
    return t;
  }

  // The tilt's coordinates relative to the seed normal [rad]: (bank about
  // the line of sight, grade about the across axis).
  Eigen::Vector2d TiltAngles(const Eigen::Vector3d& normal) const {
    const PlaneTilt t0 = MakeTilt(seed.plane.normal);
    return Eigen::Vector2d(std::atan2(normal.dot(t0.b1), normal.dot(t0.normal)),
                           std::atan2(normal.dot(t0.b2), normal.dot(t0.normal)));
  }

  // Coarse-to-fine Gauss-Newton from the initial pose; updates the pose,
  // gain, offset and (when estimated) the plane normal.
  void Estimate(const std::vector<Level>& levels, Rigid3d* T, double* a, double* b, Eigen::Vector3d* normal,
                MonoVoStep* step) const {
    const int top = static_cast<int>(std::min(points.size(), levels.size())) - 1;
    std::vector<float> abs_res;
    double sigma = std::numeric_limits<double>::infinity();
    step->level_iterations.clear();
    const bool tilt = options.plane_tilt_sigma_deg > 0.0;
    const double tilt_sigma = options.plane_tilt_sigma_deg * std::numbers::pi / 180.0;
    for (int l = top; l >= 0; --l) {
      const Level& lv = levels[static_cast<size_t>(l)];
      const Points& p = points[static_cast<size_t>(l)];
      // Gauss-Newton with Levenberg-Marquardt damping: a step that raises
      // the cost is undone and retried with more damping.
      int it = 0;
      double prev_cost = std::numeric_limits<double>::infinity();
      double level_huber = -1.0;  // fixed per level, so costs compare
      double level_prior = -1.0;  // the tilt prior's weight, fixed per level likewise
      double lambda = 0.0;
      Rigid3d prev_T = *T;
      double prev_a = *a, prev_b = *b;
      Eigen::Vector3d prev_n = *normal;
      Hessian H_prev = Hessian::Zero();
      Gradient g_prev = Gradient::Zero();
      // Gain and offset by photometric normalisation on the coarse levels
      // (the least-squares gain is meaningless while the images are still
      // misaligned), jointly with the motion at full resolution.
      const bool joint_gain = options.estimate_gain && l == 0;
      const bool moment_gain = options.estimate_gain && !joint_gain;
      const int it_tilt = 6, it_gain = tilt ? 8 : 6;  // parameter indices
      const int nvar = it_gain + (joint_gain ? 2 : 0);
      for (; it < options.max_iterations; ++it) {
        Hessian H;
        Gradient g;
        const double weight_huber =
            level_huber >= 0 ? level_huber
                             : (options.huber_k > 0 && std::isfinite(sigma) ? options.huber_k * std::max(sigma, 0.5) : 0.0);
        const PlaneTilt pt = MakeTilt(*normal);
        const Evaluation ev =
            Accumulate(lv, p, *T, *a, *b, weight_huber, joint_gain, tilt ? &pt : nullptr, &H, &g, &abs_res);
        // The level's Huber threshold is fixed by its first evaluation.
        if (level_huber < 0 && ev.visible >= 10) {
          level_huber = options.huber_k > 0 ? options.huber_k * std::max(ev.sigma, 0.5) : 0.0;
        }
        double cost = ev.visible >= 10 ? RobustCost(abs_res, level_huber) : std::numeric_limits<double>::infinity();
        // The tilt's Gaussian prior about the seed plane, weighted as the
        // residuals are: λ = σ_r² / σ_tilt² per unit of Σ residual². (The
        // prior's angles are the seed plane's, the step's the current
        // normal's: the same to first order for tilts of a few degrees.)
        if (tilt && ev.visible >= 10) {
          if (level_prior < 0) {
            const double sr = std::max(ev.sigma, 0.5);
            level_prior = sr * sr / (tilt_sigma * tilt_sigma);
          }
          const Eigen::Vector2d tau = TiltAngles(*normal);
          cost += 0.5 * level_prior * tau.squaredNorm() / ev.visible;
          H.block<2, 2>(it_tilt, it_tilt) += level_prior * Eigen::Matrix2d::Identity();
          g.segment<2>(it_tilt) -= level_prior * tau;
        }
        if (cost > prev_cost * (1.0 + 1e-9) || !std::isfinite(cost)) {
          if (!std::isfinite(prev_cost)) break;  // nothing visible from the start
          // Undo, and retry from the last good estimate with more damping.
          *T = prev_T;
          *a = prev_a;
          *b = prev_b;
          *normal = prev_n;
          lambda = lambda > 0 ? lambda * 10.0 : 1e-3;
          if (lambda > 1e3) break;
          H = H_prev;
          g = g_prev;
        } else {
          sigma = ev.sigma;
          prev_cost = cost;
          prev_T = *T;
          prev_a = *a;
          prev_b = *b;
          prev_n = *normal;
          H_prev = H;
          g_prev = g;
          lambda = lambda > 1e-5 ? lambda / 10.0 : 0.0;
        }
        Eigen::MatrixXd A = H.topLeftCorner(nvar, nvar);
        A.diagonal() *= 1.0 + lambda;
        Eigen::VectorXd delta = A.ldlt().solve(g.head(nvar));
        if (!delta.allFinite()) break;
        // A gain step beyond 20 % is a bad linearisation, not an illumination change.
        if (joint_gain && std::abs(delta(it_gain)) > 0.2) delta *= 0.2 / std::abs(delta(it_gain));
        if (moment_gain && ev.visible >= 10) {
          *a = ev.moment_gain;
          *b = ev.moment_offset;
        }
        const Rigid3d next = ExpSE3(delta.head<6>()) * *T;
        Eigen::Vector3d next_n = *normal;
        if (tilt) {
          const PlaneTilt at = MakeTilt(*normal);
          next_n = (at.normal + delta(it_tilt) * at.b1 + delta(it_tilt + 1) * at.b2).normalized();
        }
        const double shift = VertexShift(*T, *normal, next, next_n);
        *T = next;
        *normal = next_n;
        if (joint_gain) {
          // a·I₁ + b = a·(I₁ − m) + (b + a·m): the step is in (a, b + a·m).
          *a += delta(it_gain);
          *b += delta(it_gain + 1) - p.mean_i0 * delta(it_gain);
        }
        if (shift < options.convergence_px * lv.scale) {
          ++it;
          break;
        }
      }
      step->level_iterations.push_back(it);
      step->iterations += it;
    }
    // Visibility and residual at full resolution at the final pose.
    const PlaneTilt pt = MakeTilt(*normal);
    const Evaluation fin =
        Accumulate(levels[0], points[0], *T, *a, *b, 0.0, false, tilt ? &pt : nullptr, nullptr, nullptr, &abs_res);
    step->visible = fin.visible;
    step->residual_rms_dn = fin.rms;
    if (tilt) step->plane_tilt_deg = TiltAngles(*normal) * (180.0 / std::numbers::pi);
  }
};

MonoVisualOdometry::MonoVisualOdometry(const PinholeCamera& camera, const GroundPatch& seed_patch,
                                       const MonoVoOptions& options)
    : state_(std::make_unique<State>(camera, seed_patch, options)) {
  options.Check();
  if (camera.HasDistortion()) {
    throw Error("mono camera", "distortion", "undistorted images and a camera without distortion");
  }
}

MonoVisualOdometry::~MonoVisualOdometry() = default;

void MonoVisualOdometry::set_rover_from_camera(const Rigid3d& rover_from_camera) {
  State& s = *state_;
  s.travel_direction = rover_from_camera.rotation.conjugate() * Eigen::Vector3d::UnitX();
  s.up = rover_from_camera.rotation.conjugate() * Eigen::Vector3d::UnitZ();
}

int64_t MonoVisualOdometry::reference_id() const { return state_->has_reference ? state_->reference_id : -1; }

// The model always lies at its seed pose in the reference camera frame.
const GroundPatch& MonoVisualOdometry::patch() const { return state_->seed; }

MonoVoStep MonoVisualOdometry::Process(int64_t id, const cv::Mat& image, const std::optional<Rigid3d>& prior) {
  const Stopwatch::TimePoint t0 = Stopwatch::Now();
  State& s = *state_;
  MonoVoStep step;
  step.reference_id = reference_id();
  auto done = [&] {
    step.ms_total = MsSince(t0);
    return step;
  };
  if (image.empty() || image.type() != CV_8UC1) {
    step.reason = "unreadable frame";
    ++s.frames_since_good;
    s.lost = true;
    return done();
  }
  if (image.cols != s.camera.width() || image.rows != s.camera.height()) {
    // A frame of another size is a bad frame like an unreadable one (the
    // runner refuses a dataset none of whose frames has the calibrated size).
    step.reason = fmt::format("image of {}x{} px, calibrated {}x{}", image.cols, image.rows, s.camera.width(),
                              s.camera.height());
    ++s.frames_since_good;
    s.lost = true;
    return done();
  }
  if (ImageStddev(image) < s.options.min_image_stddev) {
    step.reason = "black or featureless frame";
    ++s.frames_since_good;
    s.lost = true;
    return done();
  }
  BuildLevels(image, s.camera, s.options.pyramid_levels, s.options.blur_sigma_px, &s.levels);
  const std::vector<Level>& levels = s.levels;
  if (!s.has_reference) {
    std::string why;
    if (s.Seed(levels, id, &why)) {
      step.first = true;
      step.reseeded = true;
      step.points = static_cast<int>(s.points[0].size());
      s.frames_since_good = 1;
    } else {
      step.reason = why;
    }
    return done();
  }
  step.points = static_cast<int>(s.points[0].size());

  // Initial estimate: the prior, else the last motion extrapolated over the gap.
  Rigid3d T = s.cur_from_ref;
  if (prior) {
    T = prior->Inverse();
  } else if (s.velocity) {
    for (int k = 0; k < s.frames_since_good; ++k) T = *s.velocity * T;
  }
  double a = s.gain, b = s.offset;
  // Without a prior or a motion history (the first step, or after a
  // failure), the estimate runs from the best few starts of the search grid
  // (translations along the direction of travel, turns about the up axis)
  // and keeps the best fit.
  struct Fit {
    MonoVoStep step;
    Rigid3d T;
    double a = 1.0, b = 0.0;
    Eigen::Vector3d normal;
  };
  const auto better = [&](const Fit& x, const Fit& y) {
    if (s.EnoughVisible(x.step) != s.EnoughVisible(y.step)) return s.EnoughVisible(x.step);
    return x.step.residual_rms_dn < y.step.residual_rms_dn;
  };
  const auto best_fit = [&](const std::vector<Rigid3d>& starts) {
    std::optional<Fit> best;
    int iterations = 0;
    for (const Rigid3d& from : starts) {
      Fit f{step, from, a, b, s.seed.plane.normal};
      f.step.iterations = 0;
      s.Estimate(levels, &f.T, &f.a, &f.b, &f.normal, &f.step);
      iterations += f.step.iterations;
      if (!best || better(f, *best)) best = std::move(f);
    }
    best->step.iterations = iterations;
    return *best;
  };
  const bool can_search = s.travel_direction && s.options.search_range > 0;
  std::vector<Rigid3d> starts = {T};
  if (!prior && (!s.velocity || s.lost) && can_search) {
    // After a failure the extrapolated motion may be wrong: rest too.
    std::vector<Rigid3d> centres = {T};
    if (s.lost) centres.push_back(Rigid3d());
    starts = s.SearchStarts(levels, centres, *s.travel_direction, s.up, kSearchStarts);
    step.searched = true;
  }
  Fit fit = best_fit(starts);
  // A residual well above the recent steps' is a wrong basin more often
  // than a changed scene: estimate again from the searched starts and keep
  // the better fit.
  if (s.options.retry_outliers && !step.searched && can_search && s.typical_rms > 0.0 &&
      fit.step.residual_rms_dn > kRetryResidualFactor * s.typical_rms) {
    Fit again = best_fit(s.SearchStarts(levels, {T}, *s.travel_direction, s.up, kSearchStarts));
    again.step.searched = true;
    const int total = fit.step.iterations + again.step.iterations;
    if (better(again, fit)) fit = std::move(again);
    fit.step.retried = true;
    fit.step.iterations = total;
  }
  step = fit.step;
  T = fit.T;
  a = fit.a;
  b = fit.b;
  const Eigen::Vector3d normal = fit.normal;
  step.gain = a;
  step.offset_dn = b;

  if (!s.EnoughVisible(step)) {
    step.reason = fmt::format("the surface model left the view: {} of {} observation points visible", step.visible, step.points);
  } else if (!(step.residual_rms_dn <= s.options.max_residual_dn) || !std::isfinite(a) || !(a > 0.2 && a < 5.0)) {
    step.reason = fmt::format("no convergence: residual RMS {:.1f} DN (> {}), gain {:.2f}", step.residual_rms_dn,
                              s.options.max_residual_dn, a);
  } else {
    step.ok = true;
  }

  if (step.ok) {
    const Rigid3d prev = s.cur_from_ref;
    // Constant-velocity model over one frame: cur_from_prev averaged over the gap.
    Rigid3d v = T * prev.Inverse();
    if (s.frames_since_good > 1) v = ExpSE3(LogSE3(v) / s.frames_since_good);
    s.velocity = v;
    s.frames_since_good = 1;
    s.cur_from_ref = T;
    s.gain = a;
    s.offset = b;
    s.typical_rms = s.typical_rms > 0.0 ? 0.7 * s.typical_rms + 0.3 * step.residual_rms_dn : step.residual_rms_dn;
    step.motion = T.Inverse();
    s.lost = false;
    // Re-seed when a vertex has left the view, or when the model's image
    // would be scaled too much at the next frame if the motion goes on (a
    // forward-looking camera closing in on the model): the stored points
    // and gradients no longer describe it there.
    const double scale = s.ModelImageScale(v * T, normal);
    if (!s.VerticesInView(T, normal) || !(std::max(scale, 1.0 / scale) <= kMaxModelScaleChange)) {
      std::string why;
      if (s.Seed(levels, id, &why)) step.reseeded = true;
    }
  } else {
    ++s.frames_since_good;
    s.lost = true;
    // The frame's pose comes from the caller's fallback; measure the next
    // frames against it when it can carry a model.
    std::string why;
    if (s.Seed(levels, id, &why)) {
      step.reseeded = true;
      s.frames_since_good = 1;
    }
  }
  return done();
}

}  // namespace traverse
