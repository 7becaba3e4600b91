// libFuzzer target for the pulseEKKO HD and DT1 parsers (io/gpr_dt1.h).
// Bad input must end in traverse::Error; anything else (a crash, a hang, a
// leak, undefined behaviour, another exception type) is a bug. What parses
// must also write back faithfully.
//
// The first byte says what the rest is:
//   0 (mod 3): HD text alone;
//   1: DT1 bytes after one more byte b, against a fixed header of 1 + (b & 63)
//      points per trace and as many traces as the length suggests for
//      2 bytes per point (4 if b & 128);
//   2: HD text, a NUL byte, then DT1 bytes.
//
//   dt1_fuzzer -max_len=8192 corpus_work/ fuzz/corpus/dt1_fuzzer/
#include <cstddef>
#include <cstdint>
#include <cmath>
#include <cstring>
#include <string>
#include <string_view>

#include "traverse/io/gpr_dt1.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace {

using traverse::GprHd;
using traverse::GprLine;

// Equal apart from the free-text lines and the date, which a write may
// reorder once (a date-like text line after the fields becomes the date).
bool SameExceptPreamble(GprLine a, const GprLine& b) {
  a.text_lines = b.text_lines;
  a.date = b.date;
  return a == b;
}

void CheckHd(std::string_view text) {
  GprHd hd;
  try {
    hd = traverse::ParseGprHd(text, "fuzz.HD");
  } catch (const traverse::Error&) {
    return;  // malformed header: the expected failure
  }
  // Writing normalises once; after that a write/read cycle is exact.
  const std::string once = traverse::FormatGprHd(hd);
  const GprHd again = traverse::ParseGprHd(once, "once.HD");
  TRV_CHECK_EQ(again.num_traces, hd.num_traces);
  TRV_CHECK(SameExceptPreamble(again.line, hd.line));
  const std::string twice = traverse::FormatGprHd(again);
  TRV_CHECK(traverse::FormatGprHd(traverse::ParseGprHd(twice, "twice.HD")) == twice);
}

// The DT1 written back parses to the same line, and reproduces the input
// bytes unless the input used the two encodings a write normalises: a
// bytes-per-point word of 0 and a trace number of -0.
void CheckDt1RoundTrip(const GprLine& line, const GprHd& hd, std::string_view input) {
  const std::string bytes = traverse::FormatDt1(line);  // must not throw for a parsed line
  TRV_CHECK_EQ(bytes.size(), input.size());
  GprHd hd2 = hd;
  hd2.line.sample_format = line.sample_format;
  const GprLine again = traverse::ParseDt1(bytes, hd2, "again.DT1", "fuzz.HD");
  TRV_CHECK(again.traces == line.traces);
  TRV_CHECK(again.sample_format == line.sample_format);
  const size_t record = 128 + static_cast<size_t>(line.points_per_trace) * traverse::BytesPerSample(line.sample_format);
  bool normalised = false;
  for (size_t i = 0; i < line.traces.size(); ++i) {
    float number, bpp;
    std::memcpy(&number, input.data() + i * record, 4);
    std::memcpy(&bpp, input.data() + i * record + 20, 4);
    normalised = normalised || bpp == 0.0f || (number == 0.0f && std::signbit(number));
  }
  if (!normalised) TRV_CHECK(bytes == input);
}

void CheckDt1(std::string_view rest) {
  if (rest.empty()) return;
  const auto b = static_cast<unsigned char>(rest[0]);
  const std::string_view dt1 = rest.substr(1);
  GprHd hd;
  hd.line.points_per_trace = 1 + (b & 63);
  hd.line.time_window_ns = 10.0;
  hd.line.time_zero_point = 1.0;
  hd.line.frequency_mhz = 250.0;
  hd.line.position_unit = (b & 64) != 0 ? traverse::GprPositionUnit::kFeet : traverse::GprPositionUnit::kMetres;
  const size_t record = 128 + static_cast<size_t>(hd.line.points_per_trace) * ((b & 128) != 0 ? 4 : 2);
  hd.num_traces = static_cast<int64_t>(dt1.size() / record > 0 ? dt1.size() / record : 1);
  GprLine line;
  try {
    line = traverse::ParseDt1(dt1, hd, "fuzz.DT1", "fuzz.HD");
  } catch (const traverse::Error&) {
    return;
  }
  TRV_CHECK_EQ(line.num_traces(), hd.num_traces);
  CheckDt1RoundTrip(line, hd, dt1);
}

void CheckLine(std::string_view rest) {
  const size_t nul = rest.find('\0');
  if (nul == std::string_view::npos) return CheckHd(rest);
  const std::string_view hd_text = rest.substr(0, nul), dt1 = rest.substr(nul + 1);
  GprLine line;
  try {
    line = traverse::ParseGprLine(hd_text, dt1, "fuzz.HD", "fuzz.DT1");
  } catch (const traverse::Error&) {
    return;
  }
  const GprLine again = traverse::ParseGprLine(traverse::FormatGprHd(line), traverse::FormatDt1(line), "again.HD",
                                               "again.DT1");
  TRV_CHECK(SameExceptPreamble(again, line));
  CheckDt1RoundTrip(line, traverse::ParseGprHd(hd_text, "fuzz.HD"), dt1);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string_view rest(reinterpret_cast<const char*>(data) + 1, size - 1);
  switch (data[0] % 3) {
    case 0:
      CheckHd(rest);
      break;
    case 1:
      CheckDt1(rest);
      break;
    default:
      CheckLine(rest);
      break;
  }
  return 0;
}
