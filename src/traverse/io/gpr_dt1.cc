#include "traverse/io/gpr_dt1.h"

#include <fmt/format.h>

#include <array>
#include <cctype>
#include <cmath>
#include <cstring>
#include <limits>

#include "traverse/util/atomic_file.h"
#include "traverse/util/error.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

// --- DT1 byte layout (docs/formats/gpr.md) ---------------------------------
constexpr size_t kTraceHeaderBytes = 128;
constexpr size_t kCommentOffset = 100;
constexpr size_t kCommentBytes = 28;
// Byte offsets of the header words (word k starts at 4 (k - 1)).
constexpr size_t kOffTraceNumber = 0;    // word 1
constexpr size_t kOffPosition = 4;       // word 2
constexpr size_t kOffPoints = 8;         // word 3
constexpr size_t kOffTopography = 12;    // word 4
constexpr size_t kOffWord5 = 16;         // word 5 (not used)
constexpr size_t kOffBytesPerPoint = 20;  // word 6
constexpr size_t kOffTimeWindow = 24;    // word 7
constexpr size_t kOffStacks = 28;        // word 8
constexpr size_t kOffGps = 32;           // words 9-14: 3 × float64
constexpr size_t kOffReceiver = 56;      // words 15-17
constexpr size_t kOffTransmitter = 68;   // words 18-20
constexpr size_t kOffTimeZeroAdjust = 80;  // word 21
constexpr size_t kOffZeroFlag = 84;      // word 22
constexpr size_t kOffWord23 = 88;        // word 23 (not used)
constexpr size_t kOffTimeOfDay = 92;     // word 24
constexpr size_t kOffCommentFlag = 96;   // word 25

// Limits that keep every size computation far from overflow; real lines are
// orders of magnitude smaller (pulseEKKO: at most 65 536 points per trace).
constexpr int64_t kMaxTraces = int64_t{1} << 26;
constexpr int64_t kMaxPoints = int64_t{1} << 20;
constexpr double kMaxTraceNumber = 2147483647.0;

constexpr std::string_view kMagicLine = "1234";
// pE PRO pads keys to this many columns before "= ".
constexpr int kKeyColumns = 19;

uint32_t LoadU32(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return uint32_t{u[0]} | (uint32_t{u[1]} << 8) | (uint32_t{u[2]} << 16) | (uint32_t{u[3]} << 24);
}
uint64_t LoadU64(const char* p) { return uint64_t{LoadU32(p)} | (uint64_t{LoadU32(p + 4)} << 32); }
float LoadF32(const char* p) {
  const uint32_t u = LoadU32(p);
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}
double LoadF64(const char* p) {
  const uint64_t u = LoadU64(p);
  double d;
  std::memcpy(&d, &u, sizeof d);
  return d;
}
int16_t LoadI16(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return static_cast<int16_t>(static_cast<uint16_t>(u[0] | (u[1] << 8)));
}

void StoreU32(char* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}
void StoreF32(char* p, float f) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  StoreU32(p, u);
}
void StoreF64(char* p, double d) {
  uint64_t u;
  std::memcpy(&u, &d, sizeof u);
  StoreU32(p, static_cast<uint32_t>(u & 0xFFFFFFFFu));
  StoreU32(p + 4, static_cast<uint32_t>(u >> 32));
}
void StoreI16(char* p, int16_t v) {
  const auto u = static_cast<uint16_t>(v);
  p[0] = static_cast<char>(u & 0xFF);
  p[1] = static_cast<char>(u >> 8);
}

// --- HD text ------------------------------------------------------------

// Lines end at LF, CR LF, a run of CRs followed by LF (pE PRO writes CR CR LF)
// or a lone run of CRs (classic Mac). Returns the lines without their ends.
std::vector<std::string_view> SplitHdLines(std::string_view text) {
  std::vector<std::string_view> lines;
  size_t start = 0, i = 0;
  while (i < text.size()) {
    const char c = text[i];
    if (c == '\n') {
      lines.push_back(text.substr(start, i - start));
      start = ++i;
    } else if (c == '\r') {
      lines.push_back(text.substr(start, i - start));
      while (i < text.size() && text[i] == '\r') ++i;
      if (i < text.size() && text[i] == '\n') ++i;
      start = i;
    } else {
      ++i;
    }
  }
  if (start < text.size()) lines.push_back(text.substr(start));
  return lines;
}

// Upper case with runs of blanks collapsed to one space: keys compare this way.
std::string NormalizeKey(std::string_view key) {
  std::string out;
  bool blank = false;
  for (const char c : Trim(key)) {
    if (c == ' ' || c == '\t') {
      blank = true;
      continue;
    }
    if (blank && !out.empty()) out += ' ';
    blank = false;
    out += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  }
  return out;
}

