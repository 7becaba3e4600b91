// SURF: Speeded-Up Robust Features, our implementation of
//   H. Bay, T. Tuytelaars, L. Van Gool, "SURF: Speeded Up Robust Features", ECCV 2006;
//   H. Bay, A. Ess, T. Tuytelaars, L. Van Gool, "Speeded-Up Robust Features
//   (SURF)", CVIU 110(3), 2008 (section numbers below refer to it).
// docs/features.md has the parameters and the validation figures.
//
//   SurfExtractor surf({.hessian_threshold = 1e-4, .max_features = 1000});
//   Features f = surf.Extract(gray);                    // 64-d, unit length, CV_32F
//   SurfExtractor usurf({.upright = true});             // U-SURF: no orientation
//
// Detector ("fast-Hessian", §3). On the integral image (image/integral.h),
// box filters of side L approximate Gaussian second derivatives: Dyy is
// three stacked lobes of l = L/3 rows and 2l - 1 columns weighted +1, -2, +1
// (Dxx its transpose), Dxy four l × l lobes around a one-pixel cross,
// weighted +1 on the main diagonal and -1 off it. Each response is divided
// by the filter area L², which makes it scale-normalised (a structure scaled
// by k gives the same response at the filter scaled by k), and the blob
// measure is
//     det H = Dxx Dyy - (w Dxy)²,   w = 0.9
// (w balances the box approximation's Frobenius norms, 0.912 at L = 9).
// Scale space grows the filter, never shrinks the image: octave o has
// L = 3 (2^(o+1) (i+1) + 1) for layers i = 0..num_layers-1
// (9 15 21 27 / 15 27 39 51 / 27 51 75 99 / 51 99 147 195), sampled every
// initial_step · 2^o pixels; layers an octave shares with the previous one
// (15 and 27 in octave 1, ...) are subsampled from it, not recomputed.
// Responses exist only where the whole filter lies inside the image.
//
// A keypoint is a sample above hessian_threshold that exceeds its 26
// neighbours in the 3 × 3 × 3 block of (row, column, layer) (§3.3; ties are
// broken in raster order, so a plateau yields one keypoint, not none).
// Position and scale are refined to the vertex of the 3D quadratic through
// the block, x̂ = -H⁻¹ ∇ (Brown & Lowe, BMVC 2002); where an offset exceeds
// half a sample the fit moves to that neighbour (at most twice) and the
// point is dropped if it does not settle. The sign of the Laplacian (trace
// of H) is kept: matching never pairs a bright blob with a dark one (§4.3).
//
// Scale convention: Keypoint::scale is Bay's s = 1.2 L / 9 (as in OpenCV),
// the σ whose second derivative the 9 × 9 box's central lobe imitates. By
// its second moments the Dyy box acts like a Gaussian of σ = L / 6 = 1.25 s,
// so a Gaussian blob of σ_b is found at s ≈ 0.8 σ_b (surf_test.cc checks).
//
// Orientation (§4.1): Haar wavelet responses (dx, dy) of side 4s at the 109
// points of a radius-6s disc sampled every s, weighted by a Gaussian σ = 2s.
// Responses are binned by angle in 5° bins; a π/3 window starts at every bin
// (72 positions), and the direction of the longest window sum is the
// orientation (continuous, from atan2 of the sum). Box wavelets are not
// isotropic, so on real texture the orientation is pulled towards the image
// axes (a few degrees; SIFT's gradient histogram is more exact); U-SURF
// avoids the cost and the error where the camera does not roll.
//
// Descriptor (§4.2): a 20s × 20s window oriented along the keypoint, split
// into 4 × 4 subregions of 5 × 5 samples spaced s. At each sample, Haar
// responses of side 2s along the keypoint's axes, weighted by a Gaussian
// σ = 3.3s, contribute (Σ dx, Σ dy, Σ |dx|, Σ |dy|) to the subregions: 64
// values, normalised to unit length (contrast invariance; the wavelets
// cancel brightness offsets). Two implementation choices, both measured on
// the validation pairs (docs/features.md):
//  - Exact sub-pixel sampling. Every box sum has fractional corners, read
//    from the integral image by fixed-point (1/16 px) bilinear interpolation,
//    which is exact for the piecewise-constant image. Snapping wavelets to
//    whole pixels, as integer-only implementations do, made a 0.4 px shift
//    alone cost 4° of orientation and a descriptor distance of 0.13.
//  - The responses are taken in the keypoint frame: the window is covered by
//    21 × 21 cells of side s (each the s × s box at its rotated centre) and a
//    wavelet of side 2s is a difference of 2 × 2 cells. This needs no
//    rotation of axis-aligned responses (which would carry the box
//    wavelets' anisotropy into the descriptor); in the upright case the
//    cells tile the window and share corners. Each sample is also spread
//    over the 2 × 2 nearest subregions with bilinear weights (as SIFT
//    spreads over its bins; Lowe, IJCV 2004, §6.1) rather than falling into
//    one, so a small shift changes the descriptor smoothly: +10 % matching
//    score at equal precision.
// All cells, and both halves of every wavelet, have exactly equal areas on
// the fixed-point grid, so a brightness offset cancels exactly. Near the
// border a box is clipped to the image and contributes its mean over the
// inside part (a wavelet with a half wholly outside responds 0): the border
// neither looks like an edge nor invents texture.
//
// Speed: 8-bit images use a uint32 integral image (exact by modular
// arithmetic, image/integral.h); the detector's rows evaluate the eight
// boxes of each response from precomputed corner offsets, vectorised (and
// dispatched to AVX2 at run time where the CPU has it); non-maximum
// suppression starts with a vectorised row test; scale-space buffers are
// kept per thread between frames; the sampling patterns and Gaussian
// weights are tables computed once. With num_threads > 1, layers and
// keypoints are spread over threads and the output is unchanged.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "traverse/features/feature.h"
#include "traverse/image/integral.h"

