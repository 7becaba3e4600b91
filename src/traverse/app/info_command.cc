// traverse info PATH [--json]: what a file or folder holds, as Traverse reads
// it — a dataset folder (native or KITTI), a PDS3 camera product (label and
// image), or a trajectory. Reading is the full, validating read, so a
// malformed input fails here exactly as it would in a processing stage.
#include <fmt/format.h>

#include <algorithm>
#include <iostream>
#include <opencv2/core.hpp>

#include "traverse/app/command.h"
#include "traverse/camera/cahvor.h"
#include "traverse/io/dataset.h"
#include "traverse/io/json_file.h"
#include "traverse/io/msl.h"
#include "traverse/io/pds3.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"

namespace traverse::app {
namespace {

nlohmann::json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::json TrajectorySummary(const Trajectory& t) {
  nlohmann::json j = {{"poses", t.size()}, {"path_length_m", t.PathLength()}};
  if (!t.empty()) {
    j["t_start_s"] = t.front().t;
    j["t_end_s"] = t.back().t;
    j["final_position_m"] = Vec(t.back().pose.translation - t.front().pose.translation);
  }
  return j;
}

nlohmann::json DatasetInfo(const Dataset& ds) {
  nlohmann::json j = {{"kind", "dataset"}, {"source", ds.source}, {"name", ds.name}, {"frames", ds.frames.size()}};
  for (const DatasetCamera& c : ds.cameras) {
    const PinholeCamera& k = c.intrinsics;
    j["cameras"].push_back({{"name", c.name},
                            {"size", {k.width(), k.height()}},
                            {"fx", k.fx()}, {"fy", k.fy()}, {"cx", k.cx()}, {"cy", k.cy()},
                            {"distorted", k.HasDistortion()},
                            {"rover_from_camera", PoseToJson(c.rover_from_camera)}});
  }
  if (ds.stereo) j["stereo_baseline_m"] = ds.RightFromLeft().translation.norm();
  if (!ds.frames.empty()) j["time_span_s"] = {ds.frames.front().t, ds.frames.back().t};
  if (ds.imu) j["imu"] = {{"rate_hz", ds.imu->rate_hz}, {"samples", ds.imu_samples.size()}};
  if (ds.wheels) j["wheels"] = {{"rate_hz", ds.wheels->rate_hz}, {"samples", ds.wheel_samples.size()}};
  if (ds.gpr) j["gpr"] = {{"line", ds.gpr->line}, {"traces", ds.gpr_traces.size()},
                          {"antenna_frequency_mhz", ds.gpr->antenna_frequency_mhz}};
  if (ds.groundtruth) j["groundtruth"] = TrajectorySummary(*ds.groundtruth);
  if (!ds.orbital.empty()) j["orbital"] = ds.orbital;
  return j;
}

nlohmann::json Pds3Info(const std::filesystem::path& path) {
  const Pds3Label label = Pds3Label::Read(path);
  nlohmann::json j = {{"kind", "pds3"}, {"label_bytes", label.label_bytes()}};
  if (label.FindBlock("IMAGE") != nullptr) {
    const Pds3Image image = ReadPds3Image(label);
    double min = 0, max = 0;
    cv::minMaxLoc(image.pixels, &min, &max);
    j["image"] = {{"width", image.pixels.cols}, {"height", image.pixels.rows},
                  {"sample_type", image.sample_type}, {"sample_bits", image.sample_bits},
                  {"min", min}, {"max", max}, {"mean", cv::mean(image.pixels)[0]}};
  }
  const bool has_camera = label.FindBlock("GEOMETRIC_CAMERA_MODEL_PARMS") != nullptr ||
                          label.FindBlock("GEOMETRIC_CAMERA_MODEL") != nullptr;
  if (has_camera) {
    const MslCameraLabel m = MslCameraLabelFromPds3(label);
    const CahvorCamera camera(m.camera, m.image_width, m.image_height, path.string());
    const CahvLinearization lin = camera.Linearize();
    const CahvorParams& p = m.camera;
    const char* type = p.type == CahvorType::kCahv ? "CAHV" : p.type == CahvorType::kCahvor ? "CAHVOR" : "CAHVORE";
    j["instrument_id"] = m.instrument_id;
    j["start_time"] = m.start_time;
    j["camera_model"] = {{"type", type}, {"frame", m.camera_model_frame},
                         {"C", Vec(p.c)}, {"A", Vec(p.a)}, {"H", Vec(p.h)}, {"V", Vec(p.v)},
                         {"O", Vec(p.o)}, {"R", Vec(p.r)}, {"E", Vec(p.e)}, {"linearity", p.linearity}};
    j["linearized_pinhole"] = {{"hs", lin.hs}, {"hc", lin.hc}, {"vs", lin.vs}, {"vc", lin.vc},
                               {"non_orthogonality_rad", lin.non_orthogonality}};
    j["site_from_rover"] = PoseToJson(m.site_from_rover);
    if (m.mast_azimuth) j["mast_azimuth_rad"] = *m.mast_azimuth;
    if (m.mast_elevation) j["mast_elevation_rad"] = *m.mast_elevation;
  }
  return j;
}

// "a.b.c: value" lines; arrays of numbers stay on one line.
void PrintFlat(const nlohmann::json& j, const std::string& prefix, std::ostream& out) {
  const bool numeric_array = j.is_array() && std::all_of(j.begin(), j.end(), [](const auto& e) { return e.is_number(); });
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) PrintFlat(it.value(), prefix.empty() ? it.key() : prefix + "." + it.key(), out);
  } else if (j.is_array() && !numeric_array) {
    for (size_t i = 0; i < j.size(); ++i) PrintFlat(j[i], prefix + "[" + std::to_string(i) + "]", out);
  } else {
    out << prefix << ": " << (j.is_string() ? j.get<std::string>() : j.dump()) << "\n";
  }
}

bool LooksLikePds3(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return ext == ".LBL" || ext == ".IMG";
}

}  // namespace

int RunInfo(int argc, char** argv) {
  CLI::App cli{"Describe a dataset folder (native or KITTI), a PDS3 camera product (.LBL/.IMG) or a\n"
               "trajectory (TUM/KITTI), validating it fully.",
               "traverse info"};
  std::string path, log_level = "warn";
  bool json = false;
  cli.add_option("path", path, "dataset folder, PDS3 label/image or trajectory file")->required()->check(CLI::ExistingPath);
  cli.add_flag("--json", json, "print JSON");
  bool quiet = false;
  AddCommonOptions(cli, &log_level, &quiet);
  return RunCommand(cli, argc, argv, [&] {
    InitLogging(quiet ? "off" : log_level);
    nlohmann::json j;
    if (std::filesystem::is_directory(path)) {
      j = DatasetInfo(ReadDataset(path));
    } else if (LooksLikePds3(path)) {
      j = Pds3Info(path);
    } else {
      j = TrajectorySummary(ReadTrajectory(path));
      j["kind"] = "trajectory";
    }
    j["path"] = path;
    if (json) {
      std::cout << j.dump(2) << "\n";
    } else {
      PrintFlat(j, "", std::cout);
    }
    return 0;
  });
}

}  // namespace traverse::app
