// OpenCV's SIFT and ORB behind the FeatureExtractor interface (feature.h),
// as baselines for our SURF and as alternatives for the odometry.
//
//   SiftExtractor sift({.max_features = 1000});   // Lowe, IJCV 2004: 128-d float
//   OrbExtractor orb({.max_features = 1000});     // Rublee et al., ICCV 2011: 256-bit binary
//   Features f = sift.Extract(gray);
//
// Keypoints are converted to the common representation: σ = KeyPoint::size / 2,
// angle in radians (OpenCV's degrees are measured in the same image frame),
// SIFT's packed octave unpacked to the octave index (-1 for the upsampled
// base octave), ORB's octave is its pyramid level. Keypoints come ordered by
// decreasing response, like SURF's.
//
// Each Extract call creates its own cv::SIFT / cv::ORB (cheap: parameters
// only), so one extractor may serve several threads.
//
// OpenCV parallelises inside SIFT with its own thread pool; process-wide
// cv::setNumThreads(1) makes it single-threaded (bench/bench_features.cc does,
// for one-core figures). The extractors never change that global setting.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "traverse/features/feature.h"

namespace traverse {

class SiftExtractor final : public FeatureExtractor {
 public:
  explicit SiftExtractor(const SiftOptions& options = {});  // checks the options
  // 8-bit single-channel images (others are converted, with [0, 1] floats scaled by 255).
  Features Extract(const cv::Mat& gray, const cv::Mat& mask = {}) const override;
  std::string name() const override { return "sift"; }
  DescriptorType descriptor_type() const override { return DescriptorType::kFloatL2; }
  int descriptor_size() const override { return 128; }

 private:
  SiftOptions options_;
};

class OrbExtractor final : public FeatureExtractor {
 public:
  explicit OrbExtractor(const OrbOptions& options = {});  // checks the options
  Features Extract(const cv::Mat& gray, const cv::Mat& mask = {}) const override;
  std::string name() const override { return "orb"; }
  DescriptorType descriptor_type() const override { return DescriptorType::kBinaryHamming; }
  int descriptor_size() const override { return 32; }

 private:
  OrbOptions options_;
};

// Common representation of OpenCV keypoints + descriptors (`sift_octaves`
// unpacks SIFT's octave field), ordered by decreasing response.
Features FromCvFeatures(const std::vector<cv::KeyPoint>& keypoints, const cv::Mat& descriptors,
                        DescriptorType type, bool sift_octaves = false);

}  // namespace traverse
