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

namespace {

namespace fs = std::filesystem;

constexpr const char* kFiles[] = {"dataset.json", "frames.csv", "imu.csv", "wheels.csv", "gpr/traces.csv",
                                  "groundtruth.tum"};

// $TMPDIR if set, else /dev/shm (memory: the fuzzer writes files for every
// input) if there is one, else the system's temporary folder.
fs::path TempRoot() {
  std::error_code ec;
  if (std::getenv("TMPDIR") == nullptr && fs::is_directory("/dev/shm", ec)) return "/dev/shm";
  return fs::temp_directory_path();
}

// This process's folder, <root>/traverse_dataset_fuzzer.<pid>, made on first
// use and removed at exit (never destroyed before the exit handler runs). A
// crash skips the exit handler, so first the folders of processes that no
// longer run are removed.
const fs::path& Scratch() {
  static const fs::path* dir = [] {
    const std::string prefix = "traverse_dataset_fuzzer.";
    const fs::path root = TempRoot();
    std::error_code ec;
    std::vector<fs::path> stale;
    for (fs::directory_iterator it(root, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string entry = it->path().filename().string();
      const std::string pid = entry.substr(std::min(prefix.size(), entry.size()));
      if (entry.rfind(prefix, 0) == 0 && !pid.empty() && pid.find_first_not_of("0123456789") == std::string::npos &&
          !fs::exists("/proc/" + pid, ec)) {
        stale.push_back(it->path());
      }
    }
    for (const fs::path& s : stale) fs::remove_all(s, ec);
    auto* path = new fs::path(root / (prefix + std::to_string(getpid())));
    fs::remove_all(*path, ec);
    if (!fs::create_directory(*path, ec)) {
      std::fprintf(stderr, "cannot create %s: %s\n", path->c_str(), ec.message().c_str());
      std::abort();
    }
    std::atexit([] {
      std::error_code ignored;
      fs::remove_all(Scratch(), ignored);
    });
    return path;
  }();
  return *dir;
}

struct Section {
  std::string name;
  std::string_view body;
};

// Splits `text` at lines "==> NAME <==" (as `head` prints several files);
// the text before the first such line is the section `first`.
std::vector<Section> SplitSections(std::string_view text, const std::string& first) {
  std::vector<Section> out{{first, {}}};
  size_t body_start = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.size() >= 8 && line.substr(0, 4) == "==> " && line.substr(line.size() - 4) == " <==") {
      out.back().body = text.substr(body_start, pos - body_start);
      out.push_back({std::string(line.substr(4, line.size() - 8)), {}});
      body_start = end < text.size() ? end + 1 : text.size();
    }
    if (end == text.size()) break;
    pos = end + 1;
  }
  out.back().body = text.substr(body_start);
  return out;
}

void WriteFile(const fs::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) {
    std::perror(path.c_str());
    std::abort();
  }
}

template <typename Fn>
void Try(Fn fn) {
  try {
    fn();
  } catch (const traverse::Error&) {
    // The expected failure for inconsistent input.
  }
}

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
  std::error_code ec;
  for (const char* name : kFiles) fs::remove(dir / name, ec);
  fs::create_directories(dir / "gpr");

  const std::string_view text(reinterpret_cast<const char*>(data), size);
  for (const Section& s : SplitSections(text, "dataset.json")) {
    for (const char* name : kFiles) {
      if (s.name == name) WriteFile(dir / name, s.body);
    }
  }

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
