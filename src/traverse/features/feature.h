// Local features: one keypoint and descriptor representation for every
// detector (our SURF, OpenCV's SIFT and ORB), one extractor interface, a
// factory by name, and bucketing that keeps features spread over the image.
//
//   FeatureOptions options;                       // bound to the CLI by options.Bind(binder)
//   options.surf.max_features = 1000;
//   std::unique_ptr<FeatureExtractor> extractor = MakeFeatureExtractor("surf", options);
//   Features f = extractor->Extract(gray);         // 8-bit (or float in [0, 1]) single-channel
//   // Or in two steps, describing only what is kept:
//   std::vector<Keypoint> k = extractor->Detect(gray);
//   std::vector<int> kept = BucketFeatures(k, gray.size(), {.max_per_cell = 8});
//   Features g = extractor->Describe(gray, SelectKeypoints(k, kept));
//   Features spread = SelectFeatures(f, BucketFeatures(f.keypoints, gray.size(), {.max_per_cell = 8}));
//   std::vector<Match> m = MatchDescriptors(f, g, {});          // features/matching.h
//
// Conventions: pixel coordinates put the centre of pixel (0, 0) at (0, 0)
// (camera/pinhole.h, and OpenCV); angles are in radians, measured in image
// coordinates (x right, y down), so a positive angle turns clockwise on
// screen, as OpenCV's KeyPoint::angle does (in degrees).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

namespace traverse {

class OptionsBinder;

struct Keypoint {
  cv::Point2f pt;  // position [px]
  // Characteristic scale σ [px]: the Gaussian σ the detector found the
  // structure at. SURF: s = 1.2 L / 9 for box-filter size L; SIFT: σ =
  // KeyPoint::size / 2; ORB: the patch radius at the detection level /
  // 2 (only ratios are meaningful there).
  float scale = 0.0f;
  float angle = 0.0f;     // orientation [rad] in [0, 2π); 0 for upright features
  float response = 0.0f;  // detector strength (SURF: det H; SIFT: |DoG|; ORB: Harris)
  int octave = 0;         // detector octave (SURF, SIFT) or pyramid level (ORB)
  // SIFT: the DoG layer within the octave (1..num_octave_layers) the
  // keypoint was found at, which its descriptor needs; 0 for the others.
  int layer = 0;
  // SURF: sign of the Laplacian (trace of the Hessian) at the keypoint, +1 for
  // a dark blob on a bright background, -1 for a bright blob on a dark one;
  // matching never pairs opposite signs. 0 where unknown (SIFT, ORB).
  int laplacian_sign = 0;
};

enum class DescriptorType {
  kFloatL2,        // CV_32F rows, compared by Euclidean distance (SURF, SIFT)
  kBinaryHamming,  // CV_8U rows of bits, compared by Hamming distance (ORB)
};

const char* DescriptorTypeName(DescriptorType type);

struct Features {
  std::vector<Keypoint> keypoints;
  cv::Mat descriptors;  // one row per keypoint, CV_32F or CV_8U by descriptor_type
  DescriptorType descriptor_type = DescriptorType::kFloatL2;

  int size() const { return static_cast<int>(keypoints.size()); }
  bool empty() const { return keypoints.empty(); }
  // Checks the invariants (rows == keypoints, element type matches the
  // descriptor type); TRV_CHECK.
  void CheckConsistent() const;
};

// Abstract detector + descriptor, as two steps: descriptors cost per
// keypoint, so a caller that keeps only some keypoints (bucketing, a region
// of interest, a budget) describes only those. Implementations are
// immutable after construction and every method is const, so one extractor
// may serve several threads.
class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;
  // Keypoints in a single-channel CV_8U image (SURF also takes CV_16U, and
  // CV_32F / CV_64F with intensities in [0, 1]). With a non-empty CV_8U
  // `mask` of the image size, only keypoints on non-zero mask pixels are
  // returned. Ordered by decreasing response.
  virtual std::vector<Keypoint> Detect(const cv::Mat& gray, const cv::Mat& mask = {}) const = 0;
  // Descriptors of `keypoints` in the same image, one row per keypoint and in
  // their order. Orientation-aware detectors set each keypoint's angle here
  // when theirs is not known yet (SURF). SURF describes keypoints from any
  // detector; SIFT and ORB need their own detector's octave (and SIFT its
  // layer), and ORB drops keypoints it cannot describe (closer than its
  // edge_threshold to the border; its own detections never are).
  virtual Features Describe(const cv::Mat& gray, std::vector<Keypoint> keypoints) const = 0;
  // Detect then Describe, in one pass where the detector's scale space also
  // serves the descriptor: the same features as the two steps (for SIFT and
  // ORB up to a rounding of the angle, opencv_features.h).
  virtual Features Extract(const cv::Mat& gray, const cv::Mat& mask = {}) const {
    return Describe(gray, Detect(gray, mask));
  }
  // "surf", "usurf", "sift", "orb".
  virtual std::string name() const = 0;
  virtual DescriptorType descriptor_type() const = 0;
  // Elements per descriptor row: 64 floats (SURF), 128 floats (SIFT), 32 bytes (ORB).
  virtual int descriptor_size() const = 0;
};

// ----------------------------------------------------------------------------
// Options of every extractor. They live here, next to the factory, so that one
// FeatureOptions binds all of them to the command line; the algorithms and the
// reasons behind the defaults are documented in surf.h and opencv_features.h.

