#include "traverse/io/image_file.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test_support.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

cv::Mat Noise(int rows, int cols, int type, uint64_t seed) {
  cv::Mat m(rows, cols, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, type == CV_16UC1 || type == CV_16UC3 ? 65536 : 256);
  return m;
}

double MaxDiff(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return 1e9;
  return cv::norm(a, b, cv::NORM_INF);
}

// The decoded grey image is what OpenCV's imread + the old conversions give,
// for every PNG layout a dataset may hold.
TEST(ImageFileTest, PngDecodesAsOpenCvDoes) {
  testing::TempDir dir;
  struct Case {
    const char* name;
    cv::Mat image;
  };
  const std::vector<Case> cases = {{"grey8.png", Noise(37, 53, CV_8UC1, 1)},
                                   {"grey16.png", Noise(20, 31, CV_16UC1, 2)},
                                   {"bgr8.png", Noise(19, 23, CV_8UC3, 3)},
                                   {"bgr16.png", Noise(11, 17, CV_16UC3, 4)},
                                   {"bgra8.png", Noise(9, 14, CV_8UC4, 5)}};
  for (const Case& c : cases) {
    const std::filesystem::path p = dir / c.name;
    ASSERT_TRUE(cv::imwrite(p.string(), c.image));
    cv::Mat expected = cv::imread(p.string(), cv::IMREAD_UNCHANGED);
    if (expected.channels() == 3) cv::cvtColor(expected, expected, cv::COLOR_BGR2GRAY);
    if (expected.channels() == 4) cv::cvtColor(expected, expected, cv::COLOR_BGRA2GRAY);
    if (expected.depth() == CV_16U) expected.convertTo(expected, CV_8U, 1.0 / 257.0);
    std::string why;
    const cv::Mat got = ReadGreyImageFile(p, &why);
    ASSERT_FALSE(got.empty()) << c.name << ": " << why;
    EXPECT_EQ(got.type(), CV_8UC1) << c.name;
    // Colour is converted after decoding in both; 16-bit colour may round
    // differently by one grey level (grey, then scaled, in both orders).
    EXPECT_LE(MaxDiff(got, expected), c.image.depth() == CV_16U && c.image.channels() == 3 ? 1.0 : 0.0) << c.name;
    EXPECT_EQ(ReadImageFileSize(p), std::optional<cv::Size>(c.image.size())) << c.name;
  }
  // An interlaced or palette PNG is not written by OpenCV; a PGM goes through OpenCV's own decoder.
  const cv::Mat pgm = Noise(13, 29, CV_8UC1, 6);
  ASSERT_TRUE(cv::imwrite((dir / "x.pgm").string(), pgm));
  EXPECT_EQ(MaxDiff(ReadGreyImageFile(dir / "x.pgm"), pgm), 0.0);
  EXPECT_EQ(ReadImageFileSize(dir / "x.pgm"), std::optional<cv::Size>(cv::Size(29, 13)));
}

// Damaged files give an empty image and libpng's reason, and libpng prints
// nothing of its own.
TEST(ImageFileTest, DamagedPngsAreReasonsNotStderrLines) {
  testing::TempDir dir;
  ASSERT_TRUE(cv::imwrite((dir / "ok.png").string(), Noise(64, 64, CV_8UC1, 7)));
  const std::string png = ReadFileBytes(dir / "ok.png");
  std::string crc = png;
  crc[png.size() / 2] = static_cast<char>(crc[png.size() / 2] ^ 0x55);
  testing::WriteText(dir / "crc.png", crc);
  testing::WriteText(dir / "cut.png", png.substr(0, png.size() / 3));
  testing::WriteText(dir / "header.png", png.substr(0, 20));
  testing::WriteText(dir / "junk.png", "not an image at all");
  ::testing::internal::CaptureStderr();
  std::string why_crc, why_cut, why_header, why_junk;
  EXPECT_TRUE(ReadGreyImageFile(dir / "crc.png", &why_crc).empty());
  EXPECT_TRUE(ReadGreyImageFile(dir / "cut.png", &why_cut).empty());
  EXPECT_TRUE(ReadGreyImageFile(dir / "header.png", &why_header).empty());
  EXPECT_TRUE(ReadGreyImageFile(dir / "junk.png", &why_junk).empty());
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(err, "");
  EXPECT_EQ(why_crc.rfind("libpng: ", 0), 0u) << why_crc;
  EXPECT_NE(why_cut.find("truncated"), std::string::npos) << why_cut;
  EXPECT_EQ(why_header.rfind("libpng: ", 0), 0u) << why_header;
  EXPECT_EQ(why_junk, "not an image OpenCV can decode");
  // The header of the truncated file still tells its size.
  EXPECT_EQ(ReadImageFileSize(dir / "cut.png"), std::optional<cv::Size>(cv::Size(64, 64)));
  EXPECT_EQ(ReadImageFileSize(dir / "junk.png"), std::nullopt);
}

TEST(ImageFileTest, NonRegularFilesAreRefusedWithoutOpening) {
  testing::TempDir dir;
  ASSERT_EQ(::mkfifo((dir / "pipe.png").c_str(), 0600), 0);
  std::string why;
  EXPECT_TRUE(ReadGreyImageFile(dir / "pipe.png", &why).empty());  // returns: a FIFO is never opened
  EXPECT_EQ(why, "expected a regular file, got a named pipe (FIFO)");
  EXPECT_EQ(testing::ErrorMessage([&] { ReadImageFileSize(dir / "pipe.png"); }),
            (dir / "pipe.png").string() + ": expected a regular file, got a named pipe (FIFO)");
  EXPECT_TRUE(ReadGreyImageFile(dir.path(), &why).empty());
  EXPECT_EQ(why, "expected a regular file, got a folder");
  EXPECT_TRUE(ReadGreyImageFile(dir / "missing.png", &why).empty());
  EXPECT_EQ(why, "expected a readable file");
}

}  // namespace
}  // namespace traverse
