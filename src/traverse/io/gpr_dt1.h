// Sensors & Software pulseEKKO GPR lines: LINE.HD (text header) + LINE.DT1
// (binary traces), as written by pulseEKKO PRO / EKKO_Project and read by
// GPRPy, RGPR, ImpDAR and ReflexW. The byte layout is in docs/formats/gpr.md.
//
//   GprLine line = ReadGprLine("gpr/XLINE00.DT1");   // or the .HD
//   double dt = line.sample_interval_ns();           // 0.8 ns
//   for (const GprTrace& trace : line.traces) use(trace.header.position_m, trace.samples);
//   WriteGprLine("ws/gpr/LINE00", line);             // LINE00.HD + LINE00.DT1, atomically
//
// In memory every length is in metres, whatever POSITION UNITS the file
// uses; `position_unit` keeps the file's unit so writing converts back.
//
// Readers are strict: a size that disagrees with the HD, a malformed number,
// a missing mandatory HD line or a non-finite header word is an Error naming
// the file, the HD line or the DT1 trace (counted from 1, as pulseEKKO numbers
// traces) and the field, e.g.
//   "XLINE00.DT1: trace 12: number of points: expected 1500 as in XLINE00.HD, got 0".
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace traverse {

// POSITION UNITS of the HD. pulseEKKO writes "m" or "ft"; "metres",
// "meters", "feet" and "foot" are accepted on reading (case-insensitive).
enum class GprPositionUnit { kMetres, kFeet };
double MetresPerUnit(GprPositionUnit unit);           // 1, 0.3048
std::string_view GprPositionUnitName(GprPositionUnit unit);  // "m", "ft"

// The sample word of DT1 traces ("# bytes/point" in every trace header):
// 2 = int16 (pulseEKKO's documented format), 4 = float32 (EKKO_Project /
// pulseEKKO DVL exports). Both little-endian.
enum class Dt1SampleFormat { kInt16, kFloat32 };
int BytesPerSample(Dt1SampleFormat format);

// The 128-byte header of one DT1 trace: 25 four-byte words, of which words
// 9-14 hold three float64 GPS coordinates, then a 28-byte comment. Words are
// float32 in the file except the GPS ones; float32 values are exact doubles
// here, so reading and writing back reproduces the file bit for bit.
struct Dt1TraceHeader {
  int64_t trace_number = 0;       // word 1; pulseEKKO numbers traces 1, 2, ...
  double position_m = 0.0;        // word 2: position along the line [m]
  // word 3 (number of points) must equal GprLine::points_per_trace and word 6
  // (bytes per point) GprLine::sample_format: neither is stored per trace.
  double topography_m = 0.0;      // word 4: elevation, "if available" [m]
  uint32_t word5_bits = 0;        // word 5: not used; raw bits kept for round trips
  double time_window_ns = 0.0;    // word 7 (not checked against the HD: pE PRO writes
                                  // 800 here for a 1200 ns line, see docs/formats/gpr.md)
  double stacks = 0.0;            // word 8
  Eigen::Vector3d gps = Eigen::Vector3d::Zero();          // words 9-14, float64, as stored
  Eigen::Vector3d receiver_m = Eigen::Vector3d::Zero();   // words 15-17 [m]
  Eigen::Vector3d transmitter_m = Eigen::Vector3d::Zero();  // words 18-20 [m]
  double time_zero_adjustment = 0.0;  // word 21 [points]: point(x) = point(x + adjustment)
  double zero_flag = 0.0;         // word 22: 0 = data ok, 1 = zero data
  uint32_t word23_bits = 0;       // word 23: "not used" (pE PRO); raw bits kept
  double time_of_day_s = 0.0;     // word 24: seconds past midnight
  double comment_flag = 0.0;      // word 25: 1 = comment attached
  std::string comment;            // bytes 100-127, trailing NULs removed (at most 28 bytes)

  friend bool operator==(const Dt1TraceHeader&, const Dt1TraceHeader&) = default;
};

struct GprTrace {
  Dt1TraceHeader header;
  // points_per_trace samples in file order (earliest first), exactly as
  // stored: A/D counts for int16 files.
  std::vector<float> samples;

  friend bool operator==(const GprTrace&, const GprTrace&) = default;
};

// One GPR line: the HD fields and the DT1 traces.
struct GprLine {
  // --- HD ---
  // Free-text lines other than the leading "1234" and the date, e.g.
  // "Data Collected with pE PRO (2011-00114-00)"; written after "1234".
  std::vector<std::string> text_lines;
  std::string date;                 // as written, e.g. "2017-04-10"; "" = no date line
  int points_per_trace = 0;         // NUMBER OF PTS/TRC (>= 1)
  // TIMEZERO AT POINT: the point number of time zero, counting points from 1
  // (RGPR's reading; pulseEKKO's documentation does not say), may be
  // fractional. 0 = not picked.
  double time_zero_point = 0.0;
  double time_window_ns = 0.0;      // TOTAL TIME WINDOW (> 0) = points × sample interval
  double start_position_m = 0.0;    // STARTING POSITION
  double final_position_m = 0.0;    // FINAL POSITION
  double step_m = 0.0;              // STEP SIZE USED
  GprPositionUnit position_unit = GprPositionUnit::kMetres;  // POSITION UNITS
  double frequency_mhz = 0.0;       // NOMINAL FREQUENCY (antenna) [MHz]
  double antenna_separation_m = 0.0;  // ANTENNA SEPARATION (optional line)
  std::optional<double> pulser_voltage_v;  // PULSER VOLTAGE (V) (optional line)
  int stacks = 1;                   // NUMBER OF STACKS (optional line)
  std::string survey_mode = "Reflection";  // SURVEY MODE (optional line)
  std::optional<std::string> stacking_type;  // STACKING TYPE (pE PRO, optional line)
  // Every other "KEY = value" line in file order (serial numbers, battery
  // levels, ...), key and value trimmed; written after STACKING TYPE.
  std::vector<std::pair<std::string, std::string>> extra_fields;

  // --- DT1 ---
  Dt1SampleFormat sample_format = Dt1SampleFormat::kInt16;
  std::vector<GprTrace> traces;     // NUMBER OF TRACES = traces.size()

  int64_t num_traces() const { return static_cast<int64_t>(traces.size()); }
  // pulseEKKO's convention: the window spans points × interval (1200 ns /
  // 1500 points = 0.8 ns). GPRPy divides by points - 1 instead.
  double sample_interval_ns() const { return time_window_ns / points_per_trace; }
  // Two-way time of sample `index` (0-based) relative to time zero [ns].
  double SampleTimeNs(double index) const { return (index + 1.0 - time_zero_point) * sample_interval_ns(); }

  friend bool operator==(const GprLine&, const GprLine&) = default;
};

// What the HD alone says: every GprLine field except the traces (left
// empty; sample_format is the default until the DT1 is read), and the trace
// count it declares.
struct GprHd {
  GprLine line;
  int64_t num_traces = 0;  // NUMBER OF TRACES
};

// Parses HD text (CR LF, CR CR LF as pE PRO writes, LF or CR line ends).
// `hd_name` names the file in errors.
GprHd ParseGprHd(std::string_view text, const std::string& hd_name);

// Parses DT1 bytes against the header in `hd`: returns the line with its
// traces and sample format. Every size must agree with the HD: the file is
// exactly num_traces × (128 + points × bytes per point) bytes, every trace's
// number-of-points and bytes-per-point words agree, every meaningful header
// word and every float32 sample is finite. A bytes-per-point word of 0 (old
// files) takes the size from the file length.
GprLine ParseDt1(std::string_view bytes, const GprHd& hd, const std::string& dt1_name,
                 const std::string& hd_name);

// HD text + DT1 bytes.
GprLine ParseGprLine(std::string_view hd_text, std::string_view dt1_bytes, const std::string& hd_name,
                     const std::string& dt1_name);

// Reads LINE.HD + LINE.DT1 given either file (extension in any case; the
// other file is looked for with the same case first, then the other case).
GprLine ReadGprLine(const std::filesystem::path& hd_or_dt1_path);

// The HD as pE PRO lays it out ("1234", text lines, date, then
// "NUMBER OF TRACES   = 531 " ...), CR LF line ends. Numbers are written
// with pE PRO's decimals (positions 4, time window 3, frequency 2) unless that
// would change the value, then with as many digits as needed.
std::string FormatGprHd(const GprLine& line);
// The same for an HD parsed alone: NUMBER OF TRACES = hd.num_traces.
std::string FormatGprHd(const GprHd& hd);
// The DT1 bytes. Throws Error if the line cannot be written faithfully (see
// CheckGprLine).
std::string FormatDt1(const GprLine& line);

// Throws Error(name, field, ...) unless `line` can be written: at least one
// trace, every trace with points_per_trace samples, a positive time window,
// finite values that fit float32, comments of at most 28 bytes, int16 samples
// integral and within [-32768, 32767].
void CheckGprLine(const GprLine& line, const std::string& name);

// Writes `path_stem`.HD and `path_stem`.DT1 (a .hd/.dt1 extension on the stem
// is replaced), each atomically. The DT1 is committed first.
void WriteGprLine(const std::filesystem::path& path_stem, const GprLine& line);

}  // namespace traverse
