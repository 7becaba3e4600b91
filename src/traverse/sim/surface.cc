#include "traverse/sim/surface.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace traverse::sim {

Eigen::Vector3d Surface::Normal(double x, double y) const {
  constexpr double h = 1e-3;  // [m]
  const double dzdx = (Height(x + h, y) - Height(x - h, y)) / (2 * h);
  const double dzdy = (Height(x, y + h) - Height(x, y - h)) / (2 * h);
  return Eigen::Vector3d(-dzdx, -dzdy, 1.0).normalized();
}

std::optional<double> Surface::IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                            double max_range) const {
  // March in steps of 1 cm (finer than any feature a test surface has), then
  // bisect the bracketing step to 1e-9 m.
  constexpr double kStep = 0.01;
  auto above = [&](double s) {
    const Eigen::Vector3d p = origin + s * dir;
    return p.z() - Height(p.x(), p.y());
  };
  double prev = 0.0;
  if (above(0.0) <= 0.0) return std::nullopt;  // starts below the surface
  for (double s = kStep; s <= max_range + kStep; s += kStep) {
    const double f = above(s);
    if (f <= 0.0) {
      double lo = prev, hi = s;
      for (int i = 0; i < 60 && hi - lo > 1e-9; ++i) {
        const double mid = 0.5 * (lo + hi);
        (above(mid) > 0.0 ? lo : hi) = mid;
      }
      const double hit = 0.5 * (lo + hi);
      return hit <= max_range ? std::optional<double>(hit) : std::nullopt;
    }
    prev = s;
  }
  return std::nullopt;
}

double Surface::HeightBound(double, double, double, double) const {
  return std::numeric_limits<double>::infinity();
}

void Surface::HeightAndGradientAt(double x, double y, double* z, Eigen::Vector2d* gradient) const {
  *z = Height(x, y);
  const Eigen::Vector3d n = Normal(x, y);
  const double nz = std::max(n.z(), 1e-3);  // vertical walls: a steep, finite slope
  *gradient = Eigen::Vector2d(-n.x() / nz, -n.y() / nz);
}

void Surface::SampleGrid(double x0, double y0, double spacing, int nx, int ny, float* z, float* gx, float* gy,
                         float* albedo) const {
  for (int j = 0; j < ny; ++j) {
    const double y = y0 + j * spacing;
    for (int i = 0; i < nx; ++i) {
      const double x = x0 + i * spacing;
      SampleInto(x, y, spacing, static_cast<size_t>(j) * nx + i, z, gx, gy, albedo);
    }
  }
}

void Surface::SampleInto(double x, double y, double spacing, size_t k, float* z, float* gx, float* gy,
                         float* albedo) const {
  double h = 0.0;
  Eigen::Vector2d g;
  HeightAndGradientAt(x, y, &h, &g);
  z[k] = static_cast<float>(h);
  gx[k] = static_cast<float>(g.x());
  gy[k] = static_cast<float>(g.y());
  albedo[k] = static_cast<float>(FilteredAlbedo(x, y, spacing));
}

double PlaneSurface::HeightBound(double x0, double y0, double x1, double y1) const {
  return z0_ + std::max(gx_ * x0, gx_ * x1) + std::max(gy_ * y0, gy_ * y1);
}

double PlaneSurface::Albedo(double x, double y) const {
  // A sum of incommensurate sinusoids from 2 m down to 5 mm wavelength:
  // texture at every scale, deterministic and continuous.
  double a = 0.0, amplitude = 0.5, norm = 0.0;
  double kx = 3.1, ky = 2.3;
  for (int octave = 0; octave < 9; ++octave) {
    a += amplitude * std::sin(kx * x + 0.7 * octave) * std::cos(ky * y - 1.3 * octave);
    norm += amplitude;
    amplitude *= 0.7;
    const double kx_next = 1.93 * kx + 0.37 * ky, ky_next = 1.87 * ky - 0.29 * kx;
    kx = kx_next;
    ky = ky_next;
  }
  return 0.35 + 0.25 * a / norm;
}

}  // namespace traverse::sim
