// traverse track DATASET [--target U,V] [--frame N] --out WS: follows a
// designated target through a stereo dataset (docs/tracking.md). This file
// reads the command line and writes the products; the tracker and its frame
// loop live in tracking/.
#include <cstdio>
#include <iostream>
#include <optional>
#include <regex>

#include <fmt/format.h>

#include "traverse/app/command.h"
#include "traverse/io/dataset.h"
#include "traverse/io/image_file.h"
#include "traverse/io/json_file.h"
#include "traverse/tracking/track_runner.h"
#include "traverse/util/atomic_file.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"
#include "traverse/util/options.h"
#include "traverse/util/progress.h"

namespace traverse::app {
namespace {

Eigen::Vector2d ParsePixel(const std::string& text) {
  static const std::regex kPixel(R"(\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*)");
  std::smatch m;
  if (std::regex_match(text, m, kPixel)) {
    char* end = nullptr;
    const double u = std::strtod(m[1].str().c_str(), &end);
    const double v = std::strtod(m[2].str().c_str(), &end);
    if (std::isfinite(u) && std::isfinite(v)) return {u, v};
  }
  throw Error("--target", "", "a pixel U,V (two finite numbers, e.g. 412.5,233), got '" + text + "'");
}


}  // namespace

int RunTrack(int argc, char** argv) {
  CLI::App cli{"Follow a designated target through a stereo dataset: NCC search around the motion\n"
               "prediction, affine templates of several sizes from the original designation image, stereo\n"
               "verification, fallbacks. Writes track.csv, track.json and overlay images.",
               "traverse track"};
  std::string dataset_dir, out_dir, target, log_level = "info";
  int64_t frame = -1;
  int overlays = 3;
  bool quiet = false;
  TrackRunOptions options;
  cli.add_option("dataset", dataset_dir, "dataset folder with a stereo pair")->required();
  cli.add_option("--out", out_dir, "workspace folder for the products")->required();
  cli.add_option("--target", target, "designated pixel U,V of the left image (default: dataset.json's target)");
  cli.add_option("--frame", frame, "frame of the designation (default: dataset.json's target, else 0)");
  cli.add_option("--overlays", overlays, "overlay images of the last frames to write (besides the first)")
      ->check(CLI::Range(0, 1000));
  OptionsBinder binder(&cli, "Track");
  options.Bind(binder);
  AddCommonOptions(cli, &log_level, &quiet);

  return RunCommand(cli, argc, argv, [&] {
    InitLogging(quiet ? "off" : log_level);
    options.Check();
    const Dataset dataset = ReadDataset(dataset_dir);
    std::optional<Designation> designation = DatasetDesignation(dataset);
    if (!target.empty()) {
      designation = Designation{};
      designation->frame = frame >= 0 ? frame : 0;
      designation->pixel = ParsePixel(target);
    } else if (!designation) {
      throw Error("--target", "", "a pixel U,V (the dataset names no target)");
    } else if (frame >= 0) {
      designation->frame = frame;
    }
    const ProductFolder::Kind kind{"track.json", {"track.json", "track.csv", "overlay"}, {}};
    ProductFolder ws(out_dir, kind, {dataset_dir}, argc, argv);
    Progress progress("tracking", static_cast<int64_t>(dataset.frames.size()) - designation->frame,
                      quiet ? Progress::Mode::kSilent : Progress::Mode::kAuto);
    TrackReport report = RunTracking(dataset, *designation, options, [&] { progress.Advance(); });
    progress.Finish();
    report.settings = binder.Settings();
    const std::filesystem::path& dir = ws.dir();
    WriteFileAtomic(dir / "track.csv", TrackCsv(report));
    std::filesystem::create_directories(dir / "overlay");
    for (size_t k = 0; k < report.frames.size(); ++k) {
      if (k != 0 && k + static_cast<size_t>(overlays) < report.frames.size()) continue;
      const cv::Mat img = TrackOverlay(dataset, report.frames[k]);
      if (!img.empty()) WriteImageFile(dir / "overlay" / fmt::format("{:06d}.png", report.frames[k].frame), img);
    }
    const nlohmann::json json = report.ToJson();
    WriteJsonFile(dir / "track.json", json);
    ws.Publish();
    std::cout << json["summary"].dump(2) << "\n";
    return 0;
  });
}

}  // namespace traverse::app