bool EqualsIgnoreCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i]))) return false;
  }
  return true;
}

// "2017-04-10", "10/06/2011", "12/10/2000", "2019-Jan-05", "10.04.2017".
bool LooksLikeDate(std::string_view s) {
  auto is_sep = [](char c) { return c == '-' || c == '/' || c == '.'; };
  size_t i = 0;
  auto run = [&](auto pred) {
    const size_t b = i;
    while (i < s.size() && pred(static_cast<unsigned char>(s[i]))) ++i;
    return i - b;
  };
  auto digit = [](unsigned char c) { return std::isdigit(c) != 0; };
  auto alpha = [](unsigned char c) { return std::isalpha(c) != 0; };
  const size_t d1 = run(digit);
  if (d1 < 1 || d1 > 4 || i >= s.size() || !is_sep(s[i])) return false;
  ++i;
  const size_t b = i;
  const size_t d2 = run(digit);
  if (d2 == 0) {
    i = b;
    if (run(alpha) != 3) return false;
  } else if (d2 > 2) {
    return false;
  }
  if (i >= s.size() || !is_sep(s[i])) return false;
  ++i;
  const size_t d3 = run(digit);
  return d3 >= 1 && d3 <= 4 && i == s.size() && (d1 == 4 || d3 == 4);
}

enum class HdKey {
  kTraces,
  kPoints,
  kTimeZero,
  kTimeWindow,
  kStart,
  kFinal,
  kStep,
  kUnits,
  kFrequency,
  kSeparation,
  kPulser,
  kStacks,
  kSurveyMode,
  kStackingType,
  kCount
};

struct HdKeyInfo {
  HdKey key;
  const char* name;  // as pulseEKKO writes it
  bool required;
  const char* value_hint;
};

// In pE PRO's order, which FormatGprHd follows.
constexpr std::array<HdKeyInfo, static_cast<size_t>(HdKey::kCount)> kHdKeys = {{
    {HdKey::kTraces, "NUMBER OF TRACES", true, "<count>"},
    {HdKey::kPoints, "NUMBER OF PTS/TRC", true, "<count>"},
    {HdKey::kTimeZero, "TIMEZERO AT POINT", true, "<point>"},
    {HdKey::kTimeWindow, "TOTAL TIME WINDOW", true, "<ns>"},
    {HdKey::kStart, "STARTING POSITION", true, "<position>"},
    {HdKey::kFinal, "FINAL POSITION", true, "<position>"},
    {HdKey::kStep, "STEP SIZE USED", true, "<step>"},
    {HdKey::kUnits, "POSITION UNITS", true, "m|ft"},
    {HdKey::kFrequency, "NOMINAL FREQUENCY", true, "<MHz>"},
    {HdKey::kSeparation, "ANTENNA SEPARATION", false, "<distance>"},
    {HdKey::kPulser, "PULSER VOLTAGE (V)", false, "<V>"},
    {HdKey::kStacks, "NUMBER OF STACKS", false, "<count>"},
    {HdKey::kSurveyMode, "SURVEY MODE", false, "<mode>"},
    {HdKey::kStackingType, "STACKING TYPE", false, "<text>"},
}};

const HdKeyInfo* FindHdKey(std::string_view normalized) {
  for (const HdKeyInfo& k : kHdKeys) {
    if (normalized == k.name) return &k;
  }
  return nullptr;
}

// A number optionally followed by `unit` ("250 MHz", "400V").
std::string_view StripUnit(std::string_view value, std::string_view unit) {
  value = Trim(value);
  if (value.size() > unit.size() && EqualsIgnoreCase(value.substr(value.size() - unit.size()), unit)) {
    const std::string_view number = Trim(value.substr(0, value.size() - unit.size()));
    if (!number.empty() && (std::isdigit(static_cast<unsigned char>(number.back())) || number.back() == '.')) {
      return number;
    }
  }
  return value;
}

std::optional<GprPositionUnit> ParsePositionUnit(std::string_view s) {
  s = Trim(s);
  for (const char* m : {"m", "metre", "metres", "meter", "meters"}) {
    if (EqualsIgnoreCase(s, m)) return GprPositionUnit::kMetres;
  }
  for (const char* f : {"ft", "foot", "feet"}) {
    if (EqualsIgnoreCase(s, f)) return GprPositionUnit::kFeet;
  }
  return std::nullopt;
}

