#include "traverse/io/kitti.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <optional>

#include "traverse/io/image_file.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

// KITTI records at 10 Hz (Geiger et al. 2013).
constexpr double kKittiFramePeriod = 0.1;

std::filesystem::path FirstExistingDir(const std::filesystem::path& dir, std::initializer_list<const char*> names) {
  for (const char* n : names) {
    if (std::filesystem::is_directory(dir / n)) return dir / n;
  }
  return {};
}

std::vector<std::string> ListImages(const std::filesystem::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    const std::string ext = entry.path().extension().string();
    if (ext == ".png" || ext == ".PNG" || ext == ".pgm") {
      RequireRegularFile(entry.path());  // a FIFO or folder named like a frame is not skipped silently
      names.push_back(entry.path().filename().string());
    }
  }
  std::sort(names.begin(), names.end());
  return names;
}

Matrix3x4d ParseProjection(const std::vector<std::string_view>& numbers, const std::string& source, int line,
                           const std::string& field) {
  if (numbers.size() != 12) {
    throw Error(source, line, field, "12 numbers (row-major 3x4 projection matrix), got " + std::to_string(numbers.size()));
  }
  Matrix3x4d p;
  for (int i = 0; i < 12; ++i) p(i / 4, i % 4) = ParseDouble(numbers[static_cast<size_t>(i)], source, line, field);
  return p;
}

}  // namespace

KittiCalibration ParseKittiCalibration(std::string_view text, const std::string& source) {
  KittiCalibration calib;
  bool has_p0 = false;
  int unlabelled = 0;
  LineReader reader(text);
  std::string_view line;
  while (reader.Next(&line)) {
    std::string_view t = Trim(line);
    if (t.empty() || t.front() == '#') continue;
    std::string label;
    if (const size_t colon = t.find(':'); colon != std::string_view::npos) {
      label = std::string(Trim(t.substr(0, colon)));
      t = t.substr(colon + 1);
    } else {
      label = unlabelled == 0 ? "P0" : unlabelled == 1 ? "P1" : "";
      ++unlabelled;
    }
    if (label == "P0") {
      calib.p0 = ParseProjection(SplitWhitespace(t), source, reader.line_number(), "P0");
      has_p0 = true;
    } else if (label == "P1") {
      calib.p1 = ParseProjection(SplitWhitespace(t), source, reader.line_number(), "P1");
      calib.has_p1 = true;
    }
  }
  if (!has_p0) throw Error(source, "P0", "a 3x4 projection matrix for the left camera");
  const Matrix3x4d& p = calib.p0;
  if (!(p(0, 0) > 0 && p(1, 1) > 0) || p(0, 1) != 0 || p(1, 0) != 0 || p(2, 0) != 0 || p(2, 1) != 0 || p(2, 2) != 1) {
    throw Error(source, "P0", "a rectified projection matrix [fx 0 cx tx; 0 fy cy ty; 0 0 1 tz] with fx, fy > 0");
  }
  if (calib.has_p1) {
    const Matrix3x4d& q = calib.p1;
    if (!(q(0, 0) > 0 && q(1, 1) > 0) || q(0, 1) != 0 || q(1, 0) != 0 || q(2, 0) != 0 || q(2, 1) != 0 || q(2, 2) != 1) {
      throw Error(source, "P1", "a rectified projection matrix [fx 0 cx tx; 0 fy cy ty; 0 0 1 tz] with fx, fy > 0");
    }
    if (!(q(0, 3) < 0)) {
      throw Error(source, "P1", fmt::format("a right camera with positive baseline (P1[0][3] = -fx*B < 0), got {}",
                                            q(0, 3)));
    }
    // A baseline of a rover or car rig, not what a denormal fx makes of it.
    const double baseline = -q(0, 3) / q(0, 0);
    if (!std::isfinite(baseline) || baseline > 1000.0) {
      throw Error(source, "P1", fmt::format("a stereo baseline -P1[0][3] / P1[0][0] of at most 1000 m, got {}", baseline));
    }
  }
  return calib;
}

bool LooksLikeKittiSequence(const std::filesystem::path& dir) {
  return std::filesystem::is_regular_file(dir / "calib.txt") && !FirstExistingDir(dir, {"image_0", "image_l"}).empty();
}

Rigid3d KittiRoverFromCamera() {
  return Rigid3d(RoverFromForwardCameraRotation(), Eigen::Vector3d(0.0, 0.0, kKittiCameraHeight));
}

