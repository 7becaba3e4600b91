// Feature extraction and matching on the stereo-VO hot path: our SURF and
// U-SURF against OpenCV's SIFT and ORB on the same rover image, at 640×480
// and 1280×960, at most 1000 features each; then matching 1000 × 1000
// descriptors, unconstrained and constrained (rectified-stereo band, motion
// prior); the VO's describe-after-bucketing; and Lucas-Kanade tracking
// with its pyramid and forward-backward check. One thread everywhere
// (cv::setNumThreads(1)).
//
// The image is a Devon Island frame (a Mars-analogue rock field) from
// $TRAVERSE_DATA_DIR, else the configured data folder, resized with
// INTER_AREA / INTER_LINEAR; without the data a synthetic blob texture
// stands in (the label says which).
//
//   ./bench_features --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <random>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traverse/features/feature.h"
#include "traverse/features/lk_tracker.h"
#include "traverse/features/matching.h"
#include "traverse/features/opencv_features.h"
#include "traverse/features/surf.h"
#include "traverse/image/integral.h"

namespace traverse {
namespace {

constexpr int kMaxFeatures = 1000;

std::filesystem::path DataDir() {
  if (const char* env = std::getenv("TRAVERSE_DATA_DIR"); env != nullptr && *env != '\0') return env;
  return TRAVERSE_DEFAULT_DATA_DIR;
}

// Devon frame `index` (or a synthetic texture) at width × 3/4 width.
struct BenchImage {
  cv::Mat gray;
  std::string source;
};

cv::Mat SyntheticTexture(cv::Size size, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, size.width), uy(0, size.height), us(1.5, 8.0), ua(-70, 70);
  cv::Mat image(size, CV_32F, cv::Scalar(128));
  const int count = size.area() / 300;
  for (int i = 0; i < count; ++i) {
    const double x0 = ux(rng), y0 = uy(rng), s = us(rng), a = ua(rng);
    const int r = static_cast<int>(4 * s);
    for (int y = std::max(0, static_cast<int>(y0) - r); y <= std::min(size.height - 1, static_cast<int>(y0) + r); ++y) {
      for (int x = std::max(0, static_cast<int>(x0) - r); x <= std::min(size.width - 1, static_cast<int>(x0) + r); ++x) {
        image.at<float>(y, x) += static_cast<float>(a * std::exp(-((x - x0) * (x - x0) + (y - y0) * (y - y0)) / (2 * s * s)));
      }
    }
  }
  cv::Mat out;
  image.convertTo(out, CV_8U);
  return out;
}

BenchImage LoadImage(int width, int index) {
  const cv::Size size(width, width * 3 / 4);
  char name[64];
  std::snprintf(name, sizeof(name), "grey-rectified-left-%06d.pgm", index);
  const std::filesystem::path path = DataDir() / "devon_island" / "images" / name;
  cv::Mat frame = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
  if (frame.empty()) return {SyntheticTexture(size, static_cast<uint32_t>(index)), "synthetic texture"};
  cv::Mat resized;
  cv::resize(frame, resized, size, 0, 0, size.width < frame.cols ? cv::INTER_AREA : cv::INTER_LINEAR);
  return {resized, "devon " + std::to_string(index)};
}

FeatureOptions Options() {
  FeatureOptions o;
  o.surf.max_features = o.sift.max_features = o.orb.max_features = kMaxFeatures;
  return o;
}

void ExtractBenchmark(benchmark::State& state, const std::string& name) {
  cv::setNumThreads(1);
  const BenchImage image = LoadImage(static_cast<int>(state.range(0)), 50);
  const std::unique_ptr<FeatureExtractor> extractor = MakeFeatureExtractor(name, Options());
  int count = 0;
  for (auto _ : state) {
    const Features f = extractor->Extract(image.gray);
    count = f.size();
    benchmark::DoNotOptimize(f.descriptors.data);
  }
  state.counters["features"] = count;
  state.SetLabel(image.source);
}

void BM_Surf(benchmark::State& state) { ExtractBenchmark(state, "surf"); }
void BM_USurf(benchmark::State& state) { ExtractBenchmark(state, "usurf"); }
void BM_Sift(benchmark::State& state) { ExtractBenchmark(state, "sift"); }
void BM_Orb(benchmark::State& state) { ExtractBenchmark(state, "orb"); }

void BM_SurfDetectOnly(benchmark::State& state) {
  const BenchImage image = LoadImage(static_cast<int>(state.range(0)), 50);
  const SurfExtractor surf(Options().surf);
  size_t count = 0;
  for (auto _ : state) count = surf.Detect(image.gray).size();
  state.counters["features"] = static_cast<double>(count);
  state.SetLabel(image.source);
}

// What the VO does per frame: detect, keep 6 per 48 px cell, describe those.
void DetectBucketDescribeBenchmark(benchmark::State& state, const std::string& name) {
  cv::setNumThreads(1);
  const BenchImage image = LoadImage(640, 50);
  const std::unique_ptr<FeatureExtractor> extractor = MakeFeatureExtractor(name, Options());
  const BucketingOptions bucketing{.cell_width = 48, .cell_height = 48, .max_per_cell = 6};
  int count = 0;
  for (auto _ : state) {
    const std::vector<Keypoint> detected = extractor->Detect(image.gray);
    const Features f = extractor->Describe(
        image.gray, SelectKeypoints(detected, BucketFeatures(detected, image.gray.size(), bucketing)));
    count = f.size();
    benchmark::DoNotOptimize(f.descriptors.data);
  }
  state.counters["features"] = count;
  state.SetLabel(image.source);
}

void BM_USurfBucketed(benchmark::State& state) { DetectBucketDescribeBenchmark(state, "usurf"); }
void BM_SiftBucketed(benchmark::State& state) { DetectBucketDescribeBenchmark(state, "sift"); }
void BM_OrbBucketed(benchmark::State& state) { DetectBucketDescribeBenchmark(state, "orb"); }

// The VO's LK settings (9 px window, 3 levels): building one pyramid, and
// tracking the bucketed U-SURF keypoints of frame 50 into frame 51 from
// their own positions, forward and back.
void BM_LkPyramid(benchmark::State& state) {
  cv::setNumThreads(1);
  const BenchImage image = LoadImage(640, 50);
  for (auto _ : state) {
    const LkPyramid p = BuildLkPyramid(image.gray, {});
    benchmark::DoNotOptimize(p.mats().data());
  }
  state.SetLabel(image.source);
}

void BM_LkTrackForwardBackward(benchmark::State& state) {
  cv::setNumThreads(1);
  const BenchImage a = LoadImage(640, 50), b = LoadImage(640, 51);
  const std::vector<Keypoint> detected = MakeFeatureExtractor("usurf", Options())->Detect(a.gray);
  std::vector<cv::Point2f> points;
  for (int i : BucketFeatures(detected, a.gray.size(), {.cell_width = 48, .cell_height = 48, .max_per_cell = 6})) {
    points.push_back(detected[static_cast<size_t>(i)].pt);
  }
  const LkTrackerOptions options;
  const LkPyramid pa = BuildLkPyramid(a.gray, options), pb = BuildLkPyramid(b.gray, options);
  int tracked = 0;
  for (auto _ : state) {
    const std::vector<LkTrack> t = TrackPoints(pa, pb, points, points, options);
    tracked = 0;
    for (const LkTrack& x : t) tracked += x.ok ? 1 : 0;
  }
  state.counters["points"] = static_cast<double>(points.size());
  state.counters["tracked"] = tracked;
  state.SetLabel(a.source);
}

void BM_IntegralImageU32(benchmark::State& state) {
  const BenchImage image = LoadImage(static_cast<int>(state.range(0)), 50);
  for (auto _ : state) {
    const IntegralImageU32 sat(image.gray);
    benchmark::DoNotOptimize(sat.data());
  }
  state.SetLabel(image.source);
}

// Features of frames 50 and 51 at 640×480: consecutive frames of the
// traverse, so matches are real.
struct FramePair {
  Features a, b;
};

FramePair Pair(const std::string& name) {
  cv::setNumThreads(1);
  const std::unique_ptr<FeatureExtractor> extractor = MakeFeatureExtractor(name, Options());
  return {extractor->Extract(LoadImage(640, 50).gray), extractor->Extract(LoadImage(640, 51).gray)};
}

void MatchBenchmark(benchmark::State& state, const std::string& name) {
  const FramePair pair = Pair(name);
  size_t count = 0;
  for (auto _ : state) count = MatchDescriptors(pair.a, pair.b, {}).size();
  state.counters["query"] = pair.a.size();
  state.counters["train"] = pair.b.size();
  state.counters["matches"] = static_cast<double>(count);
}

void BM_MatchSurf(benchmark::State& state) { MatchBenchmark(state, "usurf"); }
void BM_MatchSift(benchmark::State& state) { MatchBenchmark(state, "sift"); }
void BM_MatchOrb(benchmark::State& state) { MatchBenchmark(state, "orb"); }

// The stereo band (±1 px rows, 0..128 px disparity) between the two frames
// stands in for a rectified left/right pair: same candidate counts per band.
void BM_MatchSurfStereoBand(benchmark::State& state) {
  const FramePair pair = Pair("usurf");
  const StereoMatchConstraint band{.max_row_difference = 1.0f, .min_disparity = 0.0f, .max_disparity = 128.0f};
  size_t count = 0;
  for (auto _ : state) count = MatchStereo(pair.a, pair.b, band, {}).size();
  state.counters["matches"] = static_cast<double>(count);
}

// Frame to frame with a zero-motion prior and a 20 px search radius.
void BM_MatchSurfWithPrior(benchmark::State& state) {
  const FramePair pair = Pair("usurf");
  std::vector<cv::Point2f> predicted;
  for (const Keypoint& kp : pair.a.keypoints) predicted.push_back(kp.pt);
  size_t count = 0;
  for (auto _ : state) count = MatchWithPrior(pair.a, pair.b, predicted, 20.0f, {}).size();
  state.counters["matches"] = static_cast<double>(count);
}

BENCHMARK(BM_IntegralImageU32)->Arg(640)->Arg(1280)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SurfDetectOnly)->Arg(640)->Arg(1280)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Surf)->Arg(640)->Arg(1280)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_USurf)->Arg(640)->Arg(1280)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Sift)->Arg(640)->Arg(1280)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Orb)->Arg(640)->Arg(1280)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_USurfBucketed)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SiftBucketed)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_OrbBucketed)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LkPyramid)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LkTrackForwardBackward)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MatchSurf)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MatchSift)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MatchOrb)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MatchSurfStereoBand)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MatchSurfWithPrior)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace traverse

BENCHMARK_MAIN();
