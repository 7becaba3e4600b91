#include "traverse/sim/placed_rocks.h"

#include <cmath>
#include <limits>

#include "traverse/util/error.h"

namespace traverse::sim {
namespace {

// Rock-local coordinates (u along the a axis, v along b) of a site point.
Eigen::Vector2d Local(const PlacedRock& r, const Eigen::Vector2d& xy) {
  const Eigen::Vector2d d = xy - r.center;
  const double c = std::cos(r.yaw_rad), s = std::sin(r.yaw_rad);
  return {c * d.x() + s * d.y(), -s * d.x() + c * d.y()};
}

// A mottled surface texture for the rock, in [-1, 1]: a few incommensurate
// sinusoids in rock-local coordinates (centimetre to decimetre scale).
double Mottle(const Eigen::Vector2d& uv) {
  return (std::sin(41.0 * uv.x() + 3.0 * uv.y()) * std::cos(37.0 * uv.y() - 1.0) +
          0.6 * std::sin(97.0 * uv.x() - 83.0 * uv.y() + 0.5) + 0.4 * std::cos(173.0 * uv.y() + 151.0 * uv.x())) /
         2.0;
}

}  // namespace

SurfaceWithPlacedRocks::SurfaceWithPlacedRocks(const Surface& base, std::vector<PlacedRock> rocks)
    : base_(base), rocks_(std::move(rocks)) {
  for (size_t i = 0; i < rocks_.size(); ++i) {
    const PlacedRock& r = rocks_[i];
    const std::string field = "rocks[" + std::to_string(i) + "]";
    if (!(r.semi_axis_a_m > 0 && r.semi_axis_b_m > 0 && r.height_m > 0)) {
      throw Error("PlacedRock", field, "positive semi-axes and height");
    }
    if (!(r.albedo > 0 && r.albedo < 1)) throw Error("PlacedRock", field + ".albedo", "a value in (0, 1)");
    if (!(r.embed_fraction >= 0 && r.embed_fraction < 0.9)) {
      throw Error("PlacedRock", field + ".embed_fraction", "a value in [0, 0.9)");
    }
    center_z_.push_back(base_.Height(r.center.x(), r.center.y()) - r.embed_fraction * r.height_m);
    texture_.emplace_back(FbmOptions{.wavelength_m = 0.06, .octaves = 6, .lacunarity = 2.0, .gain = 0.7},
                          0x70c4ULL + 7919ULL * i);
  }
}

Eigen::Vector3d SurfaceWithPlacedRocks::RockCenter(size_t i) const {
  return {rocks_[i].center.x(), rocks_[i].center.y(), center_z_[i]};
}

Eigen::Vector3d SurfaceWithPlacedRocks::RockTop(size_t i) const {
  return RockCenter(i) + Eigen::Vector3d(0, 0, rocks_[i].height_m);
}

int SurfaceWithPlacedRocks::RockAt(double x, double y, double* z) const {
  int best = -1;
  double best_z = -std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < rocks_.size(); ++i) {
    const PlacedRock& r = rocks_[i];
    const Eigen::Vector2d uv = Local(r, {x, y});
    const double q = 1.0 - std::pow(uv.x() / r.semi_axis_a_m, 2) - std::pow(uv.y() / r.semi_axis_b_m, 2);
    if (q <= 0) continue;
    const double zr = center_z_[i] + r.height_m * std::sqrt(q);
    if (zr > best_z) {
      best_z = zr;
      best = static_cast<int>(i);
    }
  }
  if (best >= 0 && best_z > base_.Height(x, y)) {
    *z = best_z;
    return best;
  }
  return -1;
}

double SurfaceWithPlacedRocks::Height(double x, double y) const {
  double z = 0.0;
  return RockAt(x, y, &z) >= 0 ? z : base_.Height(x, y);
}

double SurfaceWithPlacedRocks::Albedo(double x, double y) const { return FilteredAlbedo(x, y, 0.0); }

double SurfaceWithPlacedRocks::FilteredAlbedo(double x, double y, double footprint_m) const {
  double z = 0.0;
  const int i = RockAt(x, y, &z);
  if (i < 0) return base_.FilteredAlbedo(x, y, footprint_m);
  const PlacedRock& r = rocks_[static_cast<size_t>(i)];
  const double texture = std::exp(0.5 * texture_[static_cast<size_t>(i)].FilteredValue(x, y, footprint_m));
  return std::clamp(r.albedo * texture * (1.0 + 0.2 * Mottle(Local(r, {x, y}))), 0.01, 0.99);
}

Eigen::Vector3d SurfaceWithPlacedRocks::Normal(double x, double y) const {
  double z = 0.0;
  const int i = RockAt(x, y, &z);
  if (i < 0) return base_.Normal(x, y);
  // Gradient of the ellipsoid (u/a)² + (v/b)² + (w/c)² = 1 at the point, in site axes.
  const PlacedRock& r = rocks_[static_cast<size_t>(i)];
  const Eigen::Vector2d uv = Local(r, {x, y});
  const double w = z - center_z_[static_cast<size_t>(i)];
  const double gu = uv.x() / (r.semi_axis_a_m * r.semi_axis_a_m), gv = uv.y() / (r.semi_axis_b_m * r.semi_axis_b_m);
  const double c = std::cos(r.yaw_rad), s = std::sin(r.yaw_rad);
  return Eigen::Vector3d(c * gu - s * gv, s * gu + c * gv, w / (r.height_m * r.height_m)).normalized();
}