namespace traverse {

class SurfExtractor final : public FeatureExtractor {
 public:
  explicit SurfExtractor(const SurfOptions& options = {});  // checks the options

  // Every method accepts CV_8U, CV_16U (scaled by 1/65535) and CV_32F /
  // CV_64F images with intensities in [0, 1].

  // Fast-Hessian keypoints (position, scale, response, octave, Laplacian sign;
  // angle 0), strongest first, at most max_features.
  std::vector<Keypoint> Detect(const cv::Mat& gray, const cv::Mat& mask = {}) const override;

  // Orientation (unless upright; written to each keypoint's angle) and the
  // 64-d descriptor of each keypoint, from its pt and scale (> 0, checked).
  // Keypoints may come from any detector.
  Features Describe(const cv::Mat& gray, std::vector<Keypoint> keypoints) const override;

  // Detect() then Describe() on one integral image: bit-identical to the two
  // steps.
  Features Extract(const cv::Mat& gray, const cv::Mat& mask = {}) const override;

  std::string name() const override { return options_.upright ? "usurf" : "surf"; }
  DescriptorType descriptor_type() const override { return DescriptorType::kFloatL2; }
  int descriptor_size() const override { return 64; }
  const SurfOptions& options() const { return options_; }

 private:
  SurfOptions options_;
};

// ----------------------------------------------------------------------------
// Building blocks, exposed for tests and for detectors built on the same
// filters.

// Filter side L of layer `layer` of octave `octave` (both from 0):
// 3 (2^(octave+1) (layer+1) + 1).
int SurfFilterSize(int octave, int layer);

// σ of the Gaussian a box filter of side L approximates: 1.2 L / 9.
inline float SurfFilterScale(float filter_size) { return 1.2f * filter_size / 9.0f; }

struct SurfBoxHessian {
  float dxx = 0.0f;  // box responses divided by L² (and by the value scale)
  float dyy = 0.0f;
  float dxy = 0.0f;
  float Determinant() const { return dxx * dyy - 0.81f * dxy * dxy; }
  float Trace() const { return dxx + dyy; }
};

// The box-filter Hessian centred on pixel (x, y) for filter side L (L = 3 l,
// l odd >= 3). The filter must lie inside the image: (L - 1) / 2 <= x <=
// cols - 1 - (L - 1) / 2, the same for y (checked). Responses are multiplied
// by value_scale / L² (1/255 maps an 8-bit image to [0, 1]).
SurfBoxHessian ComputeSurfBoxHessian(const IntegralImageU32& sat, int x, int y, int filter_size,
                                     float value_scale = 1.0f / 255.0f);
SurfBoxHessian ComputeSurfBoxHessian(const IntegralImage& sat, int x, int y, int filter_size,
                                     float value_scale = 1.0f);

}  // namespace traverse
