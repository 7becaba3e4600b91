// The ground surface as the simulator's components see it. Terrain
// (terrain.h) implements it for the Mars-analogue scenes; simple analytic
// surfaces implement it for tests with closed-form answers.
//
// Frame: the site frame of the scene, x east, y north, z up, metres. The
// rover's world frame F0 (DESIGN.md) is the rover body at its first pose in
// this frame; the simulator converts.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <optional>
#include <vector>

namespace traverse::sim {

// A straight piece of a polygon trough (a crack between patterned-ground
// cells): the centre line from a to b, depth below the surrounding ground and
// full width. Ice wedges lie beneath troughs (gpr_sim.h).
struct TroughSegment {
  Eigen::Vector2d a = Eigen::Vector2d::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  double depth_m = 0.0;
  double width_m = 0.0;
};

// A rock: a half-ellipsoid-like boulder resting on the ground.
struct Rock {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double radius_m = 0.0;   // horizontal (for an elliptical footprint: the equal-area radius √(a·b))
  double height_m = 0.0;   // above the local ground
  double albedo = 0.3;
  // Elliptical footprint, where known (Terrain): semi-axes a >= b [m] and the
  // direction of the major axis, counter-clockwise from +x [rad]. Zero semi-axes
  // mean a circular footprint of radius_m.
  double semi_major_m = 0.0;
  double semi_minor_m = 0.0;
  double orientation_rad = 0.0;
};

struct Bounds2d {
  double x_min = 0.0, x_max = 0.0, y_min = 0.0, y_max = 0.0;
  bool Contains(double x, double y) const { return x >= x_min && x <= x_max && y >= y_min && y <= y_max; }
};

class Surface {
 public:
  virtual ~Surface() = default;

  // Where the surface is defined.
  virtual Bounds2d bounds() const = 0;
  // Height of the visible surface (with rocks and fine roughness) [m].
  virtual double Height(double x, double y) const = 0;
  // The surface the rover body rests on: the large-scale topography without
  // rocks and roughness finer than a wheel, smooth (C¹) so that simulated
  // IMU data are well defined [m].
  virtual double SmoothHeight(double x, double y) const = 0;
  // Gradient (dz/dx, dz/dy) of SmoothHeight.
  virtual Eigen::Vector2d SmoothGradient(double x, double y) const = 0;
  // Diffuse albedo of the visible surface in [0, 1], continuous in (x, y).
  virtual double Albedo(double x, double y) const = 0;
  // Unit normal of the visible surface (finite differences by default).
  virtual Eigen::Vector3d Normal(double x, double y) const;
  // Distance along the unit direction `dir` from `origin` to the first
  // intersection with the visible surface within `max_range` metres, or
  // nullopt. The default marches and refines by bisection on Height();
  // Terrain overrides it with a fast exact-to-the-model method.
  virtual std::optional<double> IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                             double max_range) const;
  // Polygon troughs and rocks, for the subsurface model and ground truth.
  virtual std::vector<TroughSegment> Troughs() const { return {}; }
  virtual std::vector<Rock> Rocks() const { return {}; }

  // For renderers. Albedo averaged over a ground footprint of about
  // `footprint_m` (a pixel's size on the ground), so that detail finer than a
  // pixel does not alias; the default ignores the footprint.
  virtual double FilteredAlbedo(double x, double y, double footprint_m) const { return Albedo(x, y); }
  // True if the ray from `origin` along the unit `dir` meets the visible
  // surface within `max_range` metres (shadow rays); the default asks
  // IntersectRay(), Terrain answers without refining the hit.
  virtual bool Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range) const {
    return IntersectRay(origin, dir, max_range).has_value();
  }

  // For renderers that bake the surface into height-field tiles
  // (baked_surface.h). Where rays can meet the surface: bounds() by default.
  virtual Bounds2d Domain() const { return bounds(); }
  // A certified upper bound of Height over [x0, x1] × [y0, y1]; +inf (no
  // bound known) by default.
  virtual double HeightBound(double x0, double y0, double x1, double y1) const;
  // Height and its gradient (dz/dx, dz/dy) at (x, y); by default from
  // Height() and Normal().
  virtual void HeightAndGradientAt(double x, double y, double* z, Eigen::Vector2d* gradient) const;
  // nx × ny samples at (x0 + i spacing, y0 + j spacing), row-major j nx + i:
  // height, gradient and FilteredAlbedo(x, y, spacing). By default from
  // HeightAndGradientAt and FilteredAlbedo; a surface may answer a whole
  // grid faster, with values independent of how the grid is chosen (so a
  // grid may be sampled in bands of rows by several threads).
  virtual void SampleGrid(double x0, double y0, double spacing, int nx, int ny, float* z, float* gx, float* gy,
                          float* albedo) const;

 protected:
  // One sample of SampleGrid's default, stored at index k.
  void SampleInto(double x, double y, double spacing, size_t k, float* z, float* gx, float* gy, float* albedo) const;
};

// A plane z = z0 + gx x + gy y with a smooth, multi-scale albedo pattern:
// for tests with exact answers (flat-ground VO, GPR geometry).
class PlaneSurface : public Surface {
 public:
  PlaneSurface(Bounds2d bounds, double z0 = 0.0, double gx = 0.0, double gy = 0.0)
      : bounds_(bounds), z0_(z0), gx_(gx), gy_(gy) {}
  Bounds2d bounds() const override { return bounds_; }
  double Height(double x, double y) const override { return z0_ + gx_ * x + gy_ * y; }
  double SmoothHeight(double x, double y) const override { return Height(x, y); }
  Eigen::Vector2d SmoothGradient(double, double) const override { return {gx_, gy_}; }
  double Albedo(double x, double y) const override;
  Eigen::Vector3d Normal(double, double) const override { return Eigen::Vector3d(-gx_, -gy_, 1.0).normalized(); }
  double HeightBound(double x0, double y0, double x1, double y1) const override;

 private:
  Bounds2d bounds_;
  double z0_, gx_, gy_;
};

}  // namespace traverse::sim