Dataset ReadKittiDataset(const std::filesystem::path& dir) {
  const std::string calib_path = (dir / "calib.txt").string();
  const KittiCalibration calib = ParseKittiCalibration(ReadFileBytes(calib_path), calib_path);
  const std::filesystem::path left_dir = FirstExistingDir(dir, {"image_0", "image_l"});
  const std::filesystem::path right_dir = FirstExistingDir(dir, {"image_1", "image_r"});
  if (left_dir.empty()) throw Error(dir.string(), "image_0", "a folder of left images (image_0/ or image_l/)");

  Dataset ds;
  ds.root = dir;
  ds.source = "kitti";
  ds.name = dir.filename().empty() ? dir.parent_path().filename().string() : dir.filename().string();

  const std::vector<std::string> left = ListImages(left_dir);
  if (left.empty()) throw Error(left_dir.string(), "", "PNG images");
  std::optional<cv::Size> first = ReadImageFileSize(left_dir / left.front());
  if (!first) {
    std::string why;
    const cv::Mat decoded = ReadGreyImageFile(left_dir / left.front(), &why);
    if (decoded.empty()) throw Error((left_dir / left.front()).string(), "", "a readable image (" + why + ")");
    first = decoded.size();
  }

  const Matrix3x4d& p0 = calib.p0;
  DatasetCamera cam_left;
  cam_left.name = "left";
  cam_left.intrinsics = PinholeCamera(p0(0, 0), p0(1, 1), p0(0, 2), p0(1, 2), first->width, first->height, {}, calib_path);
  cam_left.rover_from_camera = KittiRoverFromCamera();
  cam_left.rectified = true;
  ds.cameras.push_back(cam_left);

  std::vector<std::string> right;
  if (!right_dir.empty() && calib.has_p1) {
    right = ListImages(right_dir);
    if (right != left) {
      throw Error(right_dir.string(), "", fmt::format("the same {} image names as {}", left.size(), left_dir.string()));
    }
    const double baseline = -calib.p1(0, 3) / calib.p1(0, 0);
    DatasetCamera cam_right = cam_left;
    cam_right.name = "right";
    const Matrix3x4d& p1 = calib.p1;
    cam_right.intrinsics = PinholeCamera(p1(0, 0), p1(1, 1), p1(0, 2), p1(1, 2), first->width, first->height, {}, calib_path);
    // The right camera sits `baseline` metres along the left camera's x axis.
    cam_right.rover_from_camera = cam_left.rover_from_camera * Rigid3d(Eigen::Quaterniond::Identity(),
                                                                        Eigen::Vector3d(baseline, 0, 0));
    ds.cameras.push_back(cam_right);
    ds.stereo = StereoPairing{"left", "right"};
  }

  std::vector<double> times;
  if (std::filesystem::exists(dir / "times.txt")) {
    times = ReadTimes(dir / "times.txt");
    if (times.size() != left.size()) {
      throw Error((dir / "times.txt").string(), "time",
                  fmt::format("one time per image ({}), got {}", left.size(), times.size()));
    }
  } else {
    spdlog::warn("{}: no times.txt; assuming KITTI's 10 Hz frame rate", dir.string());
    for (size_t i = 0; i < left.size(); ++i) times.push_back(kKittiFramePeriod * static_cast<double>(i));
  }

  const std::string left_rel = left_dir.filename().string();
  const std::string right_rel = right_dir.empty() ? "" : right_dir.filename().string();
  for (size_t i = 0; i < left.size(); ++i) {
    Frame f;
    f.index = static_cast<int64_t>(i);
    f.t = times[i];
    f.left = left_rel + "/" + left[i];
    if (!right.empty()) f.right = right_rel + "/" + right[i];
    ds.frames.push_back(std::move(f));
  }

  if (std::filesystem::exists(dir / "poses.txt")) {
    const std::vector<Rigid3d> poses = ReadKittiPoses(dir / "poses.txt");
    if (poses.size() != left.size()) {
      throw Error((dir / "poses.txt").string(), "pose",
                  fmt::format("one pose per image ({}), got {}", left.size(), poses.size()));
    }
    // world_from_rover_i = rover_from_cam · cam0_from_cam_i · cam_from_rover, so that F0 is the rover at frame 0.
    const Rigid3d rover_from_cam = KittiRoverFromCamera();
    const Rigid3d cam0_from_world = poses.front().Inverse();
    Trajectory gt;
    for (size_t i = 0; i < poses.size(); ++i) {
      gt.Add(times[i], rover_from_cam * (cam0_from_world * poses[i]) * rover_from_cam.Inverse());
    }
    ds.groundtruth = std::move(gt);
  }
  return ds;
}

}  // namespace traverse
