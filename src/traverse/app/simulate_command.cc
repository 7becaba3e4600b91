// traverse simulate --scenario NAME --out DIR [--seed N] ...: a synthetic
// Mars-analogue traverse with full ground truth (docs/simulate.md).
#include <iostream>
#include <string>

#include "traverse/app/command.h"
#include "traverse/io/json_file.h"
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
  options.Bind(binder);
  bool quiet = false;
  AddCommonOptions(cli, &log_level, &quiet);

  return RunCommand(cli, argc, argv, [&] {
    InitLogging(quiet ? "off" : log_level);
    if (quiet) options.progress = false;
    if (list) {
      for (const std::string& name : sim::ScenarioNames()) {
        std::cout << name << "\n  " << sim::MakeScenario(name, overrides).description << "\n";
      }
      return 0;
    }
    if (scenario_name.empty()) throw Error("--scenario", "", "a scenario name (see --list)");
    if (out_dir.empty()) throw Error("--out", "", "an output folder");
    const sim::Scenario scenario = sim::MakeScenario(scenario_name, overrides);
    options.Check();  // before anything is written
    // Only a dataset this command wrote is replaced, never a recorded one.
    const ProductFolder::Kind kind{"dataset.json", {}, [](const std::filesystem::path& manifest) {
                                     const JsonDocument doc(manifest);
                                     const auto meta = doc.Root().Optional("metadata");
                                     return meta && meta->String("generator", "") == "traverse simulate";
                                   }};
    ProductFolder ws(out_dir, kind, {}, argc, argv);
    const sim::SimulationSummary summary = sim::Simulate(scenario, ws.dir(), options);
    ws.Publish();
    std::cout << summary.ToJson().dump(2) << "\n";
    return 0;
  });
}

}  // namespace traverse::app
