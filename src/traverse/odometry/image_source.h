// The images of a dataset as the VO estimators need them: decoded to 8-bit
// grey (ReadGreyImageFile, io/image_file.h), and rectified (stereo) or
// undistorted (mono) with OpenCV. These are the runner's jobs (vo_runner.h),
// kept apart from the estimators (stereo_vo.h, mono_vo.h), which see only
// ideal images and geometry.
//
//   StereoImageSource source(dataset);                 // throws Error for an unusable rig
//   StereoVisualOdometry vo(source.geometry(), options);
//   StereoImages pair = source.Decode(dataset.frames[k]);
//   source.Rectify(&pair);                             // no-op for an already rectified rig
//   vo.Process(k, pair.left, pair.right);
//
// An undecodable image, or one of another size than calibrated, yields empty
// images and a reason (the step then fails and is flagged); a missing or
// non-regular image file is bad input (CheckImageFiles).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "traverse/camera/pinhole.h"
#include "traverse/camera/stereo_rig.h"
#include "traverse/geometry/rigid3.h"
#include "traverse/io/dataset.h"
#include "traverse/stereo/triangulation.h"

namespace traverse {

// Before any work, for the first `frames` frames and each of `cameras`
// (left images for cameras[0], right for cameras[1]): throws Error naming
// frames.csv or the file when an image path is empty, its file missing or
// not a regular file (a FIFO, a device, a folder), and naming dataset.json
// when every image of a camera has another size than its calibration (a
// single odd frame is flagged when it is processed).
void CheckImageFiles(const Dataset& dataset, int frames, const std::vector<const DatasetCamera*>& cameras);

struct StereoImages {
  cv::Mat left, right;  // 8-bit grey; both empty when `problem` is set
  // Why the pair cannot be used: an undecodable image, or one whose size is
  // not its camera's calibrated size. Empty for a good pair.
  std::string problem;
};

// The dataset's stereo pair, rectified when it is not already.
class StereoImageSource {
 public:
  // Throws Error for a dataset without a stereo pair, cameras split between
  // mast and body, or a zero baseline.
  explicit StereoImageSource(const Dataset& dataset);

  const RectifiedGeometry& geometry() const { return geometry_; }
  // True when the rig needs no resampling (ideal pinholes, row-aligned).
  bool rectified_input() const { return !rectification_.has_value(); }
  // The raw left camera's frame from the rectified left camera's.
  Rigid3d left_from_rect() const;

  StereoImages Decode(const Frame& frame) const;
  // Resamples a decoded pair into the rectified one; pairs with an
  // undecodable image and already rectified rigs are left as they are.
  void Rectify(StereoImages* images) const;

 private:
  const Dataset* dataset_;
  const DatasetCamera* left_ = nullptr;
  const DatasetCamera* right_ = nullptr;
  RectifiedGeometry geometry_;
  std::optional<RectifiedStereo> rectification_;
  Eigen::Matrix3d rect_from_left_ = Eigen::Matrix3d::Identity();
};

// One camera's images, undistorted onto the ideal pinhole of the same K.
class MonoImageSource {
 public:
  explicit MonoImageSource(const PinholeCamera& camera);
  const PinholeCamera& ideal() const { return ideal_; }
  // Decodes and undistorts; empty when undecodable or of another size than
  // the camera's, with the reason in `problem` when given.
  cv::Mat Read(const std::filesystem::path& path, std::string* problem = nullptr) const;

 private:
  PinholeCamera ideal_;
  cv::Mat map1_, map2_;  // empty without distortion
};

}  // namespace traverse
