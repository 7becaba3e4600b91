// Stereo VO from the Devon Island match files (io/devon.h): each step's
// motion estimated from the precomputed stereo + temporal matches
// (EstimateStereoStep, motion_estimation.h), without images.
//
//   OdometryReport report = RunDevonOdometry(ReadDevonSequence(dir), StereoStepOptions{});
//
// The files carry no camera mounting, so the rover frame is the rectified
// left camera levelled by the median direction of travel (a pushcart moves
// along the ground on average): rover x forward along the optical axis
// pitched by that angle, z up (DevonRoverFromCamera). Frame k is written at
// t = k. A step without a motion falls back to constant velocity (the files
// have no wheels).
#pragma once

#include "traverse/geometry/rigid3.h"
#include "traverse/io/devon.h"
#include "traverse/odometry/motion_estimation.h"
#include "traverse/odometry/odometry_report.h"

namespace traverse {

// rover_from_camera of the Devon rover frame: the forward camera's axes
// (RoverFromForwardCameraRotation) turned by `pitch_rad` about the rover's
// y axis, so that the median direction of travel is level.
Rigid3d DevonRoverFromCamera(double pitch_rad);

OdometryReport RunDevonOdometry(const DevonSequence& sequence, const StereoStepOptions& options);

}  // namespace traverse
