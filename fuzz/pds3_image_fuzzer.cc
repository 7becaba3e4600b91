// libFuzzer target for the PDS3 image reader (io/pds3.h, ReadPds3Image) on
// attached and detached labels: absurd LINES / LINE_SAMPLES / BANDS /
// SAMPLE_BITS, prefix and suffix bytes, pointers past the end of the data.
// Bad input must end in traverse::Error; anything else (a crash, a hang, a
// leak, undefined behaviour, another exception type) is a bug.
//
// The input is the file p.IMG, whose label is read. Lines "==> NAME <=="
// split it: what precedes the first is p.IMG and each such line starts a
// file NAME next to it (at most 40 of [A-Za-z0-9._-]; up to 4 files), the
// data file of a detached label. The files live in a folder of this
// process's own (under $TMPDIR, else /dev/shm), rewritten for every input
// and removed at exit.
//
//   pds3_image_fuzzer -max_len=65536 corpus_work/ fuzz/corpus/pds3_image_fuzzer/
#include <unistd.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "traverse/io/pds3.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace {

namespace fs = std::filesystem;

constexpr size_t kMaxDataFiles = 4;

// $TMPDIR if set, else /dev/shm (memory: the fuzzer writes files for every
// input) if there is one, else the system's temporary folder.
fs::path TempRoot() {
  std::error_code ec;
  if (std::getenv("TMPDIR") == nullptr && fs::is_directory("/dev/shm", ec)) return "/dev/shm";
  return fs::temp_directory_path();
}

// This process's folder, <root>/traverse_pds3_image_fuzzer.<pid>, made on first
// use and removed at exit (never destroyed before the exit handler runs). A
// crash skips the exit handler, so first the folders of processes that no
// longer run are removed.
const fs::path& Scratch() {
  static const fs::path* dir = [] {
    const std::string prefix = "traverse_pds3_image_fuzzer.";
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

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  (void)Scratch();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::path dir = Scratch() / "product";
  // The previous input's files go; the folder stays (cheaper than rebuilding it).
  static std::vector<fs::path> written;
  std::error_code ec;
  for (const fs::path& f : written) fs::remove(f, ec);
  written.clear();
  fs::create_directories(dir);

  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const std::vector<Section> sections = SplitSections(text, "p.IMG");
  written.push_back(dir / "p.IMG");
  WriteFile(written.back(), sections[0].body);
  for (size_t i = 1; i < sections.size() && i <= kMaxDataFiles; ++i) {
    if (SafeName(sections[i].name) && sections[i].name != "p.IMG") {
      written.push_back(dir / sections[i].name);
      WriteFile(written.back(), sections[i].body);
    }
  }

  // The label parsed from memory first: Pds3Label::Read fills a buffer of
  // kPds3MaxLabelBytes for every file, which would dominate the run time.
  // Only products that read also go through the file-reading overload.
  const fs::path label_path = dir / "p.IMG";
  traverse::Pds3Image image;
  traverse::Pds3Label label;
  try {
    label = traverse::Pds3Label::Parse(sections[0].body, label_path);
    image = traverse::ReadPds3Image(label);
  } catch (const traverse::Error&) {
    return 0;  // malformed label or short data: the expected failure
  }
  // What was read is what the label describes, and every pixel is readable.
  TRV_CHECK_EQ(image.pixels.rows, label.GetInt("IMAGE/LINES"));
  TRV_CHECK_EQ(image.pixels.cols, label.GetInt("IMAGE/LINE_SAMPLES"));
  TRV_CHECK_EQ(image.pixels.channels(), 1);
  TRV_CHECK_EQ(static_cast<int>(image.pixels.elemSize() * 8), image.sample_bits);
  TRV_CHECK(image.pixels.isContinuous());
  const traverse::Pds3Image again = traverse::ReadPds3Image(label_path);
  TRV_CHECK(again.pixels.size == image.pixels.size && again.pixels.type() == image.pixels.type());
  TRV_CHECK(std::equal(image.pixels.datastart, image.pixels.dataend, again.pixels.datastart));
  uint64_t sum = 0;
  const uint8_t* bytes = image.pixels.ptr();
  for (size_t i = 0; i < image.pixels.total() * image.pixels.elemSize(); ++i) sum += bytes[i];
  volatile uint64_t sink = sum;
  (void)sink;
  return 0;
}
