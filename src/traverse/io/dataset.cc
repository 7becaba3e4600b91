#include "traverse/io/dataset.h"

#include <fmt/format.h>

#include <cmath>
#include <set>

#include "traverse/io/csv.h"
#include "traverse/io/json_file.h"
#include "traverse/io/kitti.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/util/atomic_file.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

constexpr const char* kFormatName = "traverse-dataset";
constexpr int kFormatVersion = 1;

DatasetCamera CameraFromJson(const JsonReader& j) {
  DatasetCamera cam;
  cam.name = j.String("name");
  const std::string model = j.String("model", "pinhole");
  if (model != "pinhole") j.Fail("model", "\"pinhole\", got \"" + model + "\"");
  BrownConrady d;
  if (j.Has("distortion")) {
    const std::vector<double> k = j.Doubles("distortion", 5);
    d = BrownConrady{k[0], k[1], k[2], k[3], k[4]};
  }
  const int64_t width = j.Int("width"), height = j.Int("height");
  if (width <= 0 || height <= 0 || width > 100000 || height > 100000) j.Fail("width", "an image size in (0, 100000] px");
  cam.intrinsics = PinholeCamera(j.PositiveDouble("fx"), j.PositiveDouble("fy"), j.Double("cx"), j.Double("cy"),
                                 static_cast<int>(width), static_cast<int>(height), d, j.file() + ": " + j.path());
  cam.rectified = j.Bool("rectified", false);
  const std::string mount = j.String("mount", "body");
  if (mount == "mast") {
    cam.on_mast = true;
    cam.head_from_camera = j.Pose("head_from_camera");
  } else if (mount == "body") {
    cam.rover_from_camera = j.Pose("rover_from_camera");
  } else {
    j.Fail("mount", "\"body\" or \"mast\", got \"" + mount + "\"");
  }
  return cam;
}

// A relative path that cannot leave the dataset folder.
bool IsInsideFolder(const std::string& relative) {
  const std::filesystem::path p(relative);
  if (p.is_absolute()) return false;
  for (const std::filesystem::path& part : p) {
    if (part == "..") return false;
  }
  return true;
}

// The file a manifest field names, which must stay inside the dataset
// folder like the image paths (no absolute path, no ".."): a dataset folder
// is then self-contained, can be moved or copied whole, and reading it never
// touches files elsewhere.
std::filesystem::path FileInDataset(const std::filesystem::path& dir, const JsonReader& j, const std::string& key,
                                    const std::string& fallback) {
  const std::string relative = j.String(key, fallback);
  if (relative.empty() || !IsInsideFolder(relative)) {
    j.Fail(key, "a relative path inside the dataset folder (no leading / and no ..), got '" + relative + "'");
  }
  return dir / relative;
}

void CheckTimesIncrease(double t, double previous, size_t row, const CsvTable& table, const char* field) {
  if (row > 0 && !(t > previous)) {
    throw Error(table.source(), table.LineNumber(row), field,
                fmt::format("times strictly increasing, got {:.9f} after {:.9f}", t, previous));
  }
}

std::vector<Frame> ReadFrames(const std::filesystem::path& path, bool stereo, bool mast) {
  const CsvTable table = ReadCsv(path, {"index", "t", "left", "right"});
  if (mast) table.RequireColumns({"mast_azimuth_rad", "mast_elevation_rad"});
  std::vector<Frame> frames;
  frames.reserve(table.num_rows());
  for (size_t r = 0; r < table.num_rows(); ++r) {
    Frame f;
    f.index = table.Int(r, "index");
    f.t = table.Double(r, "t");
    f.left = table.String(r, "left");
    f.right = table.String(r, "right");
    if (mast) {
      f.mast_azimuth_rad = table.Double(r, "mast_azimuth_rad");
      f.mast_elevation_rad = table.Double(r, "mast_elevation_rad");
    }
    const int line = table.LineNumber(r);
    if (r > 0 && f.index <= frames.back().index) throw Error(table.source(), line, "index", "indices increasing");
    CheckTimesIncrease(f.t, r > 0 ? frames.back().t : 0.0, r, table, "t");
    if (f.left.empty()) throw Error(table.source(), line, "left", "an image path");
    if (stereo && f.right.empty()) throw Error(table.source(), line, "right", "an image path (stereo dataset)");
    for (const std::string* p : {&f.left, &f.right}) {
      if (p->empty()) continue;
      if (!IsInsideFolder(*p)) {
        throw Error(table.source(), line, "left/right", "an image path inside the dataset folder, got '" + *p + "'");
      }
    }
    frames.push_back(std::move(f));
  }
  return frames;
}

