#include "traverse/io/devon.h"

#include <gtest/gtest.h>

#include <fstream>

#include "test_support.h"
#include "traverse/io/json_file.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

using ::traverse::testing::ErrorMessage;
using ::traverse::testing::TempDir;
using ::traverse::testing::WriteText;

bool Contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

const char* kHeader = "uL1,vL1,uR1,vR1,uL2,vL2,uR2,vR2\n";
const char* kRow = "291.141,203.803,256.219,203.385,296.200,220.392,260.177,219.965\n";

std::string Calibration(const std::string& baseline = "0.24", const std::string& focal = "387.6") {
  return "{\"baseline_m\": " + baseline + ", \"focal_px\": " + focal +
         ", \"cu_px\": 253.75, \"cv_px\": 185.1, \"width\": 8, \"height\": 6}\n";
}

void WritePgm(const std::filesystem::path& path, int width, int height) {
  std::ofstream out(path, std::ios::binary);
  out << "P5\n# test\n" << width << " " << height << "\n255\n" << std::string(static_cast<size_t>(width * height), '\x40');
}

// A small, valid Devon folder: frames first..last, one match per step.
void MakeFolder(const std::filesystem::path& dir, int first, int last) {
  std::filesystem::create_directories(dir / "images");
  std::filesystem::create_directories(dir / "matches");
  WriteText(dir / "calibration.json", Calibration());
  for (int id = first; id <= last; ++id) {
    char name[64];
    std::snprintf(name, sizeof(name), "grey-rectified-left-%06d.pgm", id);
    WritePgm(dir / "images" / name, 8, 6);
    if (id < last) WriteText(dir / "matches" / DevonMatchFileName(id, id + 1), std::string(kHeader) + kRow + kRow);
  }
}

int CountDataLines(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::string line;
  int n = -1;  // the header
  while (std::getline(in, line)) {
    if (!line.empty()) ++n;
  }
  return n;
}

TEST(Devon, ReadsTheRealSequence) {
  TRV_REQUIRE_DATA("devon_island");
  const std::filesystem::path dir = testing::DataDir() / "devon_island";
  ASSERT_TRUE(LooksLikeDevonSequence(dir));
  const DevonSequence seq = ReadDevonSequence(dir);

  // The calibration as the file states it.
  const nlohmann::json calib = ReadJsonFile(dir / "calibration.json");
  EXPECT_EQ(seq.calibration.baseline_m, calib["baseline_m"].get<double>());
  EXPECT_EQ(seq.calibration.focal_px, calib["focal_px"].get<double>());
  EXPECT_EQ(seq.calibration.cu_px, calib["cu_px"].get<double>());
  EXPECT_EQ(seq.calibration.cv_px, calib["cv_px"].get<double>());
  EXPECT_EQ(seq.calibration.width, 512);
  EXPECT_EQ(seq.calibration.height, 384);

  // 101 frames with consecutive ids, 100 steps between them.
  ASSERT_EQ(seq.frames.size(), 101u);
  ASSERT_EQ(seq.steps.size(), 100u);
  for (size_t k = 0; k < seq.frames.size(); ++k) {
    EXPECT_EQ(seq.frames[k].id, seq.frames[0].id + static_cast<int64_t>(k));
    EXPECT_TRUE(std::filesystem::is_regular_file(seq.frames[k].left_image));
  }
  size_t total = 0;
  for (size_t k = 0; k < seq.steps.size(); ++k) {
    const StepMatches& s = seq.steps[k];
    EXPECT_EQ(s.from_id, seq.frames[k].id);
    EXPECT_EQ(s.to_id, seq.frames[k + 1].id);
    EXPECT_EQ(s.file.filename().string(), DevonMatchFileName(s.from_id, s.to_id));
    // Every data line of the file became one match (counted independently of the CSV reader).
    EXPECT_EQ(static_cast<int>(s.matches.size()), CountDataLines(s.file)) << s.file;
    total += s.matches.size();
    for (const MatchQuad& m : s.matches) {
      // Rectified pixel coordinates inside the 512×384 images.
      for (double u : {m.u_left1, m.u_right1, m.u_left2, m.u_right2}) EXPECT_TRUE(u > -1.0 && u < 513.0);
      for (double v : {m.v_left1, m.v_right1, m.v_left2, m.v_right2}) EXPECT_TRUE(v > -1.0 && v < 385.0);
    }
  }
  EXPECT_GT(total, 100u * 100u);

  // As a RectifiedStereo: z = f b / d, and Q maps (u, v, d, 1) to the same point.
  const RectifiedStereo rect = seq.calibration.ToRectifiedStereo();
  EXPECT_NEAR(rect.DisparityToDepth(10.0), calib["focal_px"].get<double>() * calib["baseline_m"].get<double>() / 10.0, 1e-12);
  const Eigen::Vector4d h = rect.q * Eigen::Vector4d(300.0, 200.0, 10.0, 1.0);
  const std::optional<Eigen::Vector3d> p = rect.Triangulate(300.0, 200.0, 290.0);
  ASSERT_TRUE(p.has_value());
  EXPECT_LT((h.head<3>() / h(3) - *p).norm(), 1e-12);
}

TEST(Devon, ReadsASyntheticFolder) {
  TempDir dir;
  MakeFolder(dir.path(), 5, 8);
  WriteText(dir / "matches" / "000001_000009.csv", std::string(kHeader) + kRow);  // not a step: ignored
  ASSERT_TRUE(LooksLikeDevonSequence(dir.path()));
  const DevonSequence seq = ReadDevonSequence(dir.path());
  ASSERT_EQ(seq.frames.size(), 4u);
  ASSERT_EQ(seq.steps.size(), 3u);
  EXPECT_EQ(seq.steps[2].from_id, 7);
  EXPECT_EQ(seq.steps[2].to_id, 8);
  ASSERT_EQ(seq.steps[0].matches.size(), 2u);
  EXPECT_EQ(seq.steps[0].matches[1].v_right2, 219.965);
  EXPECT_EQ(seq.steps[0].matches[1].u_right1, 256.219);
}

