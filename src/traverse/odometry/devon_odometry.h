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

#include <vector>

#include "traverse/geometry/rigid3.h"
#include "traverse/io/devon.h"
#include "traverse/odometry/motion_estimation.h"
#include "traverse/odometry/odometry_report.h"

namespace traverse {

// rover_from_camera of the Devon rover frame: the forward camera's axes
// (RoverFromForwardCameraRotation) turned by `pitch_rad` about the rover's
// y axis, so that the median direction of travel is level.
Rigid3d DevonRoverFromCamera(double pitch_rad);

// The two stereo frames of a step's match quads: (uL1, vL1, uR1, vR1) into
// frame1, (uL2, vL2, uR2, vR2) into frame2, for EstimateStereoStep.
void SplitMatchQuads(const std::vector<MatchQuad>& matches, std::vector<StereoObservation>* frame1,
                     std::vector<StereoObservation>* frame2);

OdometryReport RunDevonOdometry(const DevonSequence& sequence, const StereoStepOptions& options);

}  // namespace traverse