std::vector<ImuSample> ReadImu(const std::filesystem::path& path) {
  const CsvTable table = ReadCsv(path, {"t", "ax", "ay", "az", "gx", "gy", "gz"});
  std::vector<ImuSample> samples;
  samples.reserve(table.num_rows());
  const size_t c[7] = {table.Column("t"), table.Column("ax"), table.Column("ay"), table.Column("az"),
                       table.Column("gx"), table.Column("gy"), table.Column("gz")};
  for (size_t r = 0; r < table.num_rows(); ++r) {
    ImuSample s;
    s.t = table.Double(r, c[0]);
    CheckTimesIncrease(s.t, r > 0 ? samples.back().t : 0.0, r, table, "t");
    s.accel = Eigen::Vector3d(table.Double(r, c[1]), table.Double(r, c[2]), table.Double(r, c[3]));
    s.gyro = Eigen::Vector3d(table.Double(r, c[4]), table.Double(r, c[5]), table.Double(r, c[6]));
    samples.push_back(s);
  }
  return samples;
}

std::vector<WheelSample> ReadWheels(const std::filesystem::path& path) {
  const CsvTable table = ReadCsv(path, {"t", "left_rad", "right_rad"});
  std::vector<WheelSample> samples;
  samples.reserve(table.num_rows());
  for (size_t r = 0; r < table.num_rows(); ++r) {
    WheelSample s{table.Double(r, "t"), table.Double(r, "left_rad"), table.Double(r, "right_rad")};
    CheckTimesIncrease(s.t, r > 0 ? samples.back().t : 0.0, r, table, "t");
    samples.push_back(s);
  }
  return samples;
}

std::vector<GprTraceStamp> ReadGprTraces(const std::filesystem::path& path) {
  const CsvTable table = ReadCsv(path, {"trace", "t"});
  std::vector<GprTraceStamp> traces;
  traces.reserve(table.num_rows());
  for (size_t r = 0; r < table.num_rows(); ++r) {
    GprTraceStamp s{table.Int(r, "trace"), table.Double(r, "t")};
    if (r > 0 && s.trace <= traces.back().trace) {
      throw Error(table.source(), table.LineNumber(r), "trace", "trace numbers increasing");
    }
    CheckTimesIncrease(s.t, r > 0 ? traces.back().t : 0.0, r, table, "t");
    traces.push_back(s);
  }
  return traces;
}

// dataset.json "target", checked against the cameras and frames read.
TargetDesignation TargetFromJson(const JsonReader& j, const Dataset& ds) {
  TargetDesignation t;
  t.camera = j.String("camera");
  const DatasetCamera* camera = nullptr;
  for (const DatasetCamera& c : ds.cameras) {
    if (c.name == t.camera) camera = &c;
  }
  if (!camera) j.Fail("camera", "the name of a camera in 'cameras', got '" + t.camera + "'");
  t.frame = j.Int("frame");
  bool frame_exists = false;
  for (const Frame& f : ds.frames) frame_exists = frame_exists || f.index == t.frame;
  if (!frame_exists) j.Fail("frame", fmt::format("the index of a frame in frames.csv, got {}", t.frame));
  const nlohmann::json& px = j["pixel"].json();
  if (!px.is_array() || px.size() != 2 || !px[0].is_number() || !px[1].is_number() ||
      !std::isfinite(px[0].get<double>()) || !std::isfinite(px[1].get<double>())) {
    j.Fail("pixel", "two finite numbers [u, v] [px], got " + px.dump());
  }
  t.pixel = Eigen::Vector2d(px[0].get<double>(), px[1].get<double>());
  const double w = camera->intrinsics.width(), h = camera->intrinsics.height();
  if (!(t.pixel.x() >= -0.5 && t.pixel.x() <= w - 0.5 && t.pixel.y() >= -0.5 && t.pixel.y() <= h - 0.5)) {
    j.Fail("pixel", fmt::format("a pixel [u, v] inside the {}x{} image of {}, [-0.5, {}] x [-0.5, {}], got [{}, {}]",
                                camera->intrinsics.width(), camera->intrinsics.height(), t.camera, w - 0.5, h - 0.5,
                                t.pixel.x(), t.pixel.y()));
  }
  return t;
}

