// The Devon Island rover matches (UTIAS, Devon Island 2009; Furgale, Carle,
// Enright & Barfoot 2012, "The Devon Island rover navigation dataset", IJRR
// 31(6)), in the layout of docs/formats/devon.md:
//
//   calibration.json                      rectified pinhole pair: baseline_m, focal_px,
//                                         cu_px, cv_px, width, height
//   images/grey-rectified-left-NNNNNN.pgm rectified left frames (binary PGM)
//   matches/AAAAAA_BBBBBB.csv             for each consecutive pair of frames A → B:
//                                         uL1,vL1,uR1,vR1,uL2,vL2,uR2,vR2 per match
//
//   DevonSequence seq = ReadDevonSequence("../shared/data/devon_island");
//   for (const StepMatches& step : seq.steps) {
//     // step.matches[k]: the same scene point in frame step.from_id (…1) and step.to_id (…2)
//   }
//
// Every problem in the folder is a traverse::Error naming the file, the field
// (or line and column) and what was expected.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "traverse/camera/pinhole.h"
#include "traverse/camera/stereo_rig.h"

namespace traverse {

// calibration.json: the rectified pair (both cameras share the intrinsics;
// the right camera centre is baseline_m along +x of the left camera).
struct DevonCalibration {
  double baseline_m = 0.0;  // > 0
  double focal_px = 0.0;    // > 0, fx = fy
  double cu_px = 0.0;       // principal point column
  double cv_px = 0.0;       // principal point row
  int width = 0;            // image size, pixels (> 0)
  int height = 0;

  // The (distortion-free) rectified left camera.
  PinholeCamera LeftCamera() const;
  // As a RectifiedStereo with identity rectifying rotations, OpenCV's Q and
  // no remap tables (the images are already rectified).
  RectifiedStereo ToRectifiedStereo() const;
};

struct DevonFrame {
  int64_t id = 0;                  // NNNNNN of the file name
  std::filesystem::path left_image;  // absolute or relative to the working directory, as the root was given
};

// One row of a match file: a scene point seen in both images of frame A
// (…1) and of frame B (…2), in rectified pixel coordinates.
struct MatchQuad {
  double u_left1 = 0.0, v_left1 = 0.0, u_right1 = 0.0, v_right1 = 0.0;
  double u_left2 = 0.0, v_left2 = 0.0, u_right2 = 0.0, v_right2 = 0.0;
};

struct StepMatches {
  int64_t from_id = 0;  // frame A
  int64_t to_id = 0;    // frame B, the next frame
  std::filesystem::path file;
  std::vector<MatchQuad> matches;  // in file order, at least one
};

struct DevonSequence {
  std::filesystem::path root;
  DevonCalibration calibration;
  std::vector<DevonFrame> frames;  // sorted by id
  std::vector<StepMatches> steps;  // steps[k]: frames[k] → frames[k + 1]
};

// calibration.json: positive baseline and focal length, finite principal
// point, positive integer size.
DevonCalibration ReadDevonCalibration(const std::filesystem::path& file);
// One match file: the eight columns (any order, extra columns ignored) and at
// least one row of finite numbers.
std::vector<MatchQuad> ReadDevonMatches(const std::filesystem::path& file);

// calibration.json, images/ and matches/ are present.
bool LooksLikeDevonSequence(const std::filesystem::path& dir);

// The whole folder: the calibration; every images/grey-rectified-left-*.pgm
// (at least two; each header checked against the calibrated size); and, for
// every consecutive pair of frames, its match file (missing → Error). Match
// files for other pairs are ignored with a warning.
DevonSequence ReadDevonSequence(const std::filesystem::path& dir);

// "000005_000006.csv"
std::string DevonMatchFileName(int64_t from_id, int64_t to_id);

}  // namespace traverse
