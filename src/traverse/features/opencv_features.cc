#include "traverse/features/opencv_features.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <optional>

#include <opencv2/features2d.hpp>

#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {

void SiftOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "SiftOptions");
  b.Add("sift-max-features", &max_features, "max_features", "SIFT: keep the best this many keypoints (0 = all)");
  b.Add("sift-octave-layers", &num_octave_layers, "num_octave_layers", "SIFT: DoG layers per octave");
  b.Add("sift-contrast-threshold", &contrast_threshold, "contrast_threshold", "SIFT: DoG contrast threshold");
  b.Add("sift-edge-threshold", &edge_threshold, "edge_threshold", "SIFT: edge (curvature ratio) threshold");
  b.Add("sift-sigma", &sigma, "sigma", "SIFT: blur of the base octave [px]");
}

void SiftOptions::Check() const {
  constexpr const char* kOwner = "SiftOptions";
  if (max_features < 0) {
    throw OptionError(kOwner, "max_features", fmt::format("a non-negative count, got {}", max_features));
  }
  if (num_octave_layers < 1 || num_octave_layers > 10) {
    throw OptionError(kOwner, "num_octave_layers", fmt::format("1 to 10 layers, got {}", num_octave_layers));
  }
  if (!(std::isfinite(contrast_threshold) && contrast_threshold > 0.0)) {
    throw OptionError(kOwner, "contrast_threshold", fmt::format("a positive number, got {}", contrast_threshold));
  }
  if (!(std::isfinite(edge_threshold) && edge_threshold > 1.0)) {
    throw OptionError(kOwner, "edge_threshold", fmt::format("a ratio above 1, got {}", edge_threshold));
  }
  if (!(std::isfinite(sigma) && sigma > 0.0)) {
    throw OptionError(kOwner, "sigma", fmt::format("a positive blur, got {}", sigma));
  }
}

void OrbOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "OrbOptions");
  b.Add("orb-max-features", &max_features, "max_features", "ORB: number of keypoints to keep");
  b.Add("orb-scale-factor", &scale_factor, "scale_factor", "ORB: pyramid scale ratio");
  b.Add("orb-levels", &num_levels, "num_levels", "ORB: pyramid levels");
  b.Add("orb-edge-threshold", &edge_threshold, "edge_threshold", "ORB: border without features [px]");
  b.Add("orb-fast-threshold", &fast_threshold, "fast_threshold", "ORB: FAST intensity threshold");
  b.Add("orb-patch-size", &patch_size, "patch_size", "ORB: descriptor patch size [px]");
}

void OrbOptions::Check() const {
  constexpr const char* kOwner = "OrbOptions";
  if (max_features < 1) {
    throw OptionError(kOwner, "max_features", fmt::format("a positive count, got {}", max_features));
  }
  if (!(std::isfinite(scale_factor) && scale_factor > 1.0)) {
    throw OptionError(kOwner, "scale_factor", fmt::format("a ratio above 1, got {}", scale_factor));
  }
  if (num_levels < 1 || num_levels > 32) {
    throw OptionError(kOwner, "num_levels", fmt::format("1 to 32, got {}", num_levels));
  }
  if (edge_threshold < 0) {
    throw OptionError(kOwner, "edge_threshold", fmt::format("a non-negative border, got {}", edge_threshold));
  }
  if (fast_threshold < 1 || fast_threshold > 255) {
    throw OptionError(kOwner, "fast_threshold", fmt::format("1 to 255, got {}", fast_threshold));
  }
  if (patch_size < 2) throw OptionError(kOwner, "patch_size", fmt::format("at least 2 px, got {}", patch_size));
}

namespace {

std::vector<int> ByDecreasingResponse(const std::vector<cv::KeyPoint>& keypoints) {
  std::vector<int> order(keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return keypoints[static_cast<size_t>(a)].response > keypoints[static_cast<size_t>(b)].response;
  });
  return order;
}

Keypoint FromCvKeyPoint(const cv::KeyPoint& cv_kp, bool sift_octaves) {
  Keypoint kp;
  kp.pt = cv_kp.pt;
  kp.scale = 0.5f * cv_kp.size;
  float angle = cv_kp.angle < 0.0f ? 0.0f : cv_kp.angle * static_cast<float>(std::numbers::pi / 180.0);
  if (angle >= static_cast<float>(2.0 * std::numbers::pi)) angle -= static_cast<float>(2.0 * std::numbers::pi);
  kp.angle = angle;
  kp.response = cv_kp.response;
  // SIFT packs octave (signed low byte) | layer << 8 | ...
  kp.octave = sift_octaves ? static_cast<int>(static_cast<int8_t>(cv_kp.octave & 0xFF)) : cv_kp.octave;
  kp.layer = sift_octaves ? (cv_kp.octave >> 8) & 0xFF : 0;
  return kp;
}

}  // namespace

