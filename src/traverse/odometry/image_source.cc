#include "traverse/odometry/image_source.h"

#include <cmath>
#include <string>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traverse/geometry/se3.h"
#include "traverse/io/image_file.h"
#include "traverse/util/text.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

bool AlreadyRectified(const PinholeCamera& l, const PinholeCamera& r, const Rigid3d& right_from_left) {
  const Eigen::Vector3d t = right_from_left.translation;
  return !l.HasDistortion() && !r.HasDistortion() && l.width() == r.width() && l.height() == r.height() &&
         std::abs(l.fx() - r.fx()) < 1e-9 && std::abs(l.fy() - r.fy()) < 1e-9 && std::abs(l.cx() - r.cx()) < 1e-9 &&
         std::abs(l.cy() - r.cy()) < 1e-9 && RotationAngle(right_from_left.rotation) < 1e-9 &&
         std::abs(t.y()) < 1e-9 * t.norm() && std::abs(t.z()) < 1e-9 * t.norm() && t.x() < 0.0;
}

}  // namespace

void CheckImageFiles(const Dataset& ds, int frames, const std::vector<const DatasetCamera*>& cameras) {
  const std::string frames_csv = (ds.root / "frames.csv").string();
  for (size_t c = 0; c < cameras.size(); ++c) {
    const PinholeCamera& k = cameras[c]->intrinsics;
    const cv::Size calibrated(k.width(), k.height());
    int other_size = 0;
    std::string example;
    for (int i = 0; i < frames; ++i) {
      const Frame& f = ds.frames[static_cast<size_t>(i)];
      const std::string& name = c == 0 ? f.left : f.right;
      const char* side = c == 0 ? "left" : "right";
      if (name.empty()) throw Error(frames_csv, fmt::format("frame {} {}", f.index, side), "an image path");
      const std::filesystem::path path = ds.ImagePath(name);
      if (!std::filesystem::exists(path)) {
        throw Error(path.string(), fmt::format("frame {}", f.index), "an existing image file");
      }
      RequireRegularFile(path, fmt::format("frame {}", f.index));
      const std::optional<cv::Size> size = ReadImageFileSize(path);
      if (size && *size != calibrated) {
        if (other_size++ == 0) example = fmt::format("{} is {}x{}", path.string(), size->width, size->height);
      }
    }
    // One odd frame is a flagged bad frame when it comes; a camera none of
    // whose images has its calibrated size is a dataset that cannot be right.
    if (frames > 0 && other_size == frames) {
      throw Error((ds.root / "dataset.json").string(), "cameras." + cameras[c]->name + ".width/height",
                  fmt::format("the size of the camera's images, {}x{} px as calibrated, but all {} of its frames "
                              "differ ({})",
                              calibrated.width, calibrated.height, frames, example));
    }
  }
}

std::string SizeMismatch(const cv::Mat& image, const PinholeCamera& camera, const char* which) {
  if (image.empty() || (image.cols == camera.width() && image.rows == camera.height())) return {};
  return fmt::format("{} image of {}x{} px, calibrated {}x{}", which, image.cols, image.rows, camera.width(),
                     camera.height());
}

StereoImageSource::StereoImageSource(const Dataset& ds) : dataset_(&ds) {
  const std::string manifest = (ds.root / "dataset.json").string();
  if (!ds.stereo) throw Error(manifest, "stereo", "a stereo pair (left and right camera) for --method stereo");
  const DatasetCamera& left = ds.Camera(ds.stereo->left);
  const DatasetCamera& right = ds.Camera(ds.stereo->right);
  left_ = &left;
  right_ = &right;
  if (left.on_mast != right.on_mast) {
    throw Error(manifest, "cameras", "both stereo cameras on the mast or both on the body");
  }
  const Rigid3d right_from_left = ds.RightFromLeft();
  const double baseline = right_from_left.translation.norm();
  if (!(baseline > 1e-6) || !std::isfinite(baseline)) {
    throw Error(manifest, "cameras." + right.name + ".rover_from_camera",
                fmt::format("a stereo baseline > 0 between '{}' and '{}', got {} m", left.name, right.name, baseline));
  }
  if (AlreadyRectified(left.intrinsics, right.intrinsics, right_from_left)) {
    const PinholeCamera& c = left.intrinsics;
    geometry_ = {c.fx(), c.fy(), c.cx(), c.cy(), baseline};
    return;
  }
  const StereoRig rig{left.intrinsics, right.intrinsics, right_from_left};
  rectification_ = rig.Rectify(manifest);
  geometry_ = RectifiedGeometry::FromRectifiedStereo(*rectification_);
  rect_from_left_ = rectification_->rect_from_left;
}

Rigid3d StereoImageSource::left_from_rect() const {
  return Rigid3d(Eigen::Matrix3d(rect_from_left_.transpose()), Eigen::Vector3d::Zero());
}

StereoImages StereoImageSource::Decode(const Frame& frame) const {
  StereoImages out;
  std::string why_left, why_right;
  out.left = ReadGreyImageFile(dataset_->ImagePath(frame.left), &why_left);
  out.right = ReadGreyImageFile(dataset_->ImagePath(frame.right), &why_right);
  if (out.left.empty()) {
    out.problem = "unreadable left image " + frame.left + " (" + why_left + ")";
  } else if (out.right.empty()) {
    out.problem = "unreadable right image " + frame.right + " (" + why_right + ")";
  } else {
    out.problem = SizeMismatch(out.left, left_->intrinsics, "left");
    if (out.problem.empty()) out.problem = SizeMismatch(out.right, right_->intrinsics, "right");
  }
  if (!out.problem.empty()) {  // logged by the runner with the step's failure
    out.left.release();
    out.right.release();
  }
  return out;
}

void StereoImageSource::Rectify(StereoImages* images) const {
  if (!rectification_ || images->left.empty() || images->right.empty()) return;
  cv::Mat l, r;
  rectification_->RectifyImages(images->left, images->right, &l, &r);
  images->left = l;
  images->right = r;
}

MonoImageSource::MonoImageSource(const PinholeCamera& raw)
    : ideal_(raw.fx(), raw.fy(), raw.cx(), raw.cy(), raw.width(), raw.height()) {
  if (raw.HasDistortion()) {
    cv::initUndistortRectifyMap(raw.CvCameraMatrix(), raw.CvDistCoeffs(), cv::Mat(), ideal_.CvCameraMatrix(),
                                cv::Size(raw.width(), raw.height()), CV_16SC2, map1_, map2_);
  }
}

cv::Mat MonoImageSource::Read(const std::filesystem::path& path, std::string* problem) const {
  std::string why;
  cv::Mat img = ReadGreyImageFile(path, &why);
  std::string trouble = img.empty() ? "unreadable image " + path.filename().string() + " (" + why + ")"
                                    : SizeMismatch(img, ideal_, "an");
  if (!trouble.empty()) {
    if (problem != nullptr) *problem = trouble;
    return {};
  }
  if (!map1_.empty()) {
    cv::Mat u;
    cv::remap(img, u, map1_, map2_, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    img = u;
  }
  return img;
}

}  // namespace traverse