struct SurfOptions {
  // Threshold on the scale-normalised determinant of the box-filter Hessian,
  // det = Dxx Dyy - (0.9 Dxy)² with each response divided by the filter area
  // L² and intensities scaled to [0, 1] (>= 0; OpenSURF's units, whose
  // default is 4e-4). Lower finds more, weaker blobs: 1e-4 gives about 2600
  // keypoints on a 640 × 480 Devon Island frame, 4e-4 about 1700.
  double hessian_threshold = 1e-4;
  // Octaves of filter sizes (1..6); octave o holds L = 3 (2^(o+1) (i+1) + 1),
  // i = 0..num_layers-1: 9 15 21 27 / 15 27 39 51 / 27 51 75 99 / ...
  int num_octaves = 4;
  // Filter sizes per octave (3..8); the paper uses 4. Maxima are searched in
  // the inner num_layers - 2 of them.
  int num_layers = 4;
  // Sampling step of the first octave, in pixels (1..4); doubled per octave.
  // 2 makes the first octave four times cheaper but loses small blobs
  // (repeatability 0.62 -> 0.55 on the validation pairs, docs/features.md).
  int initial_step = 1;
  // Keep at most this many keypoints, the strongest (0 = all above threshold).
  int max_features = 0;
  // U-SURF: skip the orientation assignment (angle = 0). Faster and more
  // distinctive when the camera does not roll, as on a rover.
  bool upright = false;
  // Threads for the detector layers and the descriptors (<= 0: hardware).
  // The output is identical for every thread count.
  int num_threads = 1;

  void Bind(OptionsBinder& binder);
  void Check() const;  // throws OptionError("SurfOptions", field, ...)
};

struct SiftOptions {
  // Keep the best this many keypoints (0 = all).
  int max_features = 0;
  // DoG layers per octave (Lowe 2004 uses 3).
  int num_octave_layers = 3;
  // Minimum |DoG| contrast, for intensities in [0, 1], divided by num_octave_layers (> 0).
  double contrast_threshold = 0.04;
  // Maximum principal-curvature ratio r of the edge test (> 1).
  double edge_threshold = 10.0;
  // Blur of the base octave (> 0).
  double sigma = 1.6;

  void Bind(OptionsBinder& binder);
  void Check() const;  // throws OptionError("SiftOptions", field, ...)
};

struct OrbOptions {
  int max_features = 1000;    // >= 1
  double scale_factor = 1.2;  // pyramid ratio (> 1)
  int num_levels = 8;         // pyramid levels (1..32)
  int edge_threshold = 31;    // border without features [px] (>= patch_size / 2 + 1 recommended)
  int fast_threshold = 20;    // FAST intensity threshold (1..255)
  int patch_size = 31;        // rBRIEF / orientation patch [px] (>= 2)

  void Bind(OptionsBinder& binder);
  void Check() const;  // throws OptionError("OrbOptions", field, ...)
};

struct FeatureOptions {
  SurfOptions surf;
  SiftOptions sift;
  OrbOptions orb;

  // Binds every extractor's options, prefixed surf- / sift- / orb-.
  void Bind(OptionsBinder& binder);
  void Check() const;
};

// "surf", "usurf" (SURF with upright = true), "sift" or "orb", configured from
// the matching member of `options` (checked). Throws Error("MakeFeatureExtractor",
// "name", ...) for any other name: a parameter, not an options field, so code
// that binds the name to a flag checks it itself first.
std::unique_ptr<FeatureExtractor> MakeFeatureExtractor(const std::string& name, const FeatureOptions& options = {});

// ----------------------------------------------------------------------------
// Bucketing: keep the strongest keypoints of each cell of a regular grid, so
// that features (and the matches built on them) stay spread over the image —
// motion estimates from clustered features are poorly conditioned (Kitt,
// Geiger, Lategahn, "Visual odometry based on stereo image sequences with
// RANSAC-based outlier rejection", IV 2010).

struct BucketingOptions {
  int cell_width = 64;    // grid cell size [px] (>= 1)
  int cell_height = 64;
  int max_per_cell = 8;   // keypoints kept per cell (>= 1)

  void Check() const;  // throws OptionError("BucketingOptions", field, ...)
};

// Indices (ascending) of the kept keypoints: in every cell, the max_per_cell
// with the highest response; equal responses keep the lower index. Points
// outside the image fall in the nearest border cell.
std::vector<int> BucketFeatures(const std::vector<cv::Point2f>& points, const std::vector<float>& scores,
                                cv::Size image_size, const BucketingOptions& options);
std::vector<int> BucketFeatures(const std::vector<Keypoint>& keypoints, cv::Size image_size,
                                const BucketingOptions& options);

// The features at `indices`, in that order (keypoints and descriptor rows).
Features SelectFeatures(const Features& features, const std::vector<int>& indices);
// The keypoints at `indices`, in that order.
std::vector<Keypoint> SelectKeypoints(const std::vector<Keypoint>& keypoints, const std::vector<int>& indices);

// Indices of the n keypoints with the highest response, ordered by decreasing
// response (ties: lower index first). All of them if n <= 0 or n >= size.
std::vector<int> StrongestFeatures(const std::vector<Keypoint>& keypoints, int n);

// Conversions to and from OpenCV's KeyPoint (size = 2σ, angle in degrees).
cv::KeyPoint ToCvKeyPoint(const Keypoint& keypoint);
std::vector<cv::KeyPoint> ToCvKeyPoints(const std::vector<Keypoint>& keypoints);

}  // namespace traverse
