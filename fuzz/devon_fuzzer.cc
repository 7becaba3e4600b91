// libFuzzer target for the Devon Island readers (io/devon.h): calibration.json,
// the match files and the sequence folder with its PGM headers. Bad input must
// end in traverse::Error; anything else (a crash, a hang, a leak, undefined
// behaviour, another exception type) is a bug.
//
// An input without "==> NAME <==" lines is one file, read both as a
// calibration and as a match file. An input with them is a sequence folder:
// each such line starts the file NAME (calibration.json, images/NAME or
// matches/NAME, NAME of at most 40 letters, digits, '.', '_' and '-'; at most
// 16 files; other names are ignored; text before the first line is ignored),
// and the folder is read with ReadDevonSequence. The files live in a folder
// of this process's own (under $TMPDIR, else /dev/shm), rewritten for every
// input and removed at exit.
//
//   devon_fuzzer -max_len=8192 corpus_work/ fuzz/corpus/devon_fuzzer/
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

#include "traverse/io/devon.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace {

namespace fs = std::filesystem;

constexpr size_t kMaxFiles = 16;

// $TMPDIR if set, else /dev/shm (memory: the fuzzer writes files for every
// input) if there is one, else the system's temporary folder.
fs::path TempRoot() {
  std::error_code ec;
  if (std::getenv("TMPDIR") == nullptr && fs::is_directory("/dev/shm", ec)) return "/dev/shm";
  return fs::temp_directory_path();
}

// This process's folder, <root>/traverse_devon_fuzzer.<pid>, made on first
// use and removed at exit (never destroyed before the exit handler runs). A
// crash skips the exit handler, so first the folders of processes that no
// longer run are removed.
const fs::path& Scratch() {
  static const fs::path* dir = [] {
    const std::string prefix = "traverse_devon_fuzzer.";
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

// A plain file name: 1 to 40 of [A-Za-z0-9._-], not "." or "..".
bool SafeName(std::string_view name) {
  if (name.empty() || name.size() > 40 || name == "." || name == "..") return false;
  for (const char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

template <typename Fn>
void Try(Fn fn) {
  try {
    fn();
  } catch (const traverse::Error&) {
    // The expected failure for malformed input.
  }
}

void CheckCalibration(const traverse::DevonCalibration& c) {
  TRV_CHECK(std::isfinite(c.baseline_m) && c.baseline_m > 0.0);
  TRV_CHECK(std::isfinite(c.focal_px) && c.focal_px > 0.0);
  TRV_CHECK(std::isfinite(c.cu_px) && std::isfinite(c.cv_px));
  TRV_CHECK(c.width > 0 && c.height > 0);
  // A calibration that was accepted makes its cameras.
  (void)c.LeftCamera();
  (void)c.ToRectifiedStereo();
}

void CheckMatches(const std::vector<traverse::MatchQuad>& matches) {
  TRV_CHECK(!matches.empty());
  for (const traverse::MatchQuad& m : matches) {
    for (const double v : {m.u_left1, m.v_left1, m.u_right1, m.v_right1, m.u_left2, m.v_left2, m.u_right2,
                           m.v_right2}) {
      TRV_CHECK(std::isfinite(v));
    }
  }
}

void ReadOneFile(std::string_view text) {
  const fs::path file = Scratch() / "input";
  WriteFile(file, text);
  Try([&] { CheckCalibration(traverse::ReadDevonCalibration(file)); });
  Try([&] { CheckMatches(traverse::ReadDevonMatches(file)); });
}

void ReadFolder(const std::vector<Section>& sections) {
  const fs::path dir = Scratch() / "sequence";
  // The previous input's files go; the folders stay (cheaper than rebuilding them).
  static std::vector<fs::path> written;
  std::error_code ec;
  for (const fs::path& f : written) fs::remove(f, ec);
  written.clear();
  fs::create_directories(dir / "images");
  fs::create_directories(dir / "matches");
  size_t files = 0;
  for (size_t i = 1; i < sections.size() && files < kMaxFiles; ++i) {
    const std::string& name = sections[i].name;
    fs::path path;
    if (name == "calibration.json") {
      path = dir / name;
    } else if (name.starts_with("images/") && SafeName(std::string_view(name).substr(7))) {
      path = dir / name;
    } else if (name.starts_with("matches/") && SafeName(std::string_view(name).substr(8))) {
      path = dir / name;
    } else {
      continue;
    }
    WriteFile(path, sections[i].body);
    written.push_back(path);
    ++files;
  }

  traverse::DevonSequence seq;
  try {
    seq = traverse::ReadDevonSequence(dir);
  } catch (const traverse::Error&) {
    return;
  }
  CheckCalibration(seq.calibration);
  TRV_CHECK_GE(seq.frames.size(), size_t{2});
  TRV_CHECK_EQ(seq.steps.size() + 1, seq.frames.size());
  for (size_t k = 0; k < seq.steps.size(); ++k) {
    TRV_CHECK_EQ(seq.steps[k].from_id, seq.frames[k].id);
    TRV_CHECK_EQ(seq.steps[k].to_id, seq.frames[k + 1].id);
    CheckMatches(seq.steps[k].matches);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);  // reader warnings would only slow the fuzzer down
  (void)Scratch();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const std::vector<Section> sections = SplitSections(text, "");
  if (sections.size() == 1) {
    ReadOneFile(text);
  } else {
    ReadFolder(sections);
  }
  return 0;
}