// `value` (in file units, a multiple `k` of metres) formatted with pE PRO's
// `decimals` if that reproduces `value_m` exactly on reading, else with the
// shortest digits that do.
std::string FormatLossless(double value_m, double k, int decimals) {
  const double in_units = value_m / k;
  const std::string fixed = fmt::format("{:.{}f}", in_units, decimals);
  if (ParseDouble(fixed, "", 0, "") * k == value_m) return fixed;
  // The reader computes parsed × k; find the double that gives value_m back
  // (the division above is within a few ulps of it).
  double candidate = in_units;
  for (int step = 0; step < 4; ++step) candidate = std::nextafter(candidate, -std::numeric_limits<double>::infinity());
  for (int step = 0; step < 9; ++step) {
    if (candidate * k == value_m) return fmt::format("{}", candidate);
    candidate = std::nextafter(candidate, std::numeric_limits<double>::infinity());
  }
  return fmt::format("{}", in_units);
}

std::string FormatCount(double v) {
  if (std::floor(v) == v && std::abs(v) < 1e15) return fmt::format("{}", static_cast<int64_t>(v));
  return fmt::format("{}", v);
}

std::string TraceField(int64_t index, std::string_view field) { return fmt::format("trace {}: {}", index + 1, field); }

bool HasLineBreak(std::string_view s) { return s.find_first_of("\r\n") != std::string_view::npos; }

}  // namespace

double MetresPerUnit(GprPositionUnit unit) { return unit == GprPositionUnit::kFeet ? 0.3048 : 1.0; }

std::string_view GprPositionUnitName(GprPositionUnit unit) { return unit == GprPositionUnit::kFeet ? "ft" : "m"; }

int BytesPerSample(Dt1SampleFormat format) { return format == Dt1SampleFormat::kFloat32 ? 4 : 2; }

GprHd ParseGprHd(std::string_view text, const std::string& hd_name) {
  GprHd hd;
  GprLine& line = hd.line;
  std::array<int, static_cast<size_t>(HdKey::kCount)> seen_at{};  // line number, 0 = absent
  std::array<std::string_view, static_cast<size_t>(HdKey::kCount)> values{};
  const std::vector<std::string_view> lines = SplitHdLines(text);

  bool first_nonblank = true;
  bool in_preamble = true;  // before the first KEY = value line
  int date_text_index = -1;  // the preamble line taken as the date, as an index into text_lines
  for (size_t i = 0; i < lines.size(); ++i) {
    const int line_number = static_cast<int>(i) + 1;
    const std::string_view trimmed = Trim(lines[i]);
    if (trimmed.empty()) continue;
    const bool was_first = first_nonblank;
    first_nonblank = false;
    const size_t eq = trimmed.find('=');
    if (eq == std::string_view::npos) {
      if (was_first && trimmed == kMagicLine) continue;
      // The date is the last date-like line before the fields (pE PRO writes
      // it just before them); other lines are free text.
      if (in_preamble && LooksLikeDate(trimmed)) date_text_index = static_cast<int>(line.text_lines.size());
      line.text_lines.emplace_back(trimmed);
      continue;
    }
    in_preamble = false;
    const std::string_view raw_key = Trim(trimmed.substr(0, eq));
    const std::string_view value = Trim(trimmed.substr(eq + 1));
    if (raw_key.empty()) throw Error(hd_name, line_number, "key", "a name before '=', got '" + std::string(trimmed) + "'");
    const HdKeyInfo* key = FindHdKey(NormalizeKey(raw_key));
    if (key == nullptr) {
      line.extra_fields.emplace_back(std::string(raw_key), std::string(value));
      continue;
    }
    const auto k = static_cast<size_t>(key->key);
    if (seen_at[k] != 0) {
      throw Error(hd_name, line_number, key->name,
                  fmt::format("one '{}' line, already given on line {}", key->name, seen_at[k]));
    }
    seen_at[k] = line_number;
    values[k] = value;
  }
  if (date_text_index >= 0) {
    line.date = line.text_lines[static_cast<size_t>(date_text_index)];
    line.text_lines.erase(line.text_lines.begin() + date_text_index);
  }

  for (const HdKeyInfo& key : kHdKeys) {
    if (key.required && seen_at[static_cast<size_t>(key.key)] == 0) {
      throw Error(hd_name, key.name, fmt::format("a line '{} = {}'", key.name, key.value_hint));
    }
  }
  auto at = [&](HdKey key) { return seen_at[static_cast<size_t>(key)]; };
  auto text_of = [&](HdKey key) { return values[static_cast<size_t>(key)]; };
  auto name_of = [](HdKey key) { return std::string(kHdKeys[static_cast<size_t>(key)].name); };
  auto number = [&](HdKey key) { return ParseDouble(text_of(key), hd_name, at(key), name_of(key)); };
  auto integer = [&](HdKey key) { return ParseInt(text_of(key), hd_name, at(key), name_of(key)); };
  auto fail = [&](HdKey key, const std::string& expectation) {
    throw Error(hd_name, at(key), name_of(key), expectation);
  };

  hd.num_traces = integer(HdKey::kTraces);
  if (hd.num_traces < 1 || hd.num_traces > kMaxTraces) {
    fail(HdKey::kTraces, fmt::format("a trace count in [1, {}], got {}", kMaxTraces, hd.num_traces));
  }
  const int64_t points = integer(HdKey::kPoints);
  if (points < 1 || points > kMaxPoints) {
    fail(HdKey::kPoints, fmt::format("a number of points in [1, {}], got {}", kMaxPoints, points));
  }
  line.points_per_trace = static_cast<int>(points);
  line.time_zero_point = number(HdKey::kTimeZero);
  if (line.time_zero_point < 0.0 || line.time_zero_point > static_cast<double>(points)) {
    fail(HdKey::kTimeZero, fmt::format("a point number in [0, {}] (NUMBER OF PTS/TRC), got {}", points,
                                       line.time_zero_point));
  }
  line.time_window_ns = number(HdKey::kTimeWindow);
  if (line.time_window_ns <= 0.0) {
    fail(HdKey::kTimeWindow, fmt::format("a positive time window in ns, got {}", line.time_window_ns));
  }
  const std::optional<GprPositionUnit> unit = ParsePositionUnit(text_of(HdKey::kUnits));
  if (!unit) fail(HdKey::kUnits, fmt::format("m or ft, got '{}'", text_of(HdKey::kUnits)));
  line.position_unit = *unit;
  const double k = MetresPerUnit(*unit);
  line.start_position_m = number(HdKey::kStart) * k;
  line.final_position_m = number(HdKey::kFinal) * k;
  line.step_m = number(HdKey::kStep) * k;
  line.frequency_mhz = ParseDouble(StripUnit(text_of(HdKey::kFrequency), "MHz"), hd_name, at(HdKey::kFrequency),
                                   name_of(HdKey::kFrequency));
  if (line.frequency_mhz <= 0.0) {
    fail(HdKey::kFrequency, fmt::format("a positive frequency in MHz, got {}", line.frequency_mhz));
  }
  if (at(HdKey::kSeparation) != 0) {
    const double separation = number(HdKey::kSeparation);
    if (separation < 0.0) fail(HdKey::kSeparation, fmt::format("a distance >= 0, got {}", separation));
    line.antenna_separation_m = separation * k;
  }
  if (at(HdKey::kPulser) != 0) {
    const double volts = ParseDouble(StripUnit(text_of(HdKey::kPulser), "V"), hd_name, at(HdKey::kPulser),
                                     name_of(HdKey::kPulser));
    if (volts < 0.0) fail(HdKey::kPulser, fmt::format("a voltage >= 0, got {}", volts));
    line.pulser_voltage_v = volts;
  }
  if (at(HdKey::kStacks) != 0) {
    const int64_t stacks = integer(HdKey::kStacks);
    if (stacks < 1 || stacks > 1000000) fail(HdKey::kStacks, fmt::format("a stack count in [1, 1000000], got {}", stacks));
    line.stacks = static_cast<int>(stacks);
  }
  if (at(HdKey::kSurveyMode) != 0) line.survey_mode = std::string(text_of(HdKey::kSurveyMode));
  if (at(HdKey::kStackingType) != 0) line.stacking_type = std::string(text_of(HdKey::kStackingType));
  return hd;
}

