#include "traverse/image/integral.h"

#include <algorithm>
#include <type_traits>

#include "traverse/util/check.h"

namespace traverse {
namespace {

// Accumulates one row at a time: entry (r+1, c+1) = entry (r, c+1) + the
// running sum of image row r up to column c.
template <typename T, typename Src>
void Accumulate(const cv::Mat& image, T* table, ptrdiff_t stride) {
  for (int r = 0; r < image.rows; ++r) {
    const Src* src = image.ptr<Src>(r);
    const T* above = table + static_cast<ptrdiff_t>(r) * stride + 1;
    T* out = table + static_cast<ptrdiff_t>(r + 1) * stride + 1;
    T row_sum = 0;
    for (int c = 0; c < image.cols; ++c) {
      row_sum += static_cast<T>(src[c]);
      out[c] = above[c] + row_sum;
    }
  }
}

template <typename T>
bool SupportsDepth(int depth) {
  if constexpr (std::is_same_v<T, uint32_t>) {
    return depth == CV_8U;
  } else if constexpr (std::is_same_v<T, int64_t>) {
    return depth == CV_8U || depth == CV_8S || depth == CV_16U || depth == CV_16S || depth == CV_32S;
  } else {
    return depth != CV_16F;
  }
}

}  // namespace

template <typename T>
SummedAreaTable<T>::SummedAreaTable(const cv::Mat& image) {
  TRV_CHECK(!image.empty() && image.channels() == 1) << "integral image of an empty or multi-channel image";
  TRV_CHECK(SupportsDepth<T>(image.depth())) << "integral image: unsupported depth " << image.depth();
  rows_ = image.rows;
  cols_ = image.cols;
  stride_ = cols_ + 1;
  data_.assign(static_cast<size_t>(rows_ + 1) * static_cast<size_t>(stride_), T(0));
  switch (image.depth()) {
    case CV_8U: Accumulate<T, uint8_t>(image, data_.data(), stride_); break;
    case CV_8S: Accumulate<T, int8_t>(image, data_.data(), stride_); break;
    case CV_16U: Accumulate<T, uint16_t>(image, data_.data(), stride_); break;
    case CV_16S: Accumulate<T, int16_t>(image, data_.data(), stride_); break;
    case CV_32S: Accumulate<T, int32_t>(image, data_.data(), stride_); break;
    case CV_32F:
      if constexpr (std::is_floating_point_v<T>) Accumulate<T, float>(image, data_.data(), stride_);
      break;
    case CV_64F:
      if constexpr (std::is_floating_point_v<T>) Accumulate<T, double>(image, data_.data(), stride_);
      break;
    default: break;
  }
}

template <typename T>
T SummedAreaTable<T>::BoxSum(int r0, int c0, int r1, int c1) const {
  TRV_CHECK(0 <= r0 && r0 <= r1 && r1 <= rows_ && 0 <= c0 && c0 <= c1 && c1 <= cols_)
      << "box rows [" << r0 << ", " << r1 << ") cols [" << c0 << ", " << c1 << ") outside a " << rows_ << "×"
      << cols_ << " image";
  // Modular for uint32_t: exact whenever the true sum fits (see the header).
  return at(r1, c1) - at(r0, c1) - at(r1, c0) + at(r0, c0);
}

template <typename T>
T SummedAreaTable<T>::ClippedBoxSum(int r0, int c0, int r1, int c1) const {
  r0 = std::clamp(r0, 0, rows_);
  r1 = std::clamp(r1, 0, rows_);
  c0 = std::clamp(c0, 0, cols_);
  c1 = std::clamp(c1, 0, cols_);
  if (r1 <= r0 || c1 <= c0) return T(0);
  return at(r1, c1) - at(r0, c1) - at(r1, c0) + at(r0, c0);
}

template class SummedAreaTable<double>;
template class SummedAreaTable<int64_t>;
template class SummedAreaTable<uint32_t>;

}  // namespace traverse