std::optional<double> SurfaceWithPlacedRocks::IntersectRocks(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                                             double max_range) const {
  std::optional<double> best;
  for (size_t i = 0; i < rocks_.size(); ++i) {
    const PlacedRock& r = rocks_[i];
    // Ray in rock-local, unit-sphere coordinates.
    const double c = std::cos(r.yaw_rad), s = std::sin(r.yaw_rad);
    const Eigen::Vector3d o = origin - RockCenter(i);
    const Eigen::Vector3d scale(1.0 / r.semi_axis_a_m, 1.0 / r.semi_axis_b_m, 1.0 / r.height_m);
    const Eigen::Vector3d ol(c * o.x() + s * o.y(), -s * o.x() + c * o.y(), o.z());
    const Eigen::Vector3d dl(c * dir.x() + s * dir.y(), -s * dir.x() + c * dir.y(), dir.z());
    const Eigen::Vector3d os = ol.cwiseProduct(scale), ds = dl.cwiseProduct(scale);
    const double a = ds.squaredNorm(), b = 2 * os.dot(ds), cc = os.squaredNorm() - 1.0;
    const double disc = b * b - 4 * a * cc;
    if (disc < 0) continue;
    const double sq = std::sqrt(disc);
    for (double t : {(-b - sq) / (2 * a), (-b + sq) / (2 * a)}) {
      if (t < 0 || t > max_range) continue;
      const Eigen::Vector3d p = origin + t * dir;
      if (p.z() < center_z_[i]) continue;  // lower half: inside the ground
      if (p.z() < base_.Height(p.x(), p.y())) continue;
      if (!best || t < *best) best = t;
      break;
    }
  }
  return best;
}

std::optional<double> SurfaceWithPlacedRocks::IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                                           double max_range) const {
  const std::optional<double> rock = IntersectRocks(origin, dir, max_range);
  const std::optional<double> ground = base_.IntersectRay(origin, dir, rock ? *rock : max_range);
  if (ground && (!rock || *ground < *rock)) return ground;
  return rock;
}

bool SurfaceWithPlacedRocks::Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                      double max_range) const {
  return IntersectRocks(origin, dir, max_range).has_value() || base_.Occluded(origin, dir, max_range);
}

double SurfaceWithPlacedRocks::HeightBound(double x0, double y0, double x1, double y1) const {
  double z = base_.HeightBound(x0, y0, x1, y1);
  for (size_t i = 0; i < rocks_.size(); ++i) {
    const PlacedRock& r = rocks_[i];
    const double reach = std::max(r.semi_axis_a_m, r.semi_axis_b_m);
    if (r.center.x() + reach < x0 || r.center.x() - reach > x1 || r.center.y() + reach < y0 ||
        r.center.y() - reach > y1) {
      continue;
    }
    z = std::max(z, center_z_[i] + r.height_m);
  }
  return z;
}

void SurfaceWithPlacedRocks::SampleGrid(double x0, double y0, double spacing, int nx, int ny, float* z, float* gx,
                                        float* gy, float* albedo) const {
  base_.SampleGrid(x0, y0, spacing, nx, ny, z, gx, gy, albedo);
  for (const PlacedRock& r : rocks_) {
    const double reach = std::max(r.semi_axis_a_m, r.semi_axis_b_m);
    const int i0 = std::max(0, static_cast<int>(std::floor((r.center.x() - reach - x0) / spacing)));
    const int i1 = std::min(nx - 1, static_cast<int>(std::ceil((r.center.x() + reach - x0) / spacing)));
    const int j0 = std::max(0, static_cast<int>(std::floor((r.center.y() - reach - y0) / spacing)));
    const int j1 = std::min(ny - 1, static_cast<int>(std::ceil((r.center.y() + reach - y0) / spacing)));
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) {
        const double x = x0 + i * spacing, y = y0 + j * spacing;
        double top = 0.0;
        if (RockAt(x, y, &top) >= 0) SampleInto(x, y, spacing, static_cast<size_t>(j) * nx + i, z, gx, gy, albedo);
      }
    }
  }
}

std::vector<Rock> SurfaceWithPlacedRocks::Rocks() const {
  std::vector<Rock> out = base_.Rocks();
  for (size_t i = 0; i < rocks_.size(); ++i) {
    const PlacedRock& r = rocks_[i];
    out.push_back({r.center, std::sqrt(r.semi_axis_a_m * r.semi_axis_b_m),
                   center_z_[i] + r.height_m - base_.Height(r.center.x(), r.center.y()), r.albedo});
  }
  return out;
}

}  // namespace traverse::sim
