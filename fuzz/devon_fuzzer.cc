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
#include "fuzz_files.h"

namespace {

namespace fs = std::filesystem;

constexpr size_t kMaxFiles = 16;

using traverse::fuzz::SafeName;
using traverse::fuzz::Section;
using traverse::fuzz::SplitSections;
using traverse::fuzz::Try;
using traverse::fuzz::WriteFile;

const fs::path& Scratch() { return traverse::fuzz::Scratch("devon_fuzzer"); }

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
