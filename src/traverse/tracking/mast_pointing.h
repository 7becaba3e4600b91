// Pan/tilt pointing of a mast head (io/dataset.h MastConfig): the angles that
// put a point on the head's boresight, as the rover re-centres a tracked
// target before its next step.
//
//   auto [az, el] = PointMastAt(*dataset.mast, p_in_rover);
#pragma once

#include <utility>

#include <Eigen/Core>

#include "traverse/io/dataset.h"

namespace traverse {

// Azimuth (about the rover's z, positive left) and elevation (positive up)
// [rad] that align the head's boresight (its x axis) with `p_in_rover`,
// seen from the head's rotation centre.
std::pair<double, double> PointMastAt(const MastConfig& mast, const Eigen::Vector3d& p_in_rover);

}  // namespace traverse
