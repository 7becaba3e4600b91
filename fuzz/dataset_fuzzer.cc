// libFuzzer target for the native dataset folder (io/dataset.h): dataset.json
// and the CSV and TUM files it names. Bad input must end in traverse::Error;
// anything else (a crash, a hang, a leak, undefined behaviour, another
// exception type) is a bug.
//
// The input is a folder written out as text: what precedes the first
// "==> NAME <==" line is dataset.json, and each such line starts the file
// NAME, one of frames.csv, imu.csv, wheels.csv, gpr/traces.csv,
// groundtruth.tum (other names are ignored). The files live in a folder of
// this process's own (under $TMPDIR, else /dev/shm), rewritten for every
// input and removed at exit.
//
//   dataset_fuzzer -max_len=65536 corpus_work/ fuzz/corpus/dataset_fuzzer/
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include <spdlog/spdlog.h>

#include "traverse/io/dataset.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "fuzz_files.h"

namespace {

namespace fs = std::filesystem;

constexpr const char* kFiles[] = {"dataset.json", "frames.csv", "imu.csv", "wheels.csv", "gpr/traces.csv",
                                  "groundtruth.tum"};

using traverse::fuzz::Try;

const fs::path& Scratch() { return traverse::fuzz::Scratch("dataset_fuzzer"); }

bool Finite(const traverse::Rigid3d& pose) {
  return pose.translation.allFinite() && pose.rotation.coeffs().allFinite();
}

// What every reader of a Dataset relies on.
void Check(const traverse::Dataset& ds) {
  TRV_CHECK(!ds.cameras.empty());
  for (const traverse::DatasetCamera& c : ds.cameras) {
    TRV_CHECK(&ds.Camera(c.name) == &c);  // names are unique
    TRV_CHECK(c.intrinsics.width() > 0 && c.intrinsics.height() > 0);
    TRV_CHECK(std::isfinite(c.intrinsics.fx()) && c.intrinsics.fx() > 0.0);
    if (c.on_mast) TRV_CHECK(ds.mast.has_value());
  }
  (void)ds.LeftCamera();
  if (ds.stereo) Try([&] { (void)ds.RightFromLeft(); });
  for (size_t i = 0; i < ds.frames.size(); ++i) {
    const traverse::Frame& f = ds.frames[i];
    TRV_CHECK(!f.left.empty());
    TRV_CHECK(std::isfinite(f.t));
    if (i > 0) {
      TRV_CHECK_GT(f.index, ds.frames[i - 1].index);
      TRV_CHECK_GT(f.t, ds.frames[i - 1].t);
    }
    if (i < 4) {
      for (const traverse::DatasetCamera& c : ds.cameras) Try([&] { (void)ds.RoverFromCamera(c, f); });
    }
  }
  for (size_t i = 1; i < ds.imu_samples.size(); ++i) TRV_CHECK_GT(ds.imu_samples[i].t, ds.imu_samples[i - 1].t);
  for (size_t i = 1; i < ds.wheel_samples.size(); ++i) {
    TRV_CHECK_GT(ds.wheel_samples[i].t, ds.wheel_samples[i - 1].t);
  }
  for (size_t i = 1; i < ds.gpr_traces.size(); ++i) TRV_CHECK_GT(ds.gpr_traces[i].trace, ds.gpr_traces[i - 1].trace);
  if (ds.groundtruth && !ds.groundtruth->empty()) {
    const traverse::Trajectory& gt = *ds.groundtruth;
    (void)gt.Interpolate(0.5 * (gt.front().t + gt.back().t));
  }
  if (ds.imu) TRV_CHECK(Finite(ds.imu->rover_from_imu));
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);  // reader warnings would only slow the fuzzer down
  (void)Scratch();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::path& dir = Scratch();
  fs::create_directories(dir / "gpr");

  const std::string_view text(reinterpret_cast<const char*>(data), size);
  traverse::fuzz::WriteNamedSections(dir, text, "dataset.json", kFiles);

  traverse::Dataset ds;
  try {
    ds = traverse::ReadDataset(dir);
  } catch (const traverse::Error&) {
    return 0;  // malformed or inconsistent folder: the expected failure
  }
  TRV_CHECK_EQ(ds.source, std::string("traverse-dataset"));
  Check(ds);
  return 0;
}