GprLine ParseDt1(std::string_view bytes, const GprHd& hd, const std::string& dt1_name, const std::string& hd_name) {
  GprLine line = hd.line;
  line.traces.clear();
  const int64_t n = hd.num_traces;
  const int64_t points = line.points_per_trace;
  const uint64_t size = bytes.size();
  auto record_bytes = [&](int bytes_per_point) {
    return static_cast<uint64_t>(kTraceHeaderBytes) + static_cast<uint64_t>(points) * bytes_per_point;
  };
  auto size_error = [&](int bytes_per_point) {
    const uint64_t record = record_bytes(bytes_per_point);
    const uint64_t expected = static_cast<uint64_t>(n) * record;
    std::string where;
    if (size < expected) {
      where = fmt::format(": it ends inside trace {}", size / record + 1);
    } else if (size % record == 0) {
      where = fmt::format(": it holds {} traces", size / record);
    }
    return Error(dt1_name, "file size",
                 fmt::format("{} bytes = {} traces × (128 + {} points × {} bytes) as in {}, got {} bytes{}", expected, n,
                             points, bytes_per_point, hd_name, size, where));
  };

  // Bytes per point from the first trace's word 6; 0 (written by some old
  // software) means "take it from the file length".
  if (size < kTraceHeaderBytes) throw size_error(2);
  const float first_bpp = LoadF32(bytes.data() + kOffBytesPerPoint);
  int bytes_per_point = 0;
  if (first_bpp == 2.0f || first_bpp == 4.0f) {
    bytes_per_point = static_cast<int>(first_bpp);
  } else if (first_bpp == 0.0f) {
    for (const int candidate : {2, 4}) {
      if (static_cast<uint64_t>(n) * record_bytes(candidate) == size) bytes_per_point = candidate;
    }
    if (bytes_per_point == 0) throw size_error(2);
  } else {
    throw Error(dt1_name, TraceField(0, "bytes per point"), fmt::format("2 or 4, got {}", first_bpp));
  }
  const uint64_t record = record_bytes(bytes_per_point);
  if (static_cast<uint64_t>(n) * record != size) throw size_error(bytes_per_point);
  line.sample_format = bytes_per_point == 4 ? Dt1SampleFormat::kFloat32 : Dt1SampleFormat::kInt16;
  const double k = MetresPerUnit(line.position_unit);

  line.traces.resize(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    const char* h = bytes.data() + static_cast<size_t>(i) * record;
    auto word = [&](size_t offset, std::string_view field) {
      const float v = LoadF32(h + offset);
      if (!std::isfinite(v)) throw Error(dt1_name, TraceField(i, field), fmt::format("a finite number, got {}", v));
      return static_cast<double>(v);
    };
    auto word64 = [&](size_t offset, std::string_view field) {
      const double v = LoadF64(h + offset);
      if (!std::isfinite(v)) throw Error(dt1_name, TraceField(i, field), fmt::format("a finite number, got {}", v));
      return v;
    };
    GprTrace& trace = line.traces[static_cast<size_t>(i)];
    Dt1TraceHeader& th = trace.header;
    const double number = word(kOffTraceNumber, "trace number");
    if (number < 0.0 || number > kMaxTraceNumber || std::floor(number) != number) {
      throw Error(dt1_name, TraceField(i, "trace number"), fmt::format("a whole number >= 0, got {}", number));
    }
    th.trace_number = static_cast<int64_t>(number);
    th.position_m = word(kOffPosition, "position") * k;
    const double trace_points = word(kOffPoints, "number of points");
    if (trace_points != static_cast<double>(points)) {
      throw Error(dt1_name, TraceField(i, "number of points"),
                  fmt::format("{} as in {}, got {}", points, hd_name, trace_points));
    }
    th.topography_m = word(kOffTopography, "topography") * k;
    th.word5_bits = LoadU32(h + kOffWord5);
    const float bpp = LoadF32(h + kOffBytesPerPoint);
    if (!(bpp == static_cast<float>(bytes_per_point) || (first_bpp == 0.0f && bpp == 0.0f))) {
      throw Error(dt1_name, TraceField(i, "bytes per point"),
                  first_bpp == 0.0f ? fmt::format("0 or {} (from the file size), got {}", bytes_per_point, bpp)
                                    : fmt::format("{} as in trace 1, got {}", bytes_per_point, bpp));
    }
    th.time_window_ns = word(kOffTimeWindow, "time window");
    th.stacks = word(kOffStacks, "stacks");
    th.gps = Eigen::Vector3d(word64(kOffGps, "GPS x"), word64(kOffGps + 8, "GPS y"), word64(kOffGps + 16, "GPS z"));
    th.receiver_m = k * Eigen::Vector3d(word(kOffReceiver, "receiver x"), word(kOffReceiver + 4, "receiver y"),
                                        word(kOffReceiver + 8, "receiver z"));
    th.transmitter_m = k * Eigen::Vector3d(word(kOffTransmitter, "transmitter x"),
                                           word(kOffTransmitter + 4, "transmitter y"),
                                           word(kOffTransmitter + 8, "transmitter z"));
    th.time_zero_adjustment = word(kOffTimeZeroAdjust, "time zero adjustment");
    th.zero_flag = word(kOffZeroFlag, "zero flag");
    th.word23_bits = LoadU32(h + kOffWord23);
    th.time_of_day_s = word(kOffTimeOfDay, "time of day");
    th.comment_flag = word(kOffCommentFlag, "comment flag");
    std::string_view comment(h + kCommentOffset, kCommentBytes);
    while (!comment.empty() && comment.back() == '\0') comment.remove_suffix(1);
    th.comment = std::string(comment);

    trace.samples.resize(static_cast<size_t>(points));
    const char* s = h + kTraceHeaderBytes;
    if (bytes_per_point == 2) {
      for (int64_t j = 0; j < points; ++j) trace.samples[static_cast<size_t>(j)] = LoadI16(s + 2 * j);
    } else {
      for (int64_t j = 0; j < points; ++j) {
        const float v = LoadF32(s + 4 * j);
        if (!std::isfinite(v)) {
          throw Error(dt1_name, TraceField(i, fmt::format("sample {}", j + 1)), fmt::format("a finite number, got {}", v));
        }
        trace.samples[static_cast<size_t>(j)] = v;
      }
    }
  }
  return line;
}

