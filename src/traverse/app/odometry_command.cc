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
  OptionsBinder binder(&cli, "Odometry");
  options.Bind(binder);
  AddCommonOptions(cli, &log_level, &quiet);

  return RunCommand(cli, argc, argv, [&] {
    InitLogging(quiet ? "off" : log_level);
    options.Check();
    OdometryReport report;
    const ProductFolder::Kind kind{"odometry.json", {"odometry.json", "trajectory.tum", "trajectory.kitti"}, {}};
    std::optional<ProductFolder> ws;
    if (LooksLikeDevonSequence(dataset_dir)) {
      if (options.method != OdometryMethod::kStereo) {
        throw Error(dataset_dir, "--method", "stereo (the match files have no wheels)");
      }
      const DevonSequence seq = ReadDevonSequence(dataset_dir);
      ws.emplace(out_dir, kind, std::vector<std::filesystem::path>{dataset_dir}, argc, argv);
      spdlog::info("Devon Island matches: {} frames, {} steps", seq.frames.size(), seq.steps.size());
      report = RunDevonOdometry(seq, options.stereo.step);
    } else {
      const Dataset dataset = ReadDataset(dataset_dir);
      CheckOdometryInput(dataset, options);  // before anything is written
      std::vector<std::filesystem::path> inputs = {dataset_dir};
      if (!options.ground_target.empty()) inputs.push_back(options.ground_target);
      ws.emplace(out_dir, kind, inputs, argc, argv);
      Progress progress("odometry", FramesToProcess(dataset, options),
                        quiet ? Progress::Mode::kSilent : Progress::Mode::kAuto);
      report = RunOdometry(dataset, options, [&](int, int) { progress.Advance(); });
      progress.Finish();
    }
    report.settings.options = binder.Settings();
    const std::filesystem::path& dir = ws->dir();
    WriteTumTrajectory(dir / "trajectory.tum", report.trajectory);
    if (kitti) WriteKittiPoses(dir / "trajectory.kitti", CameraPoses(report));
    const nlohmann::json json = report.ToJson();
    WriteJsonFile(dir / "odometry.json", json);
    ws->Publish();
    std::cout << json["summary"].dump(2) << "\n";
    return 0;
  });
}

}  // namespace traverse::app
