#include "traverse/io/devon.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <map>
#include <optional>
#include <string_view>

#include "traverse/io/csv.h"
#include "traverse/io/json_file.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

constexpr std::string_view kImagePrefix = "grey-rectified-left-";
constexpr std::string_view kImageSuffix = ".pgm";
const std::vector<std::string> kMatchColumns = {"uL1", "vL1", "uR1", "vR1", "uL2", "vL2", "uR2", "vR2"};

// A frame id of 1 to 9 decimal digits, or nullopt.
std::optional<int64_t> ParseId(std::string_view digits) {
  if (digits.empty() || digits.size() > 9) return std::nullopt;
  int64_t id = 0;
  for (char c : digits) {
    if (!std::isdigit(static_cast<unsigned char>(c))) return std::nullopt;
    id = id * 10 + (c - '0');
  }
  return id;
}

// "AAAAAA_BBBBBB.csv" -> (A, B).
std::optional<std::pair<int64_t, int64_t>> ParseMatchFileName(const std::string& name) {
  if (name.size() < 4 || name.substr(name.size() - 4) != ".csv") return std::nullopt;
  const std::string_view stem = std::string_view(name).substr(0, name.size() - 4);
  const size_t sep = stem.find('_');
  if (sep == std::string_view::npos) return std::nullopt;
  const auto a = ParseId(stem.substr(0, sep));
  const auto b = ParseId(stem.substr(sep + 1));
  if (!a || !b) return std::nullopt;
  return std::make_pair(*a, *b);
}

// Width and height from a binary (P5) or ASCII (P2) PGM header.
std::pair<int, int> ReadPgmSize(const std::filesystem::path& file) {
  RequireRegularFile(file);
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error(file.string(), "", "a readable file");
  std::string head(512, '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<size_t>(in.gcount()));
  size_t pos = 0;
  // Next whitespace-separated token, skipping '#' comments to the end of line.
  auto token = [&]() -> std::string_view {
    while (pos < head.size()) {
      if (std::isspace(static_cast<unsigned char>(head[pos]))) {
        ++pos;
      } else if (head[pos] == '#') {
        while (pos < head.size() && head[pos] != '\n') ++pos;
      } else {
        break;
      }
    }
    const size_t start = pos;
    while (pos < head.size() && !std::isspace(static_cast<unsigned char>(head[pos])) && head[pos] != '#') ++pos;
    return std::string_view(head).substr(start, pos - start);
  };
  const std::string_view magic = token();
  if (magic != "P5" && magic != "P2") throw Error(file.string(), "header", "a PGM image (magic P5 or P2)");
  const auto w = ParseId(token());
  const auto h = ParseId(token());
  if (!w || !h || *w == 0 || *h == 0) throw Error(file.string(), "header", "a PGM width and height");
  return {static_cast<int>(*w), static_cast<int>(*h)};
}

std::string Number(double v) { return fmt::format("{}", v); }

}  // namespace

PinholeCamera DevonCalibration::LeftCamera() const {
  return PinholeCamera(focal_px, focal_px, cu_px, cv_px, width, height, {}, "Devon calibration");
}

RectifiedStereo DevonCalibration::ToRectifiedStereo() const {
  const PinholeCamera camera = LeftCamera();
  RectifiedStereo rect{camera, camera, Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity(), baseline_m,
                       Eigen::Matrix4d::Zero(), {}, {}, {}, {}};
  // OpenCV's Q with CALIB_ZERO_DISPARITY: (u, v, d, 1) -> (u − cu, v − cv, f, d / b).
  rect.q << 1, 0, 0, -cu_px,  //
      0, 1, 0, -cv_px,        //
      0, 0, 0, focal_px,      //
      0, 0, 1.0 / baseline_m, 0;
  return rect;
}

DevonCalibration ReadDevonCalibration(const std::filesystem::path& file) {
  const JsonDocument doc(file);
  const JsonReader root = doc.Root();
  DevonCalibration c;
  c.baseline_m = root.Double("baseline_m");
  if (!(c.baseline_m > 0.0)) {
    root.Fail("baseline_m", "a positive baseline in metres, got " + Number(c.baseline_m));
  }
  c.focal_px = root.Double("focal_px");
  if (!(c.focal_px > 0.0)) root.Fail("focal_px", "a positive focal length in pixels, got " + Number(c.focal_px));
  c.cu_px = root.Double("cu_px");
  c.cv_px = root.Double("cv_px");
  const int64_t width = root.Int("width");
  const int64_t height = root.Int("height");
  if (width <= 0 || width > 1'000'000) root.Fail("width", "a positive image width in pixels, got " + std::to_string(width));
  if (height <= 0 || height > 1'000'000) {
    root.Fail("height", "a positive image height in pixels, got " + std::to_string(height));
  }
  c.width = static_cast<int>(width);
  c.height = static_cast<int>(height);
  return c;
}

