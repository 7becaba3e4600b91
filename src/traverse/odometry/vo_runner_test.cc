#include "traverse/odometry/vo_runner.h"

#include <gtest/gtest.h>

#include <opencv2/core/mat.hpp>

#include <iterator>
#include <limits>
#include <string>

#include "test_support.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

using testing::OptionErrorField;

TEST(OdometryRunOptions, TheMethodIsAnEnumBoundByName) {
  CLI::App app;
  OptionsBinder binder(&app);
  OdometryRunOptions options;
  options.Bind(binder);
  EXPECT_EQ(binder.Settings()["method"], "stereo");
  EXPECT_EQ(binder.Settings()["features"], "usurf");
  EXPECT_EQ(binder.Settings()["stereo-matching"], "correlation");
  const char* argv[] = {"traverse", "--method", "deadreckoning", "--max-frames", "4"};
  app.parse(static_cast<int>(std::size(argv)), argv);
  options.Check();
  EXPECT_EQ(options.method, OdometryMethod::kDeadReckoning);
  EXPECT_EQ(binder.Settings()["method"], "deadreckoning");
  // Every method's name is the report's (MethodName).
  for (const auto& [name, method] : kOdometryMethodNames) EXPECT_EQ(name, MethodName(method));
  // Any other name is a command-line error naming the flag.
  CLI::App app2;
  OptionsBinder binder2(&app2);
  OdometryRunOptions options2;
  options2.Bind(binder2);
  const char* bad[] = {"traverse", "--method", "lidar"};
  EXPECT_THROW(app2.parse(static_cast<int>(std::size(bad)), bad), CLI::ParseError);
}

TEST(OdometryRunOptions, ChecksNameTheField) {
  const auto field = [](auto edit) {
    OdometryRunOptions o;
    edit(o);
    return OptionErrorField([&] { o.Check(); });
  };
  EXPECT_EQ(field([](OdometryRunOptions& o) { o.method = static_cast<OdometryMethod>(9); }),
            "OdometryRunOptions.method");
  EXPECT_EQ(field([](OdometryRunOptions& o) { o.max_frames = -1; }), "OdometryRunOptions.max_frames");
  EXPECT_EQ(field([](OdometryRunOptions& o) { o.ground_height_m = std::numeric_limits<double>::infinity(); }),
            "OdometryRunOptions.ground_height_m");
  // The nested options of the chosen method are checked, by their own names.
  EXPECT_EQ(field([](OdometryRunOptions& o) { o.stereo.prior_radius_px = 0.0f; }), "StereoVoOptions.prior_radius_px");
  EXPECT_EQ(field([](OdometryRunOptions& o) { o.stereo.bucketing.cell_width = 0; }), "BucketingOptions.cell_width");
  EXPECT_EQ(field([](OdometryRunOptions& o) { o.stereo.features.surf.num_layers = 2; }), "SurfOptions.num_layers");
  EXPECT_EQ(field([](OdometryRunOptions& o) { o.stereo.temporal_match.max_ratio = 0.0f; }), "MatchOptions.max_ratio");
  EXPECT_EQ(field([](OdometryRunOptions& o) { o.stereo.step.motion.ransac.loop.confidence = 0.0; }),
            "RansacLoopOptions.confidence");

  // At the command line the same errors name the flags.
  CLI::App app;
  OptionsBinder binder(&app);
  OdometryRunOptions bound;
  bound.Bind(binder);
  bound.max_frames = -1;
  EXPECT_EQ(testing::ErrorMessage([&] { bound.Check(); }), "--max-frames: expected a count >= 0, got -1");
  bound.max_frames = 0;
  bound.stereo.bucketing.cell_width = 0;
  EXPECT_EQ(testing::ErrorMessage([&] { bound.Check(); }).rfind("--bucket-size: expected", 0), 0u);
  bound.stereo.bucketing.cell_width = 48;
  bound.stereo.stereo_descriptor_match.max_ratio = 2.0f;
  // max_ratio is bound twice (--stereo-ratio, --match-ratio): neither was given, so both are named.
  EXPECT_EQ(testing::ErrorMessage([&] { bound.Check(); }).rfind("--stereo-ratio or --match-ratio: expected", 0), 0u);
}

TEST(PlaneFromChessboard, ABadBoardSizeNamesTheRunOptions) {
  const cv::Mat image(48, 64, CV_8U, cv::Scalar(128));
  const PinholeCamera camera(50, 50, 31.5, 23.5, 64, 48);
  EXPECT_EQ(OptionErrorField([&] { PlaneFromChessboard(image, camera, 1, 6, 0.05, "board.png"); }),
            "OdometryRunOptions.target_cols/target_rows");
  EXPECT_EQ(OptionErrorField([&] { PlaneFromChessboard(image, camera, 8, 6, 0.0, "board.png"); }),
            "OdometryRunOptions.target_square_m");
}

}  // namespace
}  // namespace traverse
