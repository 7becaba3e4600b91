#include "synthetic_drift.h"

#include <cmath>
#include <numbers>

#include "traverse/geometry/se3.h"
#include "traverse/util/random.h"

namespace traverse {

Trajectory ApplyDrift(const Trajectory& groundtruth, const DriftModel& model) {
  Trajectory out;
  if (groundtruth.empty()) return out;
  Rng rng(model.seed);  // the same noise with every standard library
  constexpr double kDegToRad = std::numbers::pi / 180.0;

  Rigid3d pose = groundtruth.front().pose;
  out.Add(groundtruth.front().t, pose);
  for (size_t i = 1; i < groundtruth.size(); ++i) {
    const Rigid3d step = groundtruth[i - 1].pose.Inverse() * groundtruth[i].pose;
    const double length = step.translation.norm();
    Rigid3d corrupted(step.rotation, (1.0 + model.scale_error) * step.translation);
    const double yaw = model.heading_drift_deg_per_m * kDegToRad * length;
    corrupted.rotation = (corrupted.rotation * ExpSO3(Eigen::Vector3d(0, 0, yaw))).normalized();
    if (model.translation_noise_m_per_sqrt_m > 0.0 || model.rotation_noise_deg_per_sqrt_m > 0.0) {
      const double s = std::sqrt(length);
      Vector6d xi;
      for (int k = 0; k < 3; ++k) xi(k) = model.translation_noise_m_per_sqrt_m * s * rng.Normal();
      for (int k = 3; k < 6; ++k) xi(k) = model.rotation_noise_deg_per_sqrt_m * kDegToRad * s * rng.Normal();
      corrupted = corrupted * ExpSE3(xi);
    }
    pose = pose * corrupted;
    out.Add(groundtruth[i].t, pose);
  }
  return out;
}

}  // namespace traverse