GprLine ParseGprLine(std::string_view hd_text, std::string_view dt1_bytes, const std::string& hd_name,
                     const std::string& dt1_name) {
  const GprHd hd = ParseGprHd(hd_text, hd_name);
  return ParseDt1(dt1_bytes, hd, dt1_name, std::filesystem::path(hd_name).filename().string());
}

GprLine ReadGprLine(const std::filesystem::path& hd_or_dt1_path) {
  const std::string ext = hd_or_dt1_path.extension().string();
  const bool is_hd = EqualsIgnoreCase(ext, ".hd");
  const bool is_dt1 = EqualsIgnoreCase(ext, ".dt1");
  if (!is_hd && !is_dt1) throw Error(hd_or_dt1_path.string(), "", "a pulseEKKO .HD or .DT1 file");
  const bool upper = std::isupper(static_cast<unsigned char>(ext[1])) != 0;  // ext is ".hd" or ".dt1", any case
  const std::string other_upper = is_hd ? ".DT1" : ".HD";
  const std::string other_lower = is_hd ? ".dt1" : ".hd";
  std::filesystem::path other = hd_or_dt1_path;
  other.replace_extension(upper ? other_upper : other_lower);
  if (!std::filesystem::exists(other)) {
    std::filesystem::path alt = hd_or_dt1_path;
    alt.replace_extension(upper ? other_lower : other_upper);
    if (std::filesystem::exists(alt)) other = alt;
  }
  const std::filesystem::path hd_path = is_hd ? hd_or_dt1_path : other;
  const std::filesystem::path dt1_path = is_hd ? other : hd_or_dt1_path;
  if (!std::filesystem::exists(other)) {
    throw Error(other.string(), "", fmt::format("the {} file of {}", is_hd ? "DT1" : "HD", hd_or_dt1_path.string()));
  }
  const GprHd hd = ParseGprHd(ReadFileBytes(hd_path), hd_path.string());
  return ParseDt1(ReadFileBytes(dt1_path), hd, dt1_path.string(), hd_path.filename().string());
}

