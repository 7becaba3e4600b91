// Summed-area tables (integral images; Crow, SIGGRAPH 1984; Viola & Jones,
// CVPR 2001): after one pass over the image, the sum over any axis-aligned
// box costs four lookups, whatever its size. SURF's box filters and Haar
// wavelets (features/surf.h) are built on them.
//
//   IntegralImage sat(image);                       // any single-channel image, double sums
//   double s = sat.BoxSum(r0, c0, r1, c1);          // rows [r0, r1) × cols [c0, c1)
//   double t = sat.ClippedBoxSum(-3, -3, 4, 4);     // pixels outside the image count as 0
//
// The table has one more row and column than the image: at(r, c) is the sum
// of the image over rows < r and columns < c, so at(0, ·) = at(·, 0) = 0 and
// no box needs a special case at the top or left edge.
//
// Three sum types:
//  - IntegralImage (double): any depth; exact for integer images up to 2^53.
//  - IntegralImageI64 (int64_t): integer depths, always exact.
//  - IntegralImageU32 (uint32_t): 8-bit images only. The table itself wraps
//    modulo 2^32 on large images, but unsigned arithmetic is modular, so a box
//    sum (a ± combination of table entries) is still exact whenever the true
//    sum is below 2^32, i.e. for every box of fewer than 16.8 million pixels,
//    on an image of any size. Half the memory traffic of int64, which is what
//    SURF's detector is bound by.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <opencv2/core/mat.hpp>

namespace traverse {

template <typename T>
class SummedAreaTable {
 public:
  SummedAreaTable() = default;
  // Requires a non-empty single-channel image of a depth the sum type
  // supports (see above); checked.
  explicit SummedAreaTable(const cv::Mat& image);

  // Size of the image (the table is (rows + 1) × (cols + 1)).
  int rows() const { return rows_; }
  int cols() const { return cols_; }
  bool empty() const { return data_.empty(); }

  // Table entry: sum over image rows < r and columns < c; 0 <= r <= rows(),
  // 0 <= c <= cols() (unchecked: this is the hot-path accessor).
  T at(int r, int c) const { return data_[static_cast<size_t>(r) * stride_ + static_cast<size_t>(c)]; }
  // Row-major table, stride() = cols() + 1 entries per row; for kernels that
  // precompute corner offsets.
  const T* data() const { return data_.data(); }
  ptrdiff_t stride() const { return stride_; }

  // Sum over rows [r0, r1) × columns [c0, c1). Requires
  // 0 <= r0 <= r1 <= rows() and 0 <= c0 <= c1 <= cols() (checked).
  T BoxSum(int r0, int c0, int r1, int c1) const;
  // The same for any rectangle: it is clipped to the image, so pixels outside
  // count as zero; an empty or fully outside rectangle sums to 0.
  T ClippedBoxSum(int r0, int c0, int r1, int c1) const;

 private:
  int rows_ = 0;
  int cols_ = 0;
  ptrdiff_t stride_ = 0;
  std::vector<T> data_;
};

using IntegralImage = SummedAreaTable<double>;
using IntegralImageI64 = SummedAreaTable<int64_t>;
using IntegralImageU32 = SummedAreaTable<uint32_t>;

extern template class SummedAreaTable<double>;
extern template class SummedAreaTable<int64_t>;
extern template class SummedAreaTable<uint32_t>;

}  // namespace traverse
