#include "traverse/odometry/image_source.h"

#include <cmath>
#include <string>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traverse/geometry/se3.h"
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

cv::Mat ReadGreyImage(const std::filesystem::path& path) {
  cv::Mat img = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (img.empty()) return img;
  if (img.channels() == 3) cv::cvtColor(img, img, cv::COLOR_BGR2GRAY);
  if (img.channels() == 4) cv::cvtColor(img, img, cv::COLOR_BGRA2GRAY);
  if (img.depth() == CV_16U) img.convertTo(img, CV_8U, 1.0 / 257.0);
  if (img.type() != CV_8UC1) return {};
  return img;
}

void CheckImagesExist(const Dataset& ds, int frames, bool stereo) {
  for (int k = 0; k < frames; ++k) {
    const Frame& f = ds.frames[static_cast<size_t>(k)];
    for (const std::string* name : {&f.left, &f.right}) {
      if (name == &f.right && !stereo) continue;
      if (name->empty()) {
        throw Error((ds.root / "frames.csv").string(),
                    fmt::format("frame {} {}", f.index, name == &f.left ? "left" : "right"), "an image path");
      }
      if (!std::filesystem::exists(ds.ImagePath(*name))) {
        throw Error(ds.ImagePath(*name).string(), fmt::format("frame {}", f.index), "an existing image file");
      }
    }
  }
}

StereoImageSource::StereoImageSource(const Dataset& ds) : dataset_(&ds) {
  const std::string manifest = (ds.root / "dataset.json").string();
  if (!ds.stereo) throw Error(manifest, "stereo", "a stereo pair (left and right camera) for --method stereo");
  const DatasetCamera& left = ds.Camera(ds.stereo->left);
  const DatasetCamera& right = ds.Camera(ds.stereo->right);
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
  return {ReadGreyImage(dataset_->ImagePath(frame.left)), ReadGreyImage(dataset_->ImagePath(frame.right))};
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

cv::Mat MonoImageSource::Read(const std::filesystem::path& path) const {
  cv::Mat img = ReadGreyImage(path);
  if (!img.empty() && !map1_.empty()) {
    cv::Mat u;
    cv::remap(img, u, map1_, map2_, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    img = u;
  }
  return img;
}

}  // namespace traverse
