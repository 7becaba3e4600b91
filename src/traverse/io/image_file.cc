#include "traverse/io/image_file.h"

#include <png.h>

#include <algorithm>
#include <array>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "traverse/util/atomic_file.h"
#include "traverse/util/error.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

// A header may not make us allocate more than this (a PNG compresses far
// below the file-size bound of ReadFileBytes).
constexpr uint64_t kMaxDecodedImageBytes = uint64_t{1} << 30;

constexpr std::array<unsigned char, 8> kPngSignature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

bool IsPng(const std::string& bytes) {
  return bytes.size() >= kPngSignature.size() &&
         std::memcmp(bytes.data(), kPngSignature.data(), kPngSignature.size()) == 0;
}

// What libpng said, kept in fixed buffers: its callbacks run inside C frames
// and end in a longjmp, so they allocate nothing and own nothing.
struct PngMessages {
  char error[200] = {0};
  char warning[200] = {0};
};

// The file, read by libpng in the pieces it asks for (no copy of the whole
// file: each frame's image is decoded straight from the stream).
struct PngSource {
  std::FILE* file;
};

void OnPngError(png_structp png, png_const_charp message) {
  auto* m = static_cast<PngMessages*>(png_get_error_ptr(png));
  std::snprintf(m->error, sizeof(m->error), "%s", message != nullptr ? message : "unknown error");
  png_longjmp(png, 1);
}

void OnPngWarning(png_structp png, png_const_charp message) {
  auto* m = static_cast<PngMessages*>(png_get_error_ptr(png));
  if (m->warning[0] == '\0') std::snprintf(m->warning, sizeof(m->warning), "%s", message != nullptr ? message : "");
}

void ReadPngBytes(png_structp png, png_bytep out, png_size_t length) {
  auto* src = static_cast<PngSource*>(png_get_io_ptr(png));
  if (std::fread(out, 1, length, src->file) != length) png_error(png, "file truncated (fewer bytes than the PNG needs)");
}

// The two phases that may longjmp live in functions with trivially
// destructible locals only, so no C++ object is skipped by the jump.
struct PngLayout {
  png_uint_32 width = 0, height = 0;
  int channels = 0, bit_depth = 0;
};

bool ReadPngHeader(png_structp png, png_infop info, PngLayout* layout) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_info(png, info);
  const int color = png_get_color_type(png, info);
  // Palette and sub-byte grey to 8 bits, transparency dropped, 16-bit samples
  // in host order: the decoded image is what OpenCV's IMREAD_UNCHANGED gives.
  // (Each transform is asked for only where it applies: libpng takes its
  // slower row-by-row path for any.)
  const int bit_depth = png_get_bit_depth(png, info);
  const bool transparency = png_get_valid(png, info, PNG_INFO_tRNS) != 0;
  if (color == PNG_COLOR_TYPE_PALETTE || bit_depth < 8 || transparency) png_set_expand(png);
  if ((color & PNG_COLOR_MASK_ALPHA) != 0 || transparency) png_set_strip_alpha(png);
  if (bit_depth == 16) png_set_swap(png);
  if (png_get_interlace_type(png, info) != PNG_INTERLACE_NONE) png_set_interlace_handling(png);
  png_read_update_info(png, info);
  layout->width = png_get_image_width(png, info);
  layout->height = png_get_image_height(png, info);
  layout->channels = png_get_channels(png, info);
  layout->bit_depth = png_get_bit_depth(png, info);
  return true;
}

bool ReadPngRows(png_structp png, png_bytepp rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_image(png, rows);
  png_read_end(png, nullptr);
  return true;
}

// Decodes the PNG `file` (positioned at its start).
cv::Mat DecodePng(std::FILE* file, uintmax_t file_bytes, const std::filesystem::path& path, std::string* why) {
  PngMessages messages;
  PngSource source{file};
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &messages, OnPngError, OnPngWarning);
  if (png == nullptr) {
    *why = "libpng could not start";
    return {};
  }
  png_infop info = png_create_info_struct(png);
  cv::Mat image;
  PngLayout layout;
  if (info != nullptr) {
    png_set_read_fn(png, &source, ReadPngBytes);
    // The dimensions libpng accepts by default (up to 10^6 per side) bound
    // what a header can make us allocate.
    if (ReadPngHeader(png, info, &layout)) {
      const uint64_t decoded_bytes = uint64_t{layout.width} * layout.height * static_cast<uint64_t>(layout.channels) *
                                     static_cast<uint64_t>(layout.bit_depth / 8);
      // Deflate expands at most ~1032:1: a header asking for more than its
      // file can hold is refused before the image is allocated.
      if (decoded_bytes > 1100 * uint64_t{file_bytes} + (uint64_t{1} << 20)) {
        std::snprintf(messages.error, sizeof(messages.error), "%ux%u pixels, more than a file of %llu bytes holds",
                      layout.width, layout.height, static_cast<unsigned long long>(file_bytes));
      } else if (decoded_bytes > kMaxDecodedImageBytes) {
        std::snprintf(messages.error, sizeof(messages.error), "%ux%u pixels, more than %llu MiB decoded", layout.width,
                      layout.height, static_cast<unsigned long long>(kMaxDecodedImageBytes >> 20));
      } else if ((layout.channels == 1 || layout.channels == 3) && (layout.bit_depth == 8 || layout.bit_depth == 16)) {
        const int depth = layout.bit_depth == 16 ? CV_16U : CV_8U;
        image.create(static_cast<int>(layout.height), static_cast<int>(layout.width), CV_MAKETYPE(depth, layout.channels));
        std::vector<png_bytep> rows(layout.height);
        for (png_uint_32 r = 0; r < layout.height; ++r) rows[r] = image.ptr(static_cast<int>(r));
        if (!ReadPngRows(png, rows.data())) image.release();
      } else if (messages.error[0] == '\0') {
        std::snprintf(messages.error, sizeof(messages.error), "%d channels of %d bits after expansion", layout.channels,
                      layout.bit_depth);
      }
    }
  } else {
    std::snprintf(messages.error, sizeof(messages.error), "out of memory");
  }
  png_destroy_read_struct(&png, info != nullptr ? &info : nullptr, nullptr);
  if (messages.warning[0] != '\0') spdlog::debug("{}: libpng warning: {}", path.string(), messages.warning);
  if (image.empty()) {
    *why = std::string("libpng: ") + (messages.error[0] != '\0' ? messages.error : "cannot decode");
    return {};
  }
  if (image.channels() == 3) cv::cvtColor(image, image, cv::COLOR_RGB2GRAY);
  return image;
}

}  // namespace

