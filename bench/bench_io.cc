// Image decoding as the VO runner does it for every frame: our libpng path
// (ReadGreyImageFile, messages captured) against OpenCV's imread, on a
// 640x480 and a 1024x768 8-bit grey PNG of rendered-like texture.
#include <benchmark/benchmark.h>

#include <filesystem>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "traverse/io/image_file.h"

namespace {

std::filesystem::path TexturePng(int width, int height) {
  const std::filesystem::path path =
      std::filesystem::temp_directory_path() / ("traverse_bench_io_" + std::to_string(width) + ".png");
  if (!std::filesystem::exists(path)) {
    cv::Mat noise(height, width, CV_8UC1);
    cv::RNG rng(1);
    rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(noise, noise, cv::Size(0, 0), 1.5);  // compresses like a rendered frame, not like noise
    cv::imwrite(path.string(), noise);
  }
  return path;
}

void BM_ReadGreyImageFile(benchmark::State& state) {
  const auto path = TexturePng(static_cast<int>(state.range(0)), static_cast<int>(state.range(0)) * 3 / 4);
  for (auto _ : state) benchmark::DoNotOptimize(traverse::ReadGreyImageFile(path));
}
BENCHMARK(BM_ReadGreyImageFile)->Arg(640)->Arg(1024)->Unit(benchmark::kMillisecond);

void BM_OpenCvImread(benchmark::State& state) {
  const auto path = TexturePng(static_cast<int>(state.range(0)), static_cast<int>(state.range(0)) * 3 / 4);
  for (auto _ : state) benchmark::DoNotOptimize(cv::imread(path.string(), cv::IMREAD_UNCHANGED));
}
BENCHMARK(BM_OpenCvImread)->Arg(640)->Arg(1024)->Unit(benchmark::kMillisecond);

void BM_ReadImageFileSize(benchmark::State& state) {
  const auto path = TexturePng(640, 480);
  for (auto _ : state) benchmark::DoNotOptimize(traverse::ReadImageFileSize(path));
}
BENCHMARK(BM_ReadImageFileSize)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
