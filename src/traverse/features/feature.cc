#include "traverse/features/feature.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>

#include "traverse/features/opencv_features.h"
#include "traverse/features/surf.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {

const char* DescriptorTypeName(DescriptorType type) {
  switch (type) {
    case DescriptorType::kFloatL2: return "float-l2";
    case DescriptorType::kBinaryHamming: return "binary-hamming";
  }
  return "unknown";
}

void Features::CheckConsistent() const {
  TRV_CHECK(descriptors.rows == size() || (keypoints.empty() && descriptors.empty()))
      << descriptors.rows << " descriptor rows for " << size() << " keypoints";
  if (descriptors.empty()) return;
  const int expected = descriptor_type == DescriptorType::kFloatL2 ? CV_32F : CV_8U;
  TRV_CHECK(descriptors.type() == expected && descriptors.isContinuous())
      << "descriptors of type " << descriptors.type() << " for " << DescriptorTypeName(descriptor_type);
}

void FeatureOptions::Bind(OptionsBinder& binder) {
  OptionsBinder::Scope scope(binder, "FeatureOptions");
  surf.Bind(binder);
  sift.Bind(binder);
  orb.Bind(binder);
}

void FeatureOptions::Check() const {
  surf.Check();
  sift.Check();
  orb.Check();
}

std::unique_ptr<FeatureExtractor> MakeFeatureExtractor(const std::string& name, const FeatureOptions& options) {
  if (name == "surf" || name == "usurf") {
    SurfOptions surf = options.surf;
    if (name == "usurf") surf.upright = true;
    return std::make_unique<SurfExtractor>(surf);
  }
  if (name == "sift") return std::make_unique<SiftExtractor>(options.sift);
  if (name == "orb") return std::make_unique<OrbExtractor>(options.orb);
  throw Error("MakeFeatureExtractor", "name", fmt::format("one of surf, usurf, sift, orb, got '{}'", name));
}

void BucketingOptions::Check() const {
  constexpr const char* kOwner = "BucketingOptions";
  if (cell_width < 1) throw OptionError(kOwner, "cell_width", fmt::format("at least 1 px, got {}", cell_width));
  if (cell_height < 1) {
    throw OptionError(kOwner, "cell_height", fmt::format("at least 1 px, got {}", cell_height));
  }
  if (max_per_cell < 1) {
    throw OptionError(kOwner, "max_per_cell", fmt::format("at least 1, got {}", max_per_cell));
  }
}

std::vector<int> BucketFeatures(const std::vector<cv::Point2f>& points, const std::vector<float>& scores,
                                cv::Size image_size, const BucketingOptions& options) {
  options.Check();
  TRV_CHECK_EQ(points.size(), scores.size());
  TRV_CHECK(image_size.width > 0 && image_size.height > 0) << "bucketing over an empty image";
  const int grid_cols = (image_size.width + options.cell_width - 1) / options.cell_width;
  const int grid_rows = (image_size.height + options.cell_height - 1) / options.cell_height;
  const auto cell_of = [&](const cv::Point2f& p) {
    // Points outside the image (or NaN) go to the nearest border cell.
    const float fx = std::isfinite(p.x) ? p.x : 0.0f;
    const float fy = std::isfinite(p.y) ? p.y : 0.0f;
    const int cx = std::clamp(static_cast<int>(std::floor((fx + 0.5f) / options.cell_width)), 0, grid_cols - 1);
    const int cy = std::clamp(static_cast<int>(std::floor((fy + 0.5f) / options.cell_height)), 0, grid_rows - 1);
    return cy * grid_cols + cx;
  };
  // Order by (cell, decreasing score, index), then keep a prefix of each cell.
  std::vector<int> cell(points.size());
  for (size_t i = 0; i < points.size(); ++i) cell[i] = cell_of(points[i]);
  std::vector<int> order(points.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    if (cell[a] != cell[b]) return cell[a] < cell[b];
    if (scores[a] != scores[b]) return scores[a] > scores[b];
    return a < b;
  });
  std::vector<int> kept;
  int run = 0;
  for (size_t k = 0; k < order.size(); ++k) {
    run = (k > 0 && cell[order[k]] == cell[order[k - 1]]) ? run + 1 : 0;
    if (run < options.max_per_cell) kept.push_back(order[k]);
  }
  std::sort(kept.begin(), kept.end());
  return kept;
}

std::vector<int> BucketFeatures(const std::vector<Keypoint>& keypoints, cv::Size image_size,
                                const BucketingOptions& options) {
  std::vector<cv::Point2f> points;
  std::vector<float> scores;
  points.reserve(keypoints.size());
  scores.reserve(keypoints.size());
  for (const Keypoint& kp : keypoints) {
    points.push_back(kp.pt);
    scores.push_back(kp.response);
  }
  return BucketFeatures(points, scores, image_size, options);
}

Features SelectFeatures(const Features& features, const std::vector<int>& indices) {
  features.CheckConsistent();
  Features out;
  out.descriptor_type = features.descriptor_type;
  out.keypoints.reserve(indices.size());
  if (!features.descriptors.empty()) {
    out.descriptors.create(static_cast<int>(indices.size()), features.descriptors.cols, features.descriptors.type());
  }
  for (size_t k = 0; k < indices.size(); ++k) {
    const int i = indices[k];
    TRV_CHECK(i >= 0 && i < features.size()) << "feature index " << i << " of " << features.size();
    out.keypoints.push_back(features.keypoints[static_cast<size_t>(i)]);
    if (!features.descriptors.empty()) features.descriptors.row(i).copyTo(out.descriptors.row(static_cast<int>(k)));
  }
  return out;
}

std::vector<Keypoint> SelectKeypoints(const std::vector<Keypoint>& keypoints, const std::vector<int>& indices) {
  std::vector<Keypoint> out;
  out.reserve(indices.size());
  for (int i : indices) {
    TRV_CHECK(i >= 0 && i < static_cast<int>(keypoints.size())) << "keypoint index " << i << " of " << keypoints.size();
    out.push_back(keypoints[static_cast<size_t>(i)]);
  }
  return out;
}

std::vector<int> StrongestFeatures(const std::vector<Keypoint>& keypoints, int n) {
  std::vector<int> order(keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  const auto stronger = [&](int a, int b) {
    const float ra = keypoints[static_cast<size_t>(a)].response, rb = keypoints[static_cast<size_t>(b)].response;
    return ra != rb ? ra > rb : a < b;
  };
  if (n > 0 && n < static_cast<int>(order.size())) {
    std::partial_sort(order.begin(), order.begin() + n, order.end(), stronger);
    order.resize(static_cast<size_t>(n));
  } else {
    std::sort(order.begin(), order.end(), stronger);
  }
  return order;
}

cv::KeyPoint ToCvKeyPoint(const Keypoint& kp) {
  return cv::KeyPoint(kp.pt, 2.0f * kp.scale, kp.angle * (180.0f / static_cast<float>(std::numbers::pi)),
                      kp.response, kp.octave);
}

std::vector<cv::KeyPoint> ToCvKeyPoints(const std::vector<Keypoint>& keypoints) {
  std::vector<cv::KeyPoint> out;
  out.reserve(keypoints.size());
  for (const Keypoint& kp : keypoints) out.push_back(ToCvKeyPoint(kp));
  return out;
}

}  // namespace traverse