std::optional<cv::Size> ReadImageFileSize(const std::filesystem::path& path) {
  RequireRegularFile(path);
  std::ifstream in(path, std::ios::binary);
  std::string head(512, '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<size_t>(in.gcount()));
  if (IsPng(head)) {
    // Signature, then the IHDR chunk: length (4), "IHDR", width (4), height (4), big-endian.
    if (head.size() < 24 || head.compare(12, 4, "IHDR") != 0) return std::nullopt;
    auto be32 = [&](size_t at) {
      uint32_t v = 0;
      for (size_t i = 0; i < 4; ++i) v = (v << 8) | static_cast<unsigned char>(head[at + i]);
      return v;
    };
    const uint32_t w = be32(16), h = be32(20);
    if (w == 0 || h == 0 || w > 0x7fffffffu || h > 0x7fffffffu) return std::nullopt;
    return cv::Size(static_cast<int>(w), static_cast<int>(h));
  }
  if (head.size() >= 2 && head[0] == 'P' && head[1] >= '1' && head[1] <= '6') {
    size_t pos = 2;
    auto number = [&]() -> std::optional<int> {
      while (pos < head.size()) {
        if (std::isspace(static_cast<unsigned char>(head[pos])) != 0) {
          ++pos;
        } else if (head[pos] == '#') {
          while (pos < head.size() && head[pos] != '\n') ++pos;
        } else {
          break;
        }
      }
      int64_t v = 0;
      const size_t start = pos;
      while (pos < head.size() && std::isdigit(static_cast<unsigned char>(head[pos])) != 0 && v < (int64_t{1} << 31)) {
        v = v * 10 + (head[pos++] - '0');
      }
      if (pos == start || v <= 0 || v >= (int64_t{1} << 31)) return std::nullopt;
      return static_cast<int>(v);
    };
    const std::optional<int> w = number();
    const std::optional<int> h = w ? number() : std::nullopt;
    if (!w || !h) return std::nullopt;
    return cv::Size(*w, *h);
  }
  return std::nullopt;
}

cv::Mat ReadGreyImageFile(const std::filesystem::path& path, std::string* why) {
  std::string reason;
  cv::Mat img;
  try {
    RequireRegularFile(path);
    const std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
    if (file == nullptr) throw Error(path.string(), "", "a readable file");
    std::string head(kPngSignature.size(), '\0');
    head.resize(std::fread(head.data(), 1, head.size(), file.get()));
    const bool png = IsPng(head);
    if (png) {
      std::rewind(file.get());
      std::error_code size_ec;
      const uintmax_t bytes = std::filesystem::file_size(path, size_ec);
      img = DecodePng(file.get(), size_ec ? 0 : bytes, path, &reason);
    } else {
      const std::string bytes = ReadFileBytes(path);
      const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
      img = bytes.empty() ? cv::Mat() : cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
      if (img.empty()) reason = "not an image OpenCV can decode";
      if (!img.empty() && img.channels() == 3) cv::cvtColor(img, img, cv::COLOR_BGR2GRAY);
      if (!img.empty() && img.channels() == 4) cv::cvtColor(img, img, cv::COLOR_BGRA2GRAY);
    }
  } catch (const Error& e) {
    reason = e.expectation().empty() ? e.what() : "expected " + e.expectation();
  } catch (const cv::Exception& e) {
    reason = "OpenCV: " + e.msg;
    img.release();
  }
  if (!img.empty() && img.depth() == CV_16U) img.convertTo(img, CV_8U, 1.0 / 257.0);
  if (!img.empty() && img.type() != CV_8UC1) {
    reason = "an image of " + std::to_string(img.channels()) + " channels of an unsupported depth";
    img.release();
  }
  if (img.empty() && why != nullptr) *why = reason.empty() ? "cannot decode" : reason;
  return img;
}

void WriteImageFile(const std::filesystem::path& path, const cv::Mat& image) {
  AtomicFile file(path);
  if (!cv::imwrite(file.temp_path().string(), image)) throw Error(path.string(), "", "a writable image file");
  file.Commit();
}

}  // namespace traverse