void CheckGprLine(const GprLine& line, const std::string& name) {
  auto fail = [&](const std::string& field, const std::string& expectation) { throw Error(name, field, expectation); };
  auto finite = [&](double v, const std::string& field) {
    if (!std::isfinite(v)) fail(field, fmt::format("a finite number, got {}", v));
  };
  if (line.traces.empty()) fail("NUMBER OF TRACES", "at least one trace");
  if (line.num_traces() > kMaxTraces) fail("NUMBER OF TRACES", fmt::format("at most {} traces", kMaxTraces));
  if (line.points_per_trace < 1 || line.points_per_trace > kMaxPoints) {
    fail("NUMBER OF PTS/TRC", fmt::format("a number of points in [1, {}], got {}", kMaxPoints, line.points_per_trace));
  }
  finite(line.time_zero_point, "TIMEZERO AT POINT");
  if (line.time_zero_point < 0.0 || line.time_zero_point > line.points_per_trace) {
    fail("TIMEZERO AT POINT", fmt::format("a point number in [0, {}], got {}", line.points_per_trace, line.time_zero_point));
  }
  finite(line.time_window_ns, "TOTAL TIME WINDOW");
  if (line.time_window_ns <= 0.0) fail("TOTAL TIME WINDOW", fmt::format("a positive time window in ns, got {}", line.time_window_ns));
  finite(line.start_position_m, "STARTING POSITION");
  finite(line.final_position_m, "FINAL POSITION");
  finite(line.step_m, "STEP SIZE USED");
  finite(line.frequency_mhz, "NOMINAL FREQUENCY");
  if (line.frequency_mhz <= 0.0) fail("NOMINAL FREQUENCY", fmt::format("a positive frequency in MHz, got {}", line.frequency_mhz));
  finite(line.antenna_separation_m, "ANTENNA SEPARATION");
  if (line.antenna_separation_m < 0.0) fail("ANTENNA SEPARATION", fmt::format("a distance >= 0, got {}", line.antenna_separation_m));
  if (line.pulser_voltage_v) {
    finite(*line.pulser_voltage_v, "PULSER VOLTAGE (V)");
    if (*line.pulser_voltage_v < 0.0) fail("PULSER VOLTAGE (V)", fmt::format("a voltage >= 0, got {}", *line.pulser_voltage_v));
  }
  if (line.stacks < 1 || line.stacks > 1000000) fail("NUMBER OF STACKS", fmt::format("a stack count in [1, 1000000], got {}", line.stacks));
  auto text = [&](std::string_view s, const std::string& field, bool allow_equals) {
    if (HasLineBreak(s) || (!allow_equals && s.find('=') != std::string_view::npos) || Trim(s) != s) {
      fail(field, fmt::format("trimmed text without line breaks{}, got '{}'", allow_equals ? "" : " or '='", s));
    }
  };
  for (size_t i = 0; i < line.text_lines.size(); ++i) {
    text(line.text_lines[i], fmt::format("text line {}", i + 1), false);
    if (line.text_lines[i].empty()) fail(fmt::format("text line {}", i + 1), "non-blank text");
  }
  text(line.date, "date", false);
  if (!line.date.empty() && !LooksLikeDate(line.date)) {
    fail("date", fmt::format("a date such as 2017-04-10 or 10/04/2017, got '{}'", line.date));
  }
  text(line.survey_mode, "SURVEY MODE", true);
  if (line.stacking_type) text(*line.stacking_type, "STACKING TYPE", true);
  for (const auto& [key, value] : line.extra_fields) {
    text(key, "extra field key", false);
    text(value, key, true);
    if (key.empty() || FindHdKey(NormalizeKey(key)) != nullptr) {
      fail(key, "an extra field key that is neither empty nor a standard HD key");
    }
  }

  const double k = MetresPerUnit(line.position_unit);
  // Rounds to a finite float32 (a value that came from one, divided back
  // from metres, may exceed FLT_MAX by an ulp of double and still round to it).
  auto fits_float = [&](double v, int64_t i, std::string_view field) {
    finite(v, TraceField(i, field));
    if (!std::isfinite(static_cast<float>(v))) {
      fail(TraceField(i, field), fmt::format("a value that fits float32, got {}", v));
    }
  };
  for (int64_t i = 0; i < line.num_traces(); ++i) {
    const GprTrace& trace = line.traces[static_cast<size_t>(i)];
    const Dt1TraceHeader& h = trace.header;
    if (h.trace_number < 0 || h.trace_number > static_cast<int64_t>(kMaxTraceNumber) ||
        static_cast<int64_t>(static_cast<float>(h.trace_number)) != h.trace_number) {
      fail(TraceField(i, "trace number"), fmt::format("a whole number >= 0 exact in float32, got {}", h.trace_number));
    }
    fits_float(h.position_m / k, i, "position");
    fits_float(h.topography_m / k, i, "topography");
    fits_float(h.time_window_ns, i, "time window");
    fits_float(h.stacks, i, "stacks");
    for (int c = 0; c < 3; ++c) {
      finite(h.gps[c], TraceField(i, "GPS"));
      fits_float(h.receiver_m[c] / k, i, "receiver");
      fits_float(h.transmitter_m[c] / k, i, "transmitter");
    }
    fits_float(h.time_zero_adjustment, i, "time zero adjustment");
    fits_float(h.zero_flag, i, "zero flag");
    fits_float(h.time_of_day_s, i, "time of day");
    fits_float(h.comment_flag, i, "comment flag");
    if (h.comment.size() > kCommentBytes) {
      fail(TraceField(i, "comment"), fmt::format("at most {} bytes, got {}", kCommentBytes, h.comment.size()));
    }
    if (trace.samples.size() != static_cast<size_t>(line.points_per_trace)) {
      fail(TraceField(i, "samples"), fmt::format("{} samples (NUMBER OF PTS/TRC), got {}", line.points_per_trace,
                                                 trace.samples.size()));
    }
    for (size_t j = 0; j < trace.samples.size(); ++j) {
      const float v = trace.samples[j];
      const bool ok = line.sample_format == Dt1SampleFormat::kFloat32
                          ? std::isfinite(v)
                          : (std::isfinite(v) && std::floor(v) == v && v >= -32768.0f && v <= 32767.0f);
      if (!ok) {
        fail(TraceField(i, fmt::format("sample {}", j + 1)),
             fmt::format("{}, got {}",
                         line.sample_format == Dt1SampleFormat::kFloat32 ? "a finite number" : "an integer in [-32768, 32767]",
                         v));
      }
    }
  }
}

