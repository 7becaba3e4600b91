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

namespace {

namespace fs = std::filesystem;

constexpr const char* kTextFiles[] = {"calib.txt", "times.txt", "poses.txt"};

// $TMPDIR if set, else /dev/shm (memory: the fuzzer writes files for every
// input) if there is one, else the system's temporary folder.
fs::path TempRoot() {
  std::error_code ec;
  if (std::getenv("TMPDIR") == nullptr && fs::is_directory("/dev/shm", ec)) return "/dev/shm";
  return fs::temp_directory_path();
}

// This process's folder, <root>/traverse_kitti_fuzzer.<pid>, made on first
// use and removed at exit (never destroyed before the exit handler runs). A
// crash skips the exit handler, so first the folders of processes that no
// longer run are removed.
const fs::path& Scratch() {
  static const fs::path* dir = [] {
    const std::string prefix = "traverse_kitti_fuzzer.";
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
  std::error_code ec;
  for (const char* name : kTextFiles) fs::remove(dir / name, ec);

  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  for (const Section& s : SplitSections(text, "calib.txt")) {
    for (const char* name : kTextFiles) {
      if (s.name == name) WriteFile(dir / name, s.body);
    }
  }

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
