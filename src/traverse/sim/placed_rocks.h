// A surface with hand-placed rocks on top of another one: the designated
// science target of the target-approach scenario, or test objects with
// exactly known geometry. Each rock is the upper half of an ellipsoid whose
// centre sits `embed_fraction` of its height below the ground at its centre,
// so it rests in the ground without floating edges. Its albedo carries a
// fractal mineral texture at every scale a camera approaching it resolves,
// as real rocks do (a target can then be tracked on its own texture).
#pragma once

#include <vector>

#include "traverse/sim/noise.h"
#include "traverse/sim/surface.h"

namespace traverse::sim {

struct PlacedRock {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();  // site x, y [m]
  double semi_axis_a_m = 0.15;  // along `yaw_rad` [m], > 0
  double semi_axis_b_m = 0.12;  // across [m], > 0
  double height_m = 0.15;       // semi-axis c above the ellipsoid centre [m], > 0
  double yaw_rad = 0.0;
  double albedo = 0.45;         // mean albedo, in (0, 1), modulated by the rock's texture
  double embed_fraction = 0.2;  // in [0, 0.9)
};

class SurfaceWithPlacedRocks : public Surface {
 public:
  // `base` must outlive this object. Throws Error for invalid rocks.
  SurfaceWithPlacedRocks(const Surface& base, std::vector<PlacedRock> rocks);

  Bounds2d bounds() const override { return base_.bounds(); }
  double Height(double x, double y) const override;
  double SmoothHeight(double x, double y) const override { return base_.SmoothHeight(x, y); }
  Eigen::Vector2d SmoothGradient(double x, double y) const override { return base_.SmoothGradient(x, y); }
  double Albedo(double x, double y) const override;
  double FilteredAlbedo(double x, double y, double footprint_m) const override;
  Eigen::Vector3d Normal(double x, double y) const override;
  std::optional<double> IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                     double max_range) const override;
  bool Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range) const override;
  std::vector<TroughSegment> Troughs() const override { return base_.Troughs(); }
  std::vector<Rock> Rocks() const override;
  Bounds2d Domain() const override { return base_.Domain(); }
  double HeightBound(double x0, double y0, double x1, double y1) const override;
  // The base's grid, with the samples under a placed rock's footprint taken from this surface.
  void SampleGrid(double x0, double y0, double spacing, int nx, int ny, float* z, float* gx, float* gy,
                  float* albedo) const override;

  const std::vector<PlacedRock>& placed_rocks() const { return rocks_; }
  // Site-frame centre of the ellipsoid of rock i (its base is below it).
  Eigen::Vector3d RockCenter(size_t i) const;
  // The highest point of rock i (the natural "target point" of a designated rock).
  Eigen::Vector3d RockTop(size_t i) const;

 private:
  // Index of the rock whose upper surface is highest at (x, y), with that
  // height, or -1 where no rock rises above the base.
  int RockAt(double x, double y, double* z) const;
  std::optional<double> IntersectRocks(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                       double max_range) const;

  const Surface& base_;
  std::vector<PlacedRock> rocks_;
  std::vector<double> center_z_;
  // Per rock: its mineral texture, fractal from 6 cm down to 2 mm (albedo
  // multiplied by exp(0.5 · value), prefiltered to the footprint).
  std::vector<Fbm> texture_;
};

}  // namespace traverse::sim
