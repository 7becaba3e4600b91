// traverse simulate --scenario NAME --out DIR [--seed N] ...: a synthetic
// Mars-analogue traverse with full ground truth (docs/simulate.md).
#include <iostream>
#include <map>
#include <string>

#include "traverse/app/command.h"
#include "traverse/sim/simulate.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"
#include "traverse/util/options.h"

namespace traverse::app {

int RunSimulate(int argc, char** argv) {
  CLI::App cli{"Simulate a Mars-analogue traverse with full ground truth: rendered stereo/mono/mast\n"
               "images, IMU, wheel odometry, GPR and orbital products, written as a dataset folder.",
               "traverse simulate"};
  std::string scenario_name, out_dir, log_level = "info";
  sim::ScenarioOverrides overrides;
  sim::SimulateOptions options;
  bool list = false;
  cli.add_option("--scenario", scenario_name, "scenario name (see --list)");
  cli.add_option("--out", out_dir, "dataset folder to write");
  cli.add_flag("--list", list, "list the scenarios and exit");
  OptionsBinder binder(&cli);
  overrides.Bind(binder);
  cli.add_option("--threads", options.num_threads, "rendering threads (0: all cores)")->capture_default_str();
  cli.add_flag("--write-depth", options.write_depth, "also write ground-truth depth maps (float TIFF)");
  const std::map<std::string, sim::RenderGeometry> renderers = {{"baked", sim::RenderGeometry::kBaked},
                                                                {"exact", sim::RenderGeometry::kExact}};
  cli.add_option("--renderer", options.geometry,
                 "geometry to render: baked (height-field pyramid, fast) or exact (ray cast the model)")
      ->transform(CLI::CheckedTransformer(renderers, CLI::ignore_case))
      ->capture_default_str();
  cli.add_option("--bake-cache-mb", options.bake_cache_mb, "memory for the baked pyramid's tiles [MB]")
      ->check(CLI::Range(int64_t{64}, int64_t{1} << 40))
      ->capture_default_str();
  AddCommonOptions(cli, &log_level);

  return RunCommand(cli, argc, argv, [&] {
    InitLogging(log_level);
    if (list) {
      for (const std::string& name : sim::ScenarioNames()) {
        std::cout << name << "\n  " << sim::MakeScenario(name, overrides).description << "\n";
      }
      return 0;
    }
    if (scenario_name.empty()) throw Error("--scenario", "", "a scenario name (see --list)");
    if (out_dir.empty()) throw Error("--out", "", "an output folder");
    const sim::Scenario scenario = sim::MakeScenario(scenario_name, overrides);
    OpenWorkspace(out_dir, argc, argv);
    const sim::SimulationSummary summary = sim::Simulate(scenario, out_dir, options);
    std::cout << summary.ToJson().dump(2) << "\n";
    return 0;
  });
}

}  // namespace traverse::app