namespace {

std::string FormatHd(const GprLine& line, int64_t num_traces) {
  const double k = MetresPerUnit(line.position_unit);
  std::string out;
  auto add_line = [&](std::string_view s) {
    out += s;
    out += "\r\n";
  };
  // pE PRO ends the text and standard lines with a space, not the extra ones.
  auto field = [&](std::string_view key, const std::string& value) {
    add_line(fmt::format("{:<{}}= {} ", key, kKeyColumns, value));
  };
  add_line(kMagicLine);
  for (const std::string& t : line.text_lines) add_line(t + " ");
  if (!line.date.empty()) add_line(line.date + " ");
  field("NUMBER OF TRACES", fmt::format("{}", num_traces));
  field("NUMBER OF PTS/TRC", fmt::format("{}", line.points_per_trace));
  field("TIMEZERO AT POINT", FormatLossless(line.time_zero_point, 1.0, 2));
  field("TOTAL TIME WINDOW", FormatLossless(line.time_window_ns, 1.0, 3));
  field("STARTING POSITION", FormatLossless(line.start_position_m, k, 4));
  field("FINAL POSITION", FormatLossless(line.final_position_m, k, 4));
  field("STEP SIZE USED", FormatLossless(line.step_m, k, 4));
  field("POSITION UNITS", std::string(GprPositionUnitName(line.position_unit)));
  field("NOMINAL FREQUENCY", FormatLossless(line.frequency_mhz, 1.0, 2));
  field("ANTENNA SEPARATION", FormatLossless(line.antenna_separation_m, k, 4));
  if (line.pulser_voltage_v) field("PULSER VOLTAGE (V)", FormatCount(*line.pulser_voltage_v));
  field("NUMBER OF STACKS", fmt::format("{}", line.stacks));
  field("SURVEY MODE", line.survey_mode);
  if (line.stacking_type) field("STACKING TYPE", *line.stacking_type);
  for (const auto& [key, value] : line.extra_fields) add_line(fmt::format("{:<{}}= {}", key, kKeyColumns, value));
  return out;
}

}  // namespace

