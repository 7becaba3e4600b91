// traverse eval --gt FILE --est FILE [--align start|se3|sim3|none] [--segments ...] [--json]
#include <cstdio>
#include <iostream>

#include "traverse/app/command.h"
#include "traverse/io/json_file.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/odometry/metrics.h"
#include "traverse/util/log.h"

namespace traverse::app {

int RunEval(int argc, char** argv) {
  CLI::App cli{"Evaluate an estimated trajectory against ground truth: ATE, RPE, final error as % of\n"
               "distance travelled, KITTI segment errors. Files are TUM (t tx ty tz qx qy qz qw) or\n"
               "KITTI (12 numbers per line; times from --gt-times/--est-times or the frame index).",
               "traverse eval"};
  std::string gt_path, est_path, gt_times, est_times, json_out, log_level = "warn";
  bool json = false;
  EvalOptions options;
  cli.add_option("--gt", gt_path, "ground-truth trajectory")->required()->check(CLI::ExistingFile);
  cli.add_option("--est", est_path, "estimated trajectory")->required()->check(CLI::ExistingFile);
  cli.add_option("--gt-times", gt_times, "times.txt for a KITTI ground truth")->check(CLI::ExistingFile);
  cli.add_option("--est-times", est_times, "times.txt for a KITTI estimate")->check(CLI::ExistingFile);
  OptionsBinder binder(&cli, "Evaluation");
  options.Bind(binder);
  cli.add_flag("--json", json, "print one JSON object instead of the table");
  cli.add_option("--out", json_out, "also write the JSON result to this file (atomically)");
  bool quiet = false;
  AddCommonOptions(cli, &log_level, &quiet);

  return RunCommand(cli, argc, argv, [&] {
    InitLogging(quiet ? "off" : log_level);
    options.Check();
    if (!json_out.empty()) RefuseOutputThatIsAnInput(json_out, "--out", {gt_path, est_path, gt_times, est_times});
    const Trajectory gt = ReadTrajectory(gt_path, TrajectoryFormat::kAuto, gt_times);
    const Trajectory est = ReadTrajectory(est_path, TrajectoryFormat::kAuto, est_times);
    const EvalResult result = Evaluate(gt, est, options, gt_path, est_path);
    nlohmann::json out = result.ToJson();
    out["gt"] = gt_path;
    out["est"] = est_path;
    out["settings"] = binder.Settings();
    if (!json_out.empty()) WriteJsonFile(json_out, out);
    if (json) {
      std::cout << out.dump(2) << "\n";
    } else {
      std::cout << FormatTable(result);
    }
    return 0;
  });
}

}  // namespace traverse::app