Features FromCvFeatures(const std::vector<cv::KeyPoint>& keypoints, const cv::Mat& descriptors, DescriptorType type,
                        bool sift_octaves) {
  TRV_CHECK(descriptors.rows == static_cast<int>(keypoints.size()) || (keypoints.empty() && descriptors.empty()))
      << descriptors.rows << " descriptor rows for " << keypoints.size() << " keypoints";
  const std::vector<int> order = ByDecreasingResponse(keypoints);
  Features out;
  out.descriptor_type = type;
  if (!descriptors.empty()) out.descriptors.create(descriptors.rows, descriptors.cols, descriptors.type());
  out.keypoints.reserve(keypoints.size());
  for (size_t k = 0; k < order.size(); ++k) {
    out.keypoints.push_back(FromCvKeyPoint(keypoints[static_cast<size_t>(order[k])], sift_octaves));
    if (!descriptors.empty()) descriptors.row(order[k]).copyTo(out.descriptors.row(static_cast<int>(k)));
  }
  return out;
}

std::vector<Keypoint> FromCvKeyPoints(const std::vector<cv::KeyPoint>& keypoints, bool sift_octaves) {
  std::vector<Keypoint> out;
  out.reserve(keypoints.size());
  for (int i : ByDecreasingResponse(keypoints)) {
    out.push_back(FromCvKeyPoint(keypoints[static_cast<size_t>(i)], sift_octaves));
  }
  return out;
}

namespace {

cv::Mat To8Bit(const cv::Mat& gray) {
  TRV_CHECK(!gray.empty() && gray.channels() == 1) << "features need a non-empty single-channel image";
  if (gray.depth() == CV_8U) return gray;
  cv::Mat out;
  const double scale = gray.depth() == CV_16U ? 255.0 / 65535.0 : (gray.depth() >= CV_32F ? 255.0 : 1.0);
  gray.convertTo(out, CV_8U, scale);
  return out;
}

void CheckMask(const cv::Mat& gray, const cv::Mat& mask) {
  TRV_CHECK(mask.empty() || (mask.type() == CV_8U && mask.size() == gray.size()))
      << "feature mask must be CV_8U of the image size";
}

// OpenCV's compute on `keypoints` (each tagged with its index in class_id,
// which compute keeps while it may drop or reorder keypoints), the
// descriptors in the keypoints' order. `extra`, when given, is appended for
// compute only and dropped from the result.
Features Compute(cv::Feature2D& feature, const cv::Mat& gray8, std::vector<Keypoint> keypoints,
                 std::vector<cv::KeyPoint> cv_keypoints, DescriptorType type, int cols,
                 const std::optional<cv::KeyPoint>& extra = std::nullopt) {
  Features out;
  out.descriptor_type = type;
  const int element = type == DescriptorType::kFloatL2 ? CV_32F : CV_8U;
  if (keypoints.empty()) {
    out.descriptors.create(0, cols, element);
    return out;
  }
  for (size_t i = 0; i < cv_keypoints.size(); ++i) cv_keypoints[i].class_id = static_cast<int>(i);
  if (extra) {
    cv_keypoints.push_back(*extra);
    cv_keypoints.back().class_id = -1;
  }
  cv::Mat descriptors;
  feature.compute(gray8, cv_keypoints, descriptors);
  TRV_CHECK(descriptors.rows == static_cast<int>(cv_keypoints.size()) || cv_keypoints.empty())
      << descriptors.rows << " descriptor rows for " << cv_keypoints.size() << " keypoints";
  std::vector<int> row_of(keypoints.size(), -1);
  for (size_t r = 0; r < cv_keypoints.size(); ++r) {
    if (cv_keypoints[r].class_id >= 0) row_of[static_cast<size_t>(cv_keypoints[r].class_id)] = static_cast<int>(r);
  }
  int n = 0;
  for (int r : row_of) n += r >= 0 ? 1 : 0;
  out.descriptors.create(n, cols, element);
  out.keypoints.reserve(static_cast<size_t>(n));
  for (size_t i = 0; i < keypoints.size(); ++i) {
    if (row_of[i] < 0) continue;
    descriptors.row(row_of[i]).copyTo(out.descriptors.row(out.size()));
    out.keypoints.push_back(keypoints[i]);
  }
  return out;
}

cv::Ptr<cv::SIFT> MakeSift(const SiftOptions& o) {
  return cv::SIFT::create(o.max_features, o.num_octave_layers, o.contrast_threshold, o.edge_threshold, o.sigma);
}

cv::Ptr<cv::ORB> MakeOrb(const OrbOptions& o) {
  return cv::ORB::create(o.max_features, static_cast<float>(o.scale_factor), o.num_levels, o.edge_threshold, 0, 2,
                         cv::ORB::HARRIS_SCORE, o.patch_size, o.fast_threshold);
}

}  // namespace