std::string FormatGprHd(const GprLine& line) { return FormatHd(line, line.num_traces()); }

std::string FormatGprHd(const GprHd& hd) { return FormatHd(hd.line, hd.num_traces); }

namespace {

// The DT1 bytes of a line that passed CheckGprLine.
std::string FormatCheckedDt1(const GprLine& line) {
  const double k = MetresPerUnit(line.position_unit);
  const int bpp = BytesPerSample(line.sample_format);
  const size_t record = kTraceHeaderBytes + static_cast<size_t>(line.points_per_trace) * static_cast<size_t>(bpp);
  std::string out(record * line.traces.size(), '\0');
  for (size_t i = 0; i < line.traces.size(); ++i) {
    const GprTrace& trace = line.traces[i];
    const Dt1TraceHeader& h = trace.header;
    char* p = out.data() + i * record;
    auto f32 = [&](size_t offset, double v) { StoreF32(p + offset, static_cast<float>(v)); };
    f32(kOffTraceNumber, static_cast<double>(h.trace_number));
    f32(kOffPosition, h.position_m / k);
    f32(kOffPoints, line.points_per_trace);
    f32(kOffTopography, h.topography_m / k);
    StoreU32(p + kOffWord5, h.word5_bits);
    f32(kOffBytesPerPoint, bpp);
    f32(kOffTimeWindow, h.time_window_ns);
    f32(kOffStacks, h.stacks);
    for (int c = 0; c < 3; ++c) {
      StoreF64(p + kOffGps + 8 * c, h.gps[c]);
      f32(kOffReceiver + 4 * c, h.receiver_m[c] / k);
      f32(kOffTransmitter + 4 * c, h.transmitter_m[c] / k);
    }
    f32(kOffTimeZeroAdjust, h.time_zero_adjustment);
    f32(kOffZeroFlag, h.zero_flag);
    StoreU32(p + kOffWord23, h.word23_bits);
    f32(kOffTimeOfDay, h.time_of_day_s);
    f32(kOffCommentFlag, h.comment_flag);
    std::memcpy(p + kCommentOffset, h.comment.data(), h.comment.size());
    char* s = p + kTraceHeaderBytes;
    if (line.sample_format == Dt1SampleFormat::kInt16) {
      for (size_t j = 0; j < trace.samples.size(); ++j) StoreI16(s + 2 * j, static_cast<int16_t>(trace.samples[j]));
    } else {
      for (size_t j = 0; j < trace.samples.size(); ++j) StoreF32(s + 4 * j, trace.samples[j]);
    }
  }
  return out;
}

}  // namespace

std::string FormatDt1(const GprLine& line) {
  CheckGprLine(line, "GprLine");
  return FormatCheckedDt1(line);
}

void WriteGprLine(const std::filesystem::path& path_stem, const GprLine& line) {
  std::string stem = path_stem.string();
  const std::string ext = path_stem.extension().string();
  if (EqualsIgnoreCase(ext, ".hd") || EqualsIgnoreCase(ext, ".dt1")) stem.resize(stem.size() - ext.size());
  const std::filesystem::path dt1_path = stem + ".DT1";
  const std::filesystem::path hd_path = stem + ".HD";
  CheckGprLine(line, dt1_path.string());
  const std::string dt1 = FormatCheckedDt1(line);
  const std::string hd = FormatGprHd(line);
  AtomicFile dt1_file(dt1_path);
  dt1_file.stream().write(dt1.data(), static_cast<std::streamsize>(dt1.size()));
  AtomicFile hd_file(hd_path);
  hd_file.stream().write(hd.data(), static_cast<std::streamsize>(hd.size()));
  dt1_file.Commit();
  hd_file.Commit();
}

}  // namespace traverse