std::string FormatFrames(const std::vector<Frame>& frames, bool mast) {
  std::string out = mast ? "index,t,left,right,mast_azimuth_rad,mast_elevation_rad\n" : "index,t,left,right\n";
  for (const Frame& f : frames) {
    out += fmt::format("{},{:.9f},{},{}", f.index, f.t, f.left, f.right);
    out += mast ? fmt::format(",{:.17g},{:.17g}\n", f.mast_azimuth_rad, f.mast_elevation_rad) : "\n";
  }
  return out;
}

std::string FormatImu(const std::vector<ImuSample>& samples) {
  std::string out = "t,ax,ay,az,gx,gy,gz\n";
  for (const ImuSample& s : samples) {
    out += fmt::format("{:.9f},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g}\n", s.t, s.accel.x(), s.accel.y(),
                       s.accel.z(), s.gyro.x(), s.gyro.y(), s.gyro.z());
  }
  return out;
}

std::string FormatWheels(const std::vector<WheelSample>& samples) {
  std::string out = "t,left_rad,right_rad\n";
  for (const WheelSample& s : samples) out += fmt::format("{:.9f},{:.12g},{:.12g}\n", s.t, s.left_rad, s.right_rad);
  return out;
}

std::string FormatGprTraces(const std::vector<GprTraceStamp>& traces) {
  std::string out = "trace,t\n";
  for (const GprTraceStamp& s : traces) out += fmt::format("{},{:.9f}\n", s.trace, s.t);
  return out;
}

}  // namespace

nlohmann::json CameraToJson(const DatasetCamera& camera) {
  const PinholeCamera& k = camera.intrinsics;
  const BrownConrady& d = k.distortion();
  nlohmann::json j = {{"name", camera.name},
          {"model", "pinhole"},
          {"width", k.width()},
          {"height", k.height()},
          {"fx", k.fx()},
          {"fy", k.fy()},
          {"cx", k.cx()},
          {"cy", k.cy()},
          {"distortion", {d.k1, d.k2, d.p1, d.p2, d.k3}},
          {"rectified", camera.rectified}};
  if (camera.on_mast) {
    j["mount"] = "mast";
    j["head_from_camera"] = PoseToJson(camera.head_from_camera);
  } else {
    j["rover_from_camera"] = PoseToJson(camera.rover_from_camera);
  }
  return j;
}

Rigid3d MastConfig::RoverFromHead(double azimuth_rad, double elevation_rad) const {
  const Eigen::Quaterniond az(Eigen::AngleAxisd(azimuth_rad, Eigen::Vector3d::UnitZ()));
  const Eigen::Quaterniond el(Eigen::AngleAxisd(-elevation_rad, Eigen::Vector3d::UnitY()));
  return rover_from_mast * Rigid3d(az * el, Eigen::Vector3d::Zero());
}

std::pair<double, double> MastConfig::AnglesToward(const Eigen::Vector3d& p_in_rover) const {
  const Eigen::Vector3d p = rover_from_mast.Inverse() * p_in_rover;
  return {std::atan2(p.y(), p.x()), std::atan2(p.z(), std::hypot(p.x(), p.y()))};
}

Rigid3d Dataset::RoverFromCamera(const DatasetCamera& camera, const Frame& frame) const {
  if (!camera.on_mast) return camera.rover_from_camera;
  if (!mast) throw Error((root / "dataset.json").string(), "mast", "a mast for the mast camera " + camera.name);
  return mast->RoverFromHead(frame.mast_azimuth_rad, frame.mast_elevation_rad) * camera.head_from_camera;
}

const DatasetCamera& Dataset::Camera(const std::string& camera_name) const {
  for (const DatasetCamera& c : cameras) {
    if (c.name == camera_name) return c;
  }
  throw Error((root / "dataset.json").string(), "cameras", "a camera named '" + camera_name + "'");
}

const DatasetCamera& Dataset::LeftCamera() const {
  if (stereo) return Camera(stereo->left);
  if (cameras.empty()) throw Error((root / "dataset.json").string(), "cameras", "at least one camera");
  return cameras.front();
}

Rigid3d Dataset::RightFromLeft() const {
  if (!stereo) throw Error((root / "dataset.json").string(), "stereo", "a stereo pairing");
  return Camera(stereo->right).rover_from_camera.Inverse() * Camera(stereo->left).rover_from_camera;
}

