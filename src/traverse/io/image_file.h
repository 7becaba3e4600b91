// Image files as the readers of datasets need them, with every failure in
// our words: a PNG is decoded through libpng with its messages captured
// (an error becomes the reason returned, a warning a debug line in the log),
// never printed on stderr by the library; other formats go through OpenCV.
//
//   std::string why;
//   cv::Mat grey = ReadGreyImageFile("left/000012.png", &why);   // empty: why says what is wrong
//   std::optional<cv::Size> size = ReadImageFileSize("left/000012.png");  // header only
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include <opencv2/core/mat.hpp>

namespace traverse {

// The pixel size written in the header of a PNG or PNM (PGM/PPM) file, read
// without decoding the pixels; nullopt for another or an unreadable header.
// Throws Error naming the file unless it is a regular file.
std::optional<cv::Size> ReadImageFileSize(const std::filesystem::path& path);

// The image at `path` as 8-bit grey: colour converted as OpenCV does
// (0.299 R + 0.587 G + 0.114 B), 16-bit scaled by 1/257 and rounded, alpha
// dropped. Empty when it cannot be decoded, with the reason in `why` when
// given ("not a regular file", "libpng: IDAT: CRC error", ...).
cv::Mat ReadGreyImageFile(const std::filesystem::path& path, std::string* why = nullptr);

// Writes `image` in the format its extension names (cv::imwrite: PNG, float
// TIFF, ...) under a temporary name and renames it into place, so the file
// is never seen half-written. Throws Error naming the path when it cannot be
// written.
void WriteImageFile(const std::filesystem::path& path, const cv::Mat& image);

}  // namespace traverse