TEST(Devon, ColumnsInAnyOrder) {
  TempDir dir;
  WriteText(dir / "m.csv", "vR2,uR2,vL2,uL2,vR1,uR1,vL1,uL1,extra\n8,7,6,5,4,3,2,1,99\n");
  const std::vector<MatchQuad> m = ReadDevonMatches(dir / "m.csv");
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].u_left1, 1.0);
  EXPECT_EQ(m[0].v_left1, 2.0);
  EXPECT_EQ(m[0].u_right1, 3.0);
  EXPECT_EQ(m[0].v_right1, 4.0);
  EXPECT_EQ(m[0].u_left2, 5.0);
  EXPECT_EQ(m[0].v_right2, 8.0);
}

TEST(Devon, CalibrationErrorsNameTheField) {
  TempDir dir;
  const auto path = dir / "calibration.json";
  WriteText(path, Calibration("0"));
  EXPECT_EQ(ErrorMessage([&] { ReadDevonCalibration(path); }),
            path.string() + ": baseline_m: expected a positive baseline in metres, got 0");
  WriteText(path, Calibration("-0.24"));
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonCalibration(path); }), "baseline_m: expected a positive baseline in metres, got -0.24"));
  WriteText(path, Calibration("0.24", "0"));
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonCalibration(path); }), "focal_px: expected a positive focal length"));
  WriteText(path, "{\"baseline_m\": 0.24, \"focal_px\": 387.6, \"cu_px\": 253.75, \"cv_px\": 185.1, \"width\": 8}");
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonCalibration(path); }), "height"));
  WriteText(path, "{\"baseline_m\": 0.24, \"focal_px\": 387.6, \"cu_px\": 253.75, \"cv_px\": 185.1, \"width\": 0, \"height\": 6}");
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonCalibration(path); }), "width: expected a positive image width"));
  WriteText(path, "{\"baseline_m\": \"wide\"}");
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonCalibration(path); }), "baseline_m"));
}

TEST(Devon, MatchFileErrorsNameFileLineAndColumn) {
  TempDir dir;
  const auto empty = dir / "000005_000006.csv";
  WriteText(empty, kHeader);
  EXPECT_EQ(ErrorMessage([&] { ReadDevonMatches(empty); }), empty.string() + ": rows: expected at least one match");
  WriteText(empty, "");
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonMatches(empty); }), "header"));

  const auto bad = dir / "bad.csv";
  WriteText(bad, std::string(kHeader) + kRow + "291.1,203.8,abc,203.3,296.2,220.3,260.1,219.9\n");
  EXPECT_EQ(ErrorMessage([&] { ReadDevonMatches(bad); }), bad.string() + ":3: uR1: expected a number, got 'abc'");
  WriteText(bad, std::string(kHeader) + "291.1,203.8,256.2,nan,296.2,220.3,260.1,219.9\n");
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonMatches(bad); }), ":2: vR1: expected a"));
  WriteText(bad, std::string(kHeader) + "291.1,203.8,256.2\n");
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonMatches(bad); }), ":2: row: expected 8 fields"));
  WriteText(bad, "uL1,vL1,uR1,vR1,uL2,vL2,uR2\n1,2,3,4,5,6,7\n");
  EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonMatches(bad); }), "header: expected columns vR2"));
}

TEST(Devon, FolderErrors) {
  {
    TempDir dir;
    MakeFolder(dir.path(), 1, 4);
    std::filesystem::remove(dir / "matches" / "000002_000003.csv");
    const std::string msg = ErrorMessage([&] { ReadDevonSequence(dir.path()); });
    EXPECT_TRUE(Contains(msg, "000002_000003.csv")) << msg;
    EXPECT_TRUE(Contains(msg, "the matches of frames 2 -> 3")) << msg;
  }
  {
    TempDir dir;
    MakeFolder(dir.path(), 1, 4);
    WriteText(dir / "matches" / "000003_000004.csv", kHeader);
    EXPECT_EQ(ErrorMessage([&] { ReadDevonSequence(dir.path()); }),
              (dir / "matches" / "000003_000004.csv").string() + ": rows: expected at least one match");
  }
  {
    TempDir dir;
    MakeFolder(dir.path(), 1, 3);
    WritePgm(dir / "images" / "grey-rectified-left-000002.pgm", 16, 6);
    EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonSequence(dir.path()); }),
                         "grey-rectified-left-000002.pgm: size: expected 8x6 pixels as in calibration.json, got 16x6"));
    WriteText(dir / "images" / "grey-rectified-left-000002.pgm", "not an image");
    EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonSequence(dir.path()); }), "header: expected a PGM image"));
  }
  {
    TempDir dir;
    MakeFolder(dir.path(), 1, 1);
    EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonSequence(dir.path()); }), "at least two"));
  }
  {
    TempDir dir;
    MakeFolder(dir.path(), 1, 2);
    WriteText(dir / "calibration.json", Calibration("0.0"));
    EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonSequence(dir.path()); }), "calibration.json: baseline_m"));
  }
  {
    TempDir dir;
    EXPECT_FALSE(LooksLikeDevonSequence(dir.path()));
    WriteText(dir / "calibration.json", Calibration());
    EXPECT_FALSE(LooksLikeDevonSequence(dir.path()));
    EXPECT_TRUE(Contains(ErrorMessage([&] { ReadDevonSequence(dir.path()); }), "images"));
  }
}

}  // namespace
}  // namespace traverse
