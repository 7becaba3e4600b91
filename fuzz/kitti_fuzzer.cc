// libFuzzer target for the KITTI odometry folder reader (io/kitti.h,
// ReadKittiDataset through ReadDataset): calib.txt, times.txt and poses.txt
// against the images present. Bad input must end in traverse::Error;
// anything else (a crash, a hang, a leak, undefined behaviour, another
// exception type) is a bug.
//
// The first byte b lays out the image folders (tiny 4×3 PGM frames; the
// reader opens the first one): 1 + (b & 3) frames, a right folder if b & 4,
// named image_r/ rather than image_1/ if b & 8, the left folder image_l/
// rather than image_0/ if b & 16, one right frame missing if b & 32, no
// frames at all if b & 64. The rest is calib.txt; lines "==> times.txt <=="
// and "==> poses.txt <==" start those files (other names are ignored). The
// files live in a folder of this process's own (under $TMPDIR, else
// /dev/shm), rewritten for every input and removed at exit.
//
//   kitti_fuzzer -max_len=8192 corpus_work/ fuzz/corpus/kitti_fuzzer/
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "traverse/io/dataset.h"
#include "traverse/io/kitti.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "fuzz_files.h"

namespace {

namespace fs = std::filesystem;

constexpr const char* kTextFiles[] = {"calib.txt", "times.txt", "poses.txt"};

using traverse::fuzz::WriteFile;

const fs::path& Scratch() { return traverse::fuzz::Scratch("kitti_fuzzer"); }

// Rebuilds the image folders for layout byte `b` (only when it changed).
void LayOutImages(const fs::path& dir, uint8_t b) {
  static std::optional<uint8_t> current;
  if (current == b) return;
  current = b;
  std::error_code ec;
  for (const char* name : {"image_0", "image_l", "image_1", "image_r"}) fs::remove_all(dir / name, ec);
  const int frames = (b & 64) != 0 ? 0 : 1 + (b & 3);
  const fs::path left = dir / ((b & 16) != 0 ? "image_l" : "image_0");
  const fs::path right = dir / ((b & 8) != 0 ? "image_r" : "image_1");
  fs::create_directories(left);
  if ((b & 4) != 0) fs::create_directories(right);
  // A 4×3 binary PGM.
  const std::string pgm = std::string("P5\n4 3\n255\n") + std::string(12, '\x80');
  for (int i = 0; i < frames; ++i) {
    const std::string name = fmt::format("{:06d}.pgm", i);
    WriteFile(left / name, pgm);
    if ((b & 4) != 0 && !((b & 32) != 0 && i == frames - 1)) WriteFile(right / name, pgm);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);  // "no times.txt" warnings would only slow the fuzzer down
  (void)Scratch();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const fs::path& dir = Scratch();
  LayOutImages(dir, data[0]);

  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  traverse::fuzz::WriteNamedSections(dir, text, "calib.txt", kTextFiles);

  traverse::Dataset ds;
  try {
    ds = traverse::ReadDataset(dir);
  } catch (const traverse::Error&) {
    return 0;  // malformed or inconsistent folder: the expected failure
  }
  TRV_CHECK_EQ(ds.source, std::string("kitti"));
  TRV_CHECK(!ds.frames.empty());
  TRV_CHECK(!ds.cameras.empty());
  TRV_CHECK_EQ(ds.cameras.size(), ds.stereo ? size_t{2} : size_t{1});
  for (size_t i = 1; i < ds.frames.size(); ++i) TRV_CHECK_GT(ds.frames[i].t, ds.frames[i - 1].t);
  if (ds.stereo) {
    const traverse::Rigid3d right_from_left = ds.RightFromLeft();
    TRV_CHECK(right_from_left.translation.allFinite()) << "baseline " << right_from_left.translation.transpose();
  }
  if (ds.groundtruth) {
    TRV_CHECK_EQ(ds.groundtruth->size(), ds.frames.size());
    const traverse::Trajectory& gt = *ds.groundtruth;
    (void)gt.Interpolate(0.5 * (gt.front().t + gt.back().t));
  }
  return 0;
}