SiftExtractor::SiftExtractor(const SiftOptions& options) : options_(options) { options_.Check(); }

std::vector<Keypoint> SiftExtractor::Detect(const cv::Mat& gray, const cv::Mat& mask) const {
  CheckMask(gray, mask);
  std::vector<cv::KeyPoint> keypoints;
  MakeSift(options_)->detect(To8Bit(gray), keypoints, mask);
  return FromCvKeyPoints(keypoints, /*sift_octaves=*/true);
}

Features SiftExtractor::Describe(const cv::Mat& gray, std::vector<Keypoint> keypoints) const {
  const cv::Mat gray8 = To8Bit(gray);
  std::vector<cv::KeyPoint> cv_keypoints = ToCvKeyPoints(keypoints);
  bool base_octave = false;
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const Keypoint& kp = keypoints[i];
    TRV_CHECK(kp.octave >= -1 && kp.layer >= 1 && kp.layer <= options_.num_octave_layers)
        << "SIFT describes its own detections (octave >= -1, layer 1.." << options_.num_octave_layers
        << "), got octave " << kp.octave << " layer " << kp.layer;
    cv_keypoints[i].octave = (kp.octave & 0xFF) | (kp.layer << 8);  // SIFT's packing (sub-layer offset unused)
    base_octave = base_octave || kp.octave == -1;
  }
  // OpenCV's compute builds the scale space from the lowest octave among the
  // keypoints; the detector always starts at the upsampled base (octave -1).
  // A keypoint there makes compute start there too, so that a subset is
  // described in the scale space it was detected in.
  std::optional<cv::KeyPoint> base;
  if (!base_octave) {
    base = cv::KeyPoint(0.5f * static_cast<float>(gray8.cols), 0.5f * static_cast<float>(gray8.rows), 3.2f);
    base->octave = 0xFF | (1 << 8);  // octave -1, layer 1
  }
  return Compute(*MakeSift(options_), gray8, std::move(keypoints), std::move(cv_keypoints), DescriptorType::kFloatL2,
                 descriptor_size(), base);
}

Features SiftExtractor::Extract(const cv::Mat& gray, const cv::Mat& mask) const {
  CheckMask(gray, mask);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  MakeSift(options_)->detectAndCompute(To8Bit(gray), mask, keypoints, descriptors);
  Features f = FromCvFeatures(keypoints, descriptors, DescriptorType::kFloatL2, /*sift_octaves=*/true);
  if (f.descriptors.empty()) f.descriptors.create(0, 128, CV_32F);
  return f;
}

OrbExtractor::OrbExtractor(const OrbOptions& options) : options_(options) { options_.Check(); }

std::vector<Keypoint> OrbExtractor::Detect(const cv::Mat& gray, const cv::Mat& mask) const {
  CheckMask(gray, mask);
  std::vector<cv::KeyPoint> keypoints;
  MakeOrb(options_)->detect(To8Bit(gray), keypoints, mask);
  return FromCvKeyPoints(keypoints);
}

Features OrbExtractor::Describe(const cv::Mat& gray, std::vector<Keypoint> keypoints) const {
  for (const Keypoint& kp : keypoints) {
    TRV_CHECK(kp.octave >= 0 && kp.octave < options_.num_levels)
        << "ORB describes keypoints of its pyramid levels 0.." << options_.num_levels - 1 << ", got " << kp.octave;
  }
  std::vector<cv::KeyPoint> cv_keypoints = ToCvKeyPoints(keypoints);
  return Compute(*MakeOrb(options_), To8Bit(gray), std::move(keypoints), std::move(cv_keypoints),
                 DescriptorType::kBinaryHamming, descriptor_size());
}

Features OrbExtractor::Extract(const cv::Mat& gray, const cv::Mat& mask) const {
  CheckMask(gray, mask);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  MakeOrb(options_)->detectAndCompute(To8Bit(gray), mask, keypoints, descriptors);
  Features f = FromCvFeatures(keypoints, descriptors, DescriptorType::kBinaryHamming);
  if (f.descriptors.empty()) f.descriptors.create(0, 32, CV_8U);
  return f;
}

}  // namespace traverse