std::vector<MatchQuad> ReadDevonMatches(const std::filesystem::path& file) {
  const CsvTable table = ReadCsv(file, kMatchColumns);
  if (table.num_rows() == 0) throw Error(file.string(), "rows", "at least one match");
  size_t col[8];
  for (size_t k = 0; k < 8; ++k) col[k] = table.Column(kMatchColumns[k]);
  std::vector<MatchQuad> out(table.num_rows());
  for (size_t r = 0; r < table.num_rows(); ++r) {
    MatchQuad& m = out[r];
    double* fields[8] = {&m.u_left1, &m.v_left1, &m.u_right1, &m.v_right1,
                         &m.u_left2, &m.v_left2, &m.u_right2, &m.v_right2};
    for (size_t k = 0; k < 8; ++k) *fields[k] = table.Double(r, col[k]);
  }
  return out;
}

bool LooksLikeDevonSequence(const std::filesystem::path& dir) {
  std::error_code ec;
  // Any file type at calibration.json: a FIFO or folder there is then
  // refused by name by ReadDevonCalibration, not taken for another layout.
  return std::filesystem::exists(std::filesystem::symlink_status(dir / "calibration.json", ec)) &&
         std::filesystem::is_directory(dir / "images", ec) && std::filesystem::is_directory(dir / "matches", ec);
}

std::string DevonMatchFileName(int64_t from_id, int64_t to_id) {
  return fmt::format("{:06d}_{:06d}.csv", from_id, to_id);
}

DevonSequence ReadDevonSequence(const std::filesystem::path& dir) {
  DevonSequence seq;
  seq.root = dir;
  seq.calibration = ReadDevonCalibration(dir / "calibration.json");

  const std::filesystem::path images = dir / "images";
  const std::filesystem::path matches = dir / "matches";
  if (!std::filesystem::is_directory(images)) {
    throw Error(images.string(), "", "a folder of grey-rectified-left-NNNNNN.pgm images");
  }
  if (!std::filesystem::is_directory(matches)) {
    throw Error(matches.string(), "", "a folder of AAAAAA_BBBBBB.csv match files");
  }

  for (const auto& entry : std::filesystem::directory_iterator(images)) {
    const std::string name = entry.path().filename().string();
    if (!name.starts_with(kImagePrefix) || !name.ends_with(kImageSuffix)) continue;
    RequireRegularFile(entry.path());  // a FIFO or folder named like a frame is not skipped silently
    const auto id = ParseId(std::string_view(name).substr(
        kImagePrefix.size(), name.size() - kImagePrefix.size() - kImageSuffix.size()));
    if (!id) throw Error(entry.path().string(), "file name", "grey-rectified-left-NNNNNN.pgm with a numeric NNNNNN");
    seq.frames.push_back({*id, entry.path()});
  }
  std::sort(seq.frames.begin(), seq.frames.end(),
            [](const DevonFrame& a, const DevonFrame& b) { return a.id < b.id; });
  for (size_t k = 1; k < seq.frames.size(); ++k) {
    if (seq.frames[k].id == seq.frames[k - 1].id) {
      throw Error(seq.frames[k].left_image.string(), "file name",
                  fmt::format("one image per frame id, but {} and {} are both frame {}",
                              seq.frames[k - 1].left_image.filename().string(),
                              seq.frames[k].left_image.filename().string(), seq.frames[k].id));
    }
  }
  if (seq.frames.size() < 2) {
    throw Error(images.string(), "", fmt::format("at least two grey-rectified-left-NNNNNN.pgm images, got {}",
                                                 seq.frames.size()));
  }
  for (const DevonFrame& f : seq.frames) {
    const auto [w, h] = ReadPgmSize(f.left_image);
    if (w != seq.calibration.width || h != seq.calibration.height) {
      throw Error(f.left_image.string(), "size",
                  fmt::format("{}x{} pixels as in calibration.json, got {}x{}", seq.calibration.width,
                              seq.calibration.height, w, h));
    }
  }

  // Every match file that parses as AAAAAA_BBBBBB.csv, by its pair of ids.
  std::map<std::pair<int64_t, int64_t>, std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(matches)) {
    if (const auto ids = ParseMatchFileName(entry.path().filename().string())) {
      RequireRegularFile(entry.path());
      files[*ids] = entry.path();
    }
  }
  for (size_t k = 0; k + 1 < seq.frames.size(); ++k) {
    const int64_t a = seq.frames[k].id;
    const int64_t b = seq.frames[k + 1].id;
    const auto it = files.find({a, b});
    if (it == files.end()) {
      throw Error((matches / DevonMatchFileName(a, b)).string(), "",
                  fmt::format("a file: the matches of frames {} -> {}, as for every pair of consecutive images", a, b));
    }
    seq.steps.push_back({a, b, it->second, ReadDevonMatches(it->second)});
    files.erase(it);
  }
  for (const auto& [ids, path] : files) {
    spdlog::warn("{}: ignored: not a pair of consecutive frames in {}", path.string(), images.string());
  }
  return seq;
}

}  // namespace traverse