Dataset ReadNativeDataset(const std::filesystem::path& dir) {
  const std::filesystem::path manifest = dir / "dataset.json";
  const JsonDocument doc(manifest);
  const JsonReader root = doc.Root();
  const std::string format = root.String("format");
  if (format != kFormatName) root.Fail("format", std::string("\"") + kFormatName + "\", got \"" + format + "\"");
  const int64_t version = root.Int("version");
  if (version != kFormatVersion) root.Fail("version", fmt::format("{}, got {}", kFormatVersion, version));

  Dataset ds;
  ds.root = dir;
  ds.source = kFormatName;
  ds.name = root.String("name", dir.filename().string());
  const JsonReader cams = root["cameras"];
  std::set<std::string> names;
  for (size_t i = 0; i < cams.ArraySize(); ++i) {
    ds.cameras.push_back(CameraFromJson(cams[i]));
    if (!names.insert(ds.cameras.back().name).second) cams[i].Fail("name", "camera names to be unique");
  }
  if (ds.cameras.empty()) root.Fail("cameras", "at least one camera");
  bool any_on_mast = false;
  for (const DatasetCamera& c : ds.cameras) any_on_mast = any_on_mast || c.on_mast;
  if (const auto m = root.Optional("mast")) ds.mast = MastConfig{m->Pose("rover_from_mast")};
  if (any_on_mast && !ds.mast) root.Fail("mast", "a mast (rover_from_mast) for the cameras with \"mount\": \"mast\"");
  if (ds.mast) {
    for (DatasetCamera& c : ds.cameras) {
      if (c.on_mast) c.rover_from_camera = ds.mast->RoverFromHead(0.0, 0.0) * c.head_from_camera;
    }
  }
  if (const auto s = root.Optional("stereo")) {
    ds.stereo = StereoPairing{s->String("left"), s->String("right")};
    for (const std::string& n : {ds.stereo->left, ds.stereo->right}) {
      if (!names.count(n)) s->Fail("left/right", "names of cameras in 'cameras', got '" + n + "'");
    }
    if (ds.stereo->left == ds.stereo->right) s->Fail("right", "a camera other than the left one");
    if (ds.RightFromLeft().translation.norm() < 1e-6) s->Fail("right", "a non-zero baseline between the cameras");
  }
  ds.frames = ReadFrames(FileInDataset(dir, root, "frames", "frames.csv"), ds.stereo.has_value(), any_on_mast);

  if (const auto imu = root.Optional("imu")) {
    ImuConfig c;
    c.rate_hz = imu->PositiveDouble("rate_hz");
    c.rover_from_imu = imu->Pose("rover_from_imu");
    c.accel_noise_density = imu->Double("accel_noise_density", 0.0);
    c.gyro_noise_density = imu->Double("gyro_noise_density", 0.0);
    c.accel_bias_walk = imu->Double("accel_bias_walk", 0.0);
    c.gyro_bias_walk = imu->Double("gyro_bias_walk", 0.0);
    ds.imu = c;
    ds.imu_samples = ReadImu(FileInDataset(dir, *imu, "file", "imu.csv"));
  }
  if (const auto w = root.Optional("wheels")) {
    WheelConfig c;
    c.rate_hz = w->PositiveDouble("rate_hz");
    c.wheel_radius_m = w->PositiveDouble("wheel_radius_m");
    c.track_width_m = w->PositiveDouble("track_width_m");
    ds.wheels = c;
    ds.wheel_samples = ReadWheels(FileInDataset(dir, *w, "file", "wheels.csv"));
  }
  if (const auto g = root.Optional("gpr")) {
    GprConfig c;
    c.line = g->String("line");
    c.antenna_frequency_mhz = g->PositiveDouble("antenna_frequency_mhz");
    c.sample_interval_ns = g->PositiveDouble("sample_interval_ns");
    const int64_t samples = g->Int("samples_per_trace");
    if (samples <= 0 || samples > 1000000) g->Fail("samples_per_trace", "a count in (0, 1000000]");
    c.samples_per_trace = static_cast<int>(samples);
    c.rover_from_antenna = g->Pose("rover_from_antenna");
    ds.gpr = c;
    ds.gpr_traces = ReadGprTraces(FileInDataset(dir, *g, "traces", "gpr/traces.csv"));
  }
  if (root.Has("groundtruth")) ds.groundtruth = ReadTumTrajectory(FileInDataset(dir, root, "groundtruth", ""));
  if (const auto orbital = root.Optional("orbital")) {
    for (size_t i = 0; i < orbital->ArraySize(); ++i) {
      const nlohmann::json& v = (*orbital)[i].json();
      if (!v.is_string() || !IsInsideFolder(v.get<std::string>()) || v.get<std::string>().empty()) {
        (*orbital)[i].Fail("a raster path inside the dataset folder (relative, no ..)");
      }
      ds.orbital.push_back(v.get<std::string>());
    }
  }
  if (const auto t = root.Optional("target")) ds.target = TargetFromJson(*t, ds);
  if (root.Has("metadata")) ds.metadata = root["metadata"].json();
  return ds;
}

