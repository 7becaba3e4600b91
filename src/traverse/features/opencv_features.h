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
// base octave) and the layer, ORB's octave is its pyramid level. Keypoints
// come ordered by decreasing response, like SURF's.
//
// Detect and Describe are OpenCV's detect and compute; Extract is its
// detectAndCompute, which builds the scale space once. Describe(Detect()),
// also of any subset of the keypoints, gives Extract's features: SIFT
// describes in the scale space of the upsampled base octave, as its
// detector does, also when no keypoint is from that octave. A keypoint's
// angle passes through radians and back, which moves three in four float
// angles by a rounding (at most 3e-5 degrees); the descriptors absorb it
// (SIFT's elements are rounded to integers, ORB's rotated test pattern to
// pixels): none changed on the test texture (features_test.cc), and the VO
// trajectories with bucketed SIFT or ORB on simulated traverses stayed
// byte-identical to describing every keypoint.
//
// Each call creates its own cv::SIFT / cv::ORB (cheap: parameters only), so
// one extractor may serve several threads.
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
  std::vector<Keypoint> Detect(const cv::Mat& gray, const cv::Mat& mask = {}) const override;
  // Keypoints of SiftExtractor::Detect (octave and layer checked).
  Features Describe(const cv::Mat& gray, std::vector<Keypoint> keypoints) const override;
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
  std::vector<Keypoint> Detect(const cv::Mat& gray, const cv::Mat& mask = {}) const override;
  // Keypoints whose octave is an ORB pyramid level (any detector's, at 0);
  // those within edge_threshold of the border are dropped.
  Features Describe(const cv::Mat& gray, std::vector<Keypoint> keypoints) const override;
  Features Extract(const cv::Mat& gray, const cv::Mat& mask = {}) const override;
  std::string name() const override { return "orb"; }
  DescriptorType descriptor_type() const override { return DescriptorType::kBinaryHamming; }
  int descriptor_size() const override { return 32; }

 private:
  OrbOptions options_;
};

// Common representation of OpenCV keypoints + descriptors (`sift_octaves`
// unpacks SIFT's octave field into octave and layer), ordered by decreasing
// response.
Features FromCvFeatures(const std::vector<cv::KeyPoint>& keypoints, const cv::Mat& descriptors,
                        DescriptorType type, bool sift_octaves = false);
std::vector<Keypoint> FromCvKeyPoints(const std::vector<cv::KeyPoint>& keypoints, bool sift_octaves = false);

}  // namespace traverse
