// traverse odometry DATASET --method stereo|deadreckoning --out WS: the
// rover's trajectory from its images (stereo VO) or wheels + gyro
// (docs/odometry.md). A Devon Island match folder runs stereo VO from its
// precomputed matches.
#include <cmath>
#include <iostream>

#include "traverse/app/command.h"
#include "traverse/io/dataset.h"
#include "traverse/io/devon.h"
#include "traverse/io/json_file.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/odometry/vo_runner.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"
#include "traverse/util/options.h"
#include "traverse/util/progress.h"

namespace traverse::app {

int RunOdometry(int argc, char** argv) {
  CLI::App cli{"Estimate the rover's trajectory: stereo visual odometry (features, stereo matching, RANSAC and\n"
               "maximum-likelihood motion) or wheel + gyro dead reckoning. Writes trajectory.tum and odometry.json.",
               "traverse odometry"};
  std::string dataset_dir, out_dir, log_level = "info";
  bool kitti = false, quiet = false;
  OdometryRunOptions options;
  cli.add_option("dataset", dataset_dir, "dataset folder (native, KITTI, or Devon Island matches)")->required();
  cli.add_option("--out", out_dir, "workspace folder for the products")->required();
  cli.add_flag("--kitti-poses", kitti, "also write trajectory.kitti (left camera poses, KITTI format)");
  cli.add_flag("--quiet", quiet, "no progress output");
  OptionsBinder binder(&cli, "Odometry");
  options.Bind(binder);
  AddCommonOptions(cli, &log_level);

  return RunCommand(cli, argc, argv, [&] {
    InitLogging(log_level);
    options.Check();
    OdometryRun run;
    std::optional<Dataset> dataset;
    if (LooksLikeDevonSequence(dataset_dir)) {
      if (options.method != "stereo") throw Error(dataset_dir, "--method", "stereo (the match files have no wheels)");
      const DevonSequence seq = ReadDevonSequence(dataset_dir);
      OpenWorkspace(out_dir, argc, argv);
      spdlog::info("Devon Island matches: {} frames, {} steps", seq.frames.size(), seq.steps.size());
      run = RunDevonOdometry(seq, options.stereo.step);
    } else {
      dataset = ReadDataset(dataset_dir);
      OpenWorkspace(out_dir, argc, argv);
      const int total = options.max_frames > 0 ? std::min<int>(options.max_frames, static_cast<int>(dataset->frames.size()))
                                               : static_cast<int>(dataset->frames.size());
      Progress progress("odometry", total, quiet ? Progress::Mode::kSilent : Progress::Mode::kAuto);
      run = RunOdometry(*dataset, options, [&](int, int) { progress.Advance(); });
      progress.Finish();
    }
    run.report["settings"]["options"] = binder.Settings();
    const std::filesystem::path ws(out_dir);
    WriteTumTrajectory(ws / "trajectory.tum", run.trajectory);
    if (kitti) {
      std::vector<Rigid3d> cams;
      if (dataset) {
        const DatasetCamera& cam = dataset->LeftCamera();
        const Rigid3d cam0_from_rover = dataset->RoverFromCamera(cam, dataset->frames[0]).Inverse();
        for (size_t k = 0; k < run.trajectory.size(); ++k) {
          const Rigid3d rover_from_cam = dataset->RoverFromCamera(cam, dataset->frames[k]);
          cams.push_back(cam0_from_rover * run.trajectory[k].pose * rover_from_cam);
        }
      } else {
        // Devon: the rover frame is the left camera levelled by the pitch in the report.
        const double pitch = run.report["settings"]["camera_pitch_deg"].get<double>() * M_PI / 180.0;
        const Rigid3d rover_from_cam(
            Eigen::Matrix3d(Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()).toRotationMatrix() *
                            RoverFromForwardCameraRotation()),
            Eigen::Vector3d::Zero());
        for (const StampedPose& p : run.trajectory) cams.push_back(rover_from_cam.Inverse() * p.pose * rover_from_cam);
      }
      WriteKittiPoses(ws / "trajectory.kitti", cams);
    }
    WriteJsonFile(ws / "odometry.json", run.report);
    std::cout << run.report["summary"].dump(2) << "\n";
    return 0;
  });
}

}  // namespace traverse::app