Dataset ReadDataset(const std::filesystem::path& dir) {
  if (!std::filesystem::is_directory(dir)) throw Error(dir.string(), "", "a dataset folder");
  if (std::filesystem::exists(dir / "dataset.json")) return ReadNativeDataset(dir);
  if (LooksLikeKittiSequence(dir)) return ReadKittiDataset(dir);
  throw Error(dir.string(), "", "a dataset folder: dataset.json, or a KITTI sequence (calib.txt + image_0/)");
}

void WriteDataset(const Dataset& ds, const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  nlohmann::json j;
  j["format"] = kFormatName;
  j["version"] = kFormatVersion;
  j["name"] = ds.name;
  j["cameras"] = nlohmann::json::array();
  for (const DatasetCamera& c : ds.cameras) j["cameras"].push_back(CameraToJson(c));
  if (ds.stereo) j["stereo"] = {{"left", ds.stereo->left}, {"right", ds.stereo->right}};
  bool any_on_mast = false;
  for (const DatasetCamera& c : ds.cameras) any_on_mast = any_on_mast || c.on_mast;
  if (any_on_mast && !ds.mast) throw Error((dir / "dataset.json").string(), "mast", "a mast for the mast cameras");
  if (ds.mast) j["mast"] = {{"rover_from_mast", PoseToJson(ds.mast->rover_from_mast)}};
  j["frames"] = "frames.csv";
  WriteFileAtomic(dir / "frames.csv", FormatFrames(ds.frames, any_on_mast));
  if (ds.imu) {
    j["imu"] = {{"rate_hz", ds.imu->rate_hz},
                {"rover_from_imu", PoseToJson(ds.imu->rover_from_imu)},
                {"accel_noise_density", ds.imu->accel_noise_density},
                {"gyro_noise_density", ds.imu->gyro_noise_density},
                {"accel_bias_walk", ds.imu->accel_bias_walk},
                {"gyro_bias_walk", ds.imu->gyro_bias_walk},
                {"file", "imu.csv"}};
    WriteFileAtomic(dir / "imu.csv", FormatImu(ds.imu_samples));
  }
  if (ds.wheels) {
    j["wheels"] = {{"rate_hz", ds.wheels->rate_hz},
                   {"wheel_radius_m", ds.wheels->wheel_radius_m},
                   {"track_width_m", ds.wheels->track_width_m},
                   {"file", "wheels.csv"}};
    WriteFileAtomic(dir / "wheels.csv", FormatWheels(ds.wheel_samples));
  }
  if (ds.gpr) {
    j["gpr"] = {{"line", ds.gpr->line},
                {"antenna_frequency_mhz", ds.gpr->antenna_frequency_mhz},
                {"sample_interval_ns", ds.gpr->sample_interval_ns},
                {"samples_per_trace", ds.gpr->samples_per_trace},
                {"rover_from_antenna", PoseToJson(ds.gpr->rover_from_antenna)},
                {"traces", "gpr/traces.csv"}};
    std::filesystem::create_directories(dir / "gpr");
    WriteFileAtomic(dir / "gpr" / "traces.csv", FormatGprTraces(ds.gpr_traces));
  }
  if (ds.groundtruth) {
    j["groundtruth"] = "groundtruth.tum";
    WriteTumTrajectory(dir / "groundtruth.tum", *ds.groundtruth);
  }
  if (!ds.orbital.empty()) j["orbital"] = ds.orbital;
  if (ds.target) {
    j["target"] = {{"camera", ds.target->camera},
                   {"frame", ds.target->frame},
                   {"pixel", {ds.target->pixel.x(), ds.target->pixel.y()}}};
  }
  if (!ds.metadata.empty()) j["metadata"] = ds.metadata;
  // The manifest last: a dataset folder without it is visibly incomplete.
  WriteJsonFile(dir / "dataset.json", j);
}

}  // namespace traverse
