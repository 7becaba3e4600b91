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
#include "fuzz_files.h"

namespace {

namespace fs = std::filesystem;

constexpr size_t kMaxDataFiles = 4;

using traverse::fuzz::SafeName;
using traverse::fuzz::Section;
using traverse::fuzz::SplitSections;
using traverse::fuzz::WriteFile;

const fs::path& Scratch() { return traverse::fuzz::Scratch("pds3_image_fuzzer"); }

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
