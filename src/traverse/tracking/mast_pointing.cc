#include "traverse/tracking/mast_pointing.h"

#include <cmath>

namespace traverse {

std::pair<double, double> PointMastAt(const MastConfig& mast, const Eigen::Vector3d& p_in_rover) {
  const Eigen::Vector3d p = mast.rover_from_mast.Inverse() * p_in_rover;
  return {std::atan2(p.y(), p.x()), std::atan2(p.z(), std::hypot(p.x(), p.y()))};
}

}  // namespace traverse
