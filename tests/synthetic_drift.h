// A synthetic odometry error model applied to a ground-truth trajectory, for
// testing evaluation against known answers (tests/cli_eval_test.cc).
//
// Each relative motion between consecutive poses (body frame) is corrupted:
// its translation is scaled by (1 + scale_error), a heading (yaw about body z)
// bias proportional to the distance of the step is added, plus seeded random
// walk noise in translation and rotation (util/random.h: the same with every
// standard library); the corrupted steps are composed again from the first
// pose. With only scale_error set, the estimate is exactly
// p_est = p0 + (1 + s) (p_gt - p0) — the closed form tests use.
#pragma once

#include <cstdint>

#include "traverse/geometry/trajectory.h"

namespace traverse {

struct DriftModel {
  // Relative error in the length of every step (0.01: 1 % too long).
  double scale_error = 0.0;
  // Yaw bias about the body z axis, in degrees per metre travelled.
  double heading_drift_deg_per_m = 0.0;
  // Standard deviation of translation noise per step, in m per √m travelled.
  double translation_noise_m_per_sqrt_m = 0.0;
  // Standard deviation of rotation noise per step, in degrees per √m travelled.
  double rotation_noise_deg_per_sqrt_m = 0.0;
  uint64_t seed = 0;
};

Trajectory ApplyDrift(const Trajectory& groundtruth, const DriftModel& model);

}  // namespace traverse
