// traverse demo [--out WS]: the built-in demonstration (docs/demo.md).
//
// Simulates a short Mars-analogue transect with full ground truth (by
// default the first 40 stereo pairs, about 7 m, of `lake-orbiter-transect`
// at 640x480), runs stereo visual odometry and wheel + gyro dead reckoning
// on it, evaluates both against the ground truth and prints the table; then,
// when the real-data folder is present, estimates the real Devon Island
// traverse from its match files.
#include <cstdlib>
#include <iostream>

#include <fmt/format.h>

#include "traverse/app/command.h"
#include "traverse/io/dataset.h"
#include "traverse/io/devon.h"
#include "traverse/io/json_file.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/odometry/devon_odometry.h"
#include "traverse/odometry/metrics.h"
#include "traverse/odometry/vo_runner.h"
#include "traverse/sim/simulate.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"
#include "traverse/util/options.h"

namespace traverse::app {
namespace {

std::filesystem::path DefaultDataDir() {
  if (const char* env = std::getenv("TRAVERSE_DATA_DIR"); env != nullptr && *env != '\0') return env;
  return TRAVERSE_DEFAULT_DATA_DIR;
}

}  // namespace

int RunDemo(int argc, char** argv) {
  CLI::App cli{"Run the built-in demonstration: simulate a transect, estimate it with stereo VO and dead\n"
               "reckoning, evaluate both against ground truth; then the real Devon Island matches.",
               "traverse demo"};
  std::string out_dir = "demo-workspace", log_level = "info", scenario_name = "lake-orbiter-transect";
  sim::ScenarioOverrides overrides;
  overrides.max_frames = 40;
  int threads = 0;
  std::string data_dir = DefaultDataDir().string();
  cli.add_option("--out", out_dir, "workspace folder for the products")->capture_default_str();
  cli.add_option("--scenario", scenario_name, "scenario to simulate")->capture_default_str();
  OptionsBinder binder(&cli);
  {  // Two of the scenario's overrides, with the demo's own help.
    OptionsBinder::Scope scope(binder, "ScenarioOverrides");
    binder.Add("frames", &overrides.max_frames, "max_frames", "stereo pairs to simulate (0: the whole scenario)");
    binder.Add("resolution", &overrides.resolution, "resolution", "image size, e.g. 320x240 for a quicker look");
  }
  cli.add_option("--threads", threads, "rendering threads (0: all cores)")->capture_default_str()->check(CLI::Range(0, 1024));
  cli.add_option("--data", data_dir, "real-data folder (devon_island/ is used when present)")->capture_default_str();
  bool quiet = false;
  AddCommonOptions(cli, &log_level, &quiet);

  return RunCommand(cli, argc, argv, [&] {
    InitLogging(quiet ? "off" : log_level);
    const sim::Scenario scenario = sim::MakeScenario(scenario_name, overrides);
    const std::filesystem::path devon = std::filesystem::path(data_dir) / "devon_island";
    ProductFolder folder(out_dir, {"demo.json", {}, {}}, {devon}, argc, argv);
    const std::filesystem::path& ws = folder.dir();

    // 1. A simulated traverse with ground truth.
    sim::SimulateOptions sim_options;
    sim_options.num_threads = threads;
    sim_options.progress = !quiet;
    const sim::SimulationSummary sim_summary = sim::Simulate(scenario, ws / "dataset", sim_options);
    const Dataset dataset = ReadDataset(ws / "dataset");

    // 2. Odometry: stereo VO and dead reckoning.
    OdometryRunOptions vo_options;
    OdometryReport vo = RunOdometry(dataset, vo_options);
    vo.settings.dataset = (std::filesystem::path(out_dir) / "dataset").string();  // where it will be, not the staging folder
    WriteTumTrajectory(ws / "trajectory.tum", vo.trajectory);
    WriteJsonFile(ws / "odometry.json", vo.ToJson());
    OdometryRunOptions dr_options;
    dr_options.method = OdometryMethod::kDeadReckoning;
    const OdometryReport dr = RunOdometry(dataset, dr_options);
    WriteTumTrajectory(ws / "deadreckoning.tum", dr.trajectory);

    // 3. Evaluation against the simulator's ground truth.
    EvalOptions eval;
    eval.segment_lengths = {1, 2, 5};
    const EvalResult vo_eval = Evaluate(*dataset.groundtruth, vo.trajectory, eval, "groundtruth.tum", "trajectory.tum");
    const EvalResult dr_eval =
        Evaluate(*dataset.groundtruth, dr.trajectory, eval, "groundtruth.tum", "deadreckoning.tum");
    nlohmann::json summary = {{"simulation", sim_summary.ToJson()},
                              {"stereo_vo", vo_eval.ToJson()},
                              {"deadreckoning", dr_eval.ToJson()},
                              {"stereo_vo_mean_ms_per_frame", vo.summary.mean_ms_per_frame},
                              {"stereo_vo_failed_steps", vo.summary.failed_steps}};

    std::cout << fmt::format("Traverse demo: '{}' ({} stereo pairs over {:.1f} m, {:.0f} ms per rendered image)\n\n",
                             scenario.name, sim_summary.frames, sim_summary.distance_m,
                             sim_summary.render_ms_per_image)
              << "Stereo visual odometry (SURF, correlation stereo, RANSAC + maximum-likelihood motion), "
              << fmt::format("{:.1f} ms per frame, {} failed steps:\n", vo.summary.mean_ms_per_frame,
                             vo.summary.failed_steps)
              << FormatTable(vo_eval) << "\nWheel odometry + gyro heading (dead reckoning):\n"
              << FormatTable(dr_eval);

    // 4. The real Devon Island traverse, from its match files.
    if (LooksLikeDevonSequence(devon)) {
      const OdometryReport real = RunDevonOdometry(ReadDevonSequence(devon), StereoStepOptions{});
      std::filesystem::create_directories(ws / "devon");
      WriteTumTrajectory(ws / "devon" / "trajectory.tum", real.trajectory);
      const nlohmann::json real_json = real.ToJson();
      WriteJsonFile(ws / "devon" / "odometry.json", real_json);
      summary["devon"] = real_json["summary"];
      std::cout << fmt::format("\nReal Devon Island matches: {} frames, {:.2f} m travelled, heading change {:.1f} deg, "
                               "{} failed steps\n",
                               real.summary.frames, real.summary.distance_m, real.summary.heading_change_deg.value_or(0.0),
                               real.summary.failed_steps);
    } else {
      std::cout << "\n(Real Devon Island matches not found under " << data_dir << "; skipped.)\n";
    }
    WriteJsonFile(ws / "demo.json", summary);
    folder.Publish();
    const std::filesystem::path out(out_dir);
    std::cout << "\nProducts in " << out.string()
              << ": dataset/ (simulated), trajectory.tum, odometry.json, deadreckoning.tum, demo.json, run.log\n"
              << "Re-run the evaluation with: traverse eval --gt " << (out / "dataset" / "groundtruth.tum").string()
              << " --est " << (out / "trajectory.tum").string() << "\n";
    return 0;
  });
}

}  // namespace traverse::app
