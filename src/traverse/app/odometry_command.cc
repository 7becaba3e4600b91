// traverse odometry DATASET --method stereo|mono|deadreckoning --out WS: the
// rover's trajectory from its images (stereo or monocular VO) or wheels +
// gyro (docs/odometry.md). A Devon Island match folder runs stereo VO from
// its precomputed matches. This file reads the command line, runs the stage
// and writes its products; the algorithms live in odometry/.
#include <iostream>
#include <optional>

#include "traverse/app/command.h"
#include "traverse/io/dataset.h"
#include "traverse/io/devon.h"
#include "traverse/odometry/devon_odometry.h"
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
               "maximum-likelihood motion), monocular direct visual odometry over flat ground (--method mono) or\n"
               "wheel + gyro dead reckoning. Writes trajectory.tum and odometry.json.",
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
    OdometryReport report;
    if (LooksLikeDevonSequence(dataset_dir)) {
      if (options.method != OdometryMethod::kStereo) {
        throw Error(dataset_dir, "--method", "stereo (the match files have no wheels)");
      }
      const DevonSequence seq = ReadDevonSequence(dataset_dir);
      OpenWorkspace(out_dir, argc, argv);
      spdlog::info("Devon Island matches: {} frames, {} steps", seq.frames.size(), seq.steps.size());
      report = RunDevonOdometry(seq, options.stereo.step);
    } else {
      const Dataset dataset = ReadDataset(dataset_dir);
      OpenWorkspace(out_dir, argc, argv);
      Progress progress("odometry", FramesToProcess(dataset, options),
                        quiet ? Progress::Mode::kSilent : Progress::Mode::kAuto);
      report = RunOdometry(dataset, options, [&](int, int) { progress.Advance(); });
      progress.Finish();
    }
    report.settings.options = binder.Settings();
    const std::filesystem::path ws(out_dir);
    WriteTumTrajectory(ws / "trajectory.tum", report.trajectory);
    if (kitti) WriteKittiPoses(ws / "trajectory.kitti", CameraPoses(report));
    const nlohmann::json json = report.ToJson();
    WriteJsonFile(ws / "odometry.json", json);
    std::cout << json["summary"].dump(2) << "\n";
    return 0;
  });
}

}  // namespace traverse::app
