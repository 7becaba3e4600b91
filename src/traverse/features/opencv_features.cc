#include "traverse/features/opencv_features.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include <opencv2/features2d.hpp>

#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {

void SiftOptions::Bind(OptionsBinder& b) {
  b.Add("sift-max-features", &max_features, "SIFT: keep the best this many keypoints (0 = all)");
  b.Add("sift-octave-layers", &num_octave_layers, "SIFT: DoG layers per octave");
  b.Add("sift-contrast-threshold", &contrast_threshold, "SIFT: DoG contrast threshold");
  b.Add("sift-edge-threshold", &edge_threshold, "SIFT: edge (curvature ratio) threshold");
  b.Add("sift-sigma", &sigma, "SIFT: blur of the base octave [px]");
}

void SiftOptions::Check() const {
  if (max_features < 0) throw Error("--sift-max-features", "", fmt::format("a non-negative count, got {}", max_features));
  if (num_octave_layers < 1 || num_octave_layers > 10) {
    throw Error("--sift-octave-layers", "", fmt::format("1 to 10 layers, got {}", num_octave_layers));
  }
  if (!(std::isfinite(contrast_threshold) && contrast_threshold > 0.0)) {
    throw Error("--sift-contrast-threshold", "", fmt::format("a positive number, got {}", contrast_threshold));
  }
  if (!(std::isfinite(edge_threshold) && edge_threshold > 1.0)) {
    throw Error("--sift-edge-threshold", "", fmt::format("a ratio above 1, got {}", edge_threshold));
  }
  if (!(std::isfinite(sigma) && sigma > 0.0)) throw Error("--sift-sigma", "", fmt::format("a positive blur, got {}", sigma));
}

void OrbOptions::Bind(OptionsBinder& b) {
  b.Add("orb-max-features", &max_features, "ORB: number of keypoints to keep");
  b.Add("orb-scale-factor", &scale_factor, "ORB: pyramid scale ratio");
  b.Add("orb-levels", &num_levels, "ORB: pyramid levels");
  b.Add("orb-edge-threshold", &edge_threshold, "ORB: border without features [px]");
  b.Add("orb-fast-threshold", &fast_threshold, "ORB: FAST intensity threshold");
  b.Add("orb-patch-size", &patch_size, "ORB: descriptor patch size [px]");
}

void OrbOptions::Check() const {
  if (max_features < 1) throw Error("--orb-max-features", "", fmt::format("a positive count, got {}", max_features));
  if (!(std::isfinite(scale_factor) && scale_factor > 1.0)) {
    throw Error("--orb-scale-factor", "", fmt::format("a ratio above 1, got {}", scale_factor));
  }
  if (num_levels < 1 || num_levels > 32) throw Error("--orb-levels", "", fmt::format("1 to 32, got {}", num_levels));
  if (edge_threshold < 0) {
    throw Error("--orb-edge-threshold", "", fmt::format("a non-negative border, got {}", edge_threshold));
  }
  if (fast_threshold < 1 || fast_threshold > 255) {
    throw Error("--orb-fast-threshold", "", fmt::format("1 to 255, got {}", fast_threshold));
  }
  if (patch_size < 2) throw Error("--orb-patch-size", "", fmt::format("at least 2 px, got {}", patch_size));
}

Features FromCvFeatures(const std::vector<cv::KeyPoint>& keypoints, const cv::Mat& descriptors, DescriptorType type,
                        bool sift_octaves) {
  TRV_CHECK(descriptors.rows == static_cast<int>(keypoints.size()) || (keypoints.empty() && descriptors.empty()))
      << descriptors.rows << " descriptor rows for " << keypoints.size() << " keypoints";
  std::vector<int> order(keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return keypoints[static_cast<size_t>(a)].response > keypoints[static_cast<size_t>(b)].response;
  });
  Features out;
  out.descriptor_type = type;
  if (!descriptors.empty()) out.descriptors.create(descriptors.rows, descriptors.cols, descriptors.type());
  out.keypoints.reserve(keypoints.size());
  for (size_t k = 0; k < order.size(); ++k) {
    const cv::KeyPoint& cv_kp = keypoints[static_cast<size_t>(order[k])];
    Keypoint kp;
    kp.pt = cv_kp.pt;
    kp.scale = 0.5f * cv_kp.size;
    float angle = cv_kp.angle < 0.0f ? 0.0f : cv_kp.angle * static_cast<float>(M_PI / 180.0);
    if (angle >= static_cast<float>(2.0 * M_PI)) angle -= static_cast<float>(2.0 * M_PI);
    kp.angle = angle;
    kp.response = cv_kp.response;
    // SIFT packs octave (signed low byte) | layer << 8 | ...
    kp.octave = sift_octaves ? static_cast<int>(static_cast<int8_t>(cv_kp.octave & 0xFF)) : cv_kp.octave;
    out.keypoints.push_back(kp);
    if (!descriptors.empty()) descriptors.row(order[k]).copyTo(out.descriptors.row(static_cast<int>(k)));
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

}  // namespace

SiftExtractor::SiftExtractor(const SiftOptions& options) : options_(options) { options_.Check(); }

Features SiftExtractor::Extract(const cv::Mat& gray, const cv::Mat& mask) const {
  CheckMask(gray, mask);
  cv::Ptr<cv::SIFT> sift = cv::SIFT::create(options_.max_features, options_.num_octave_layers,
                                            options_.contrast_threshold, options_.edge_threshold, options_.sigma);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  sift->detectAndCompute(To8Bit(gray), mask, keypoints, descriptors);
  Features f = FromCvFeatures(keypoints, descriptors, DescriptorType::kFloatL2, /*sift_octaves=*/true);
  if (f.descriptors.empty()) f.descriptors.create(0, 128, CV_32F);
  return f;
}

OrbExtractor::OrbExtractor(const OrbOptions& options) : options_(options) { options_.Check(); }

Features OrbExtractor::Extract(const cv::Mat& gray, const cv::Mat& mask) const {
  CheckMask(gray, mask);
  cv::Ptr<cv::ORB> orb = cv::ORB::create(options_.max_features, static_cast<float>(options_.scale_factor),
                                         options_.num_levels, options_.edge_threshold, 0, 2, cv::ORB::HARRIS_SCORE,
                                         options_.patch_size, options_.fast_threshold);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  orb->detectAndCompute(To8Bit(gray), mask, keypoints, descriptors);
  Features f = FromCvFeatures(keypoints, descriptors, DescriptorType::kBinaryHamming);
  if (f.descriptors.empty()) f.descriptors.create(0, 32, CV_8U);
  return f;
}

}  // namespace traverse
