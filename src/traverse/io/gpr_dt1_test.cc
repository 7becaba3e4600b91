#include "traverse/io/gpr_dt1.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "test_support.h"
#include "traverse/util/error.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

using ::testing::HasSubstr;
using testing::ErrorMessage;
using testing::TempDir;
using testing::WriteText;

constexpr char kLineDir[] = "gpr/sns_comoffs";
constexpr double kFoot = 0.3048;

std::filesystem::path RealDt1() { return testing::DataDir() / kLineDir / "XLINE00.DT1"; }
std::filesystem::path RealHd() { return testing::DataDir() / kLineDir / "XLINE00.HD"; }

// An independent reading of the HD for expectations: every "KEY = value"
// line, split at the first '=' and trimmed, keyed as written.
std::map<std::string, std::string> HdFieldsByHand(const std::string& text) {
  std::map<std::string, std::string> fields;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(start, end - start);
    start = end + 1;
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    const size_t eq = line.find('=');
    if (eq == std::string::npos) continue;
    std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    while (!key.empty() && key.back() == ' ') key.pop_back();
    while (!value.empty() && value.front() == ' ') value.erase(value.begin());
    fields[key] = value;
  }
  return fields;
}

float FloatAt(const std::string& bytes, size_t offset) {
  float f;
  std::memcpy(&f, bytes.data() + offset, 4);  // the test host is little-endian, as DT1 is
  return f;
}
int16_t Int16At(const std::string& bytes, size_t offset) {
  int16_t v;
  std::memcpy(&v, bytes.data() + offset, 2);
  return v;
}
void PutFloat(std::string* bytes, size_t offset, float f) { std::memcpy(bytes->data() + offset, &f, 4); }

// A small line in metres with float32 samples and every header word used.
GprLine SmallLine(Dt1SampleFormat format) {
  GprLine line;
  line.text_lines = {"Data Collected with Traverse test"};
  line.date = "2024-02-29";
  line.points_per_trace = 5;
  line.time_zero_point = 2.5;
  line.time_window_ns = 2.0;
  line.start_position_m = 1.25;
  line.final_position_m = 1.35;
  line.step_m = 0.05;
  line.frequency_mhz = 250.0;
  line.antenna_separation_m = 0.38;
  line.pulser_voltage_v = 180.0;
  line.stacks = 4;
  line.survey_mode = "Reflection";
  line.extra_fields = {{"Odometer Cal (t/m)", "1000.00"}, {"GPR Serial#", "0000-0000-0000"}};
  line.sample_format = format;
  // float32 values, as a DT1 stores them. (Written as float literals: GCC
  // 12.2's SLP vectoriser at -O2 drops a double -> float -> double round trip
  // such as static_cast<float>(1.25 + 0.05 * i) stored into a double.)
  constexpr float kPositions[3] = {1.25f, 1.3f, 1.35f};
  for (int i = 0; i < 3; ++i) {
    GprTrace t;
    t.header.trace_number = i + 1;
    t.header.position_m = kPositions[i];
    t.header.topography_m = -2.5 + i;
    t.header.time_window_ns = 2.0;
    t.header.stacks = 4;
    t.header.gps = Eigen::Vector3d(267918.654 + i, 4178496.403, 1206.464061625146);
    t.header.receiver_m = Eigen::Vector3d(0.5f, 0.25f, 0.0f);
    t.header.transmitter_m = Eigen::Vector3d(-0.5f, 0.25f, 0.0f);
    t.header.time_zero_adjustment = 0.5;
    t.header.time_of_day_s = 38177.25 + i;
    t.header.comment_flag = i == 1 ? 1.0 : 0.0;
    t.header.comment = i == 1 ? "FIDUCIAL 1" : "";
    t.header.word5_bits = 0x7fc00001u * (i == 2);  // a NaN pattern in an unused word survives
    for (int j = 0; j < 5; ++j) {
      t.samples.push_back(format == Dt1SampleFormat::kInt16 ? static_cast<float>(1000 * j - 2000 + i)
                                                            : static_cast<float>(0.1 * j - 0.2 + i));
    }
    line.traces.push_back(t);
  }
  return line;
}

// ---------------------------------------------------------------------------
// The real pulseEKKO PRO line.

TEST(Dt1RealDataTest, HeaderMatchesTheHdText) {
  TRV_REQUIRE_DATA(kLineDir);
  const std::string hd_text = ReadFileBytes(RealHd());
  std::map<std::string, std::string> f = HdFieldsByHand(hd_text);
  const GprLine line = ReadGprLine(RealDt1());

  auto num = [&](const char* key) { return std::stod(f.at(key)); };
  ASSERT_EQ(f.at("POSITION UNITS"), "ft");
  EXPECT_EQ(line.position_unit, GprPositionUnit::kFeet);
  EXPECT_EQ(line.num_traces(), std::stol(f.at("NUMBER OF TRACES")));
  EXPECT_EQ(line.num_traces(), 531);
  EXPECT_EQ(line.points_per_trace, std::stoi(f.at("NUMBER OF PTS/TRC")));
  EXPECT_EQ(line.points_per_trace, 1500);
  EXPECT_EQ(line.time_zero_point, num("TIMEZERO AT POINT"));
  EXPECT_EQ(line.time_window_ns, num("TOTAL TIME WINDOW"));
  EXPECT_EQ(line.start_position_m, num("STARTING POSITION") * kFoot);
  EXPECT_EQ(line.final_position_m, num("FINAL POSITION") * kFoot);
  EXPECT_EQ(line.step_m, num("STEP SIZE USED") * kFoot);
  EXPECT_DOUBLE_EQ(line.step_m, 0.6096);  // 2 ft
  EXPECT_EQ(line.frequency_mhz, num("NOMINAL FREQUENCY"));
  EXPECT_EQ(line.frequency_mhz, 50.0);
  EXPECT_EQ(line.antenna_separation_m, num("ANTENNA SEPARATION") * kFoot);
  ASSERT_TRUE(line.pulser_voltage_v.has_value());
  EXPECT_EQ(*line.pulser_voltage_v, num("PULSER VOLTAGE (V)"));
  EXPECT_EQ(line.stacks, std::stoi(f.at("NUMBER OF STACKS")));
  EXPECT_EQ(line.survey_mode, f.at("SURVEY MODE"));
  EXPECT_EQ(line.date, "2017-04-10");
  ASSERT_EQ(line.text_lines.size(), 1u);
  EXPECT_EQ(line.text_lines[0], "Data Collected with pE PRO (2011-00114-00)");
  // The remaining lines, in file order, keys and values as written.
  ASSERT_GE(line.extra_fields.size(), 2u);
  EXPECT_EQ(line.stacking_type, f.at("STACKING TYPE"));
  EXPECT_EQ(line.extra_fields.front().first, "DVL Serial#");
  EXPECT_EQ(line.extra_fields.back().first, "Start Tx Battery");
  EXPECT_EQ(line.extra_fields.back().second, "12.54V 12.50V");
  for (const auto& [key, value] : line.extra_fields) EXPECT_EQ(value, f.at(key)) << key;
  EXPECT_DOUBLE_EQ(line.sample_interval_ns(), 0.8);
  EXPECT_EQ(line.sample_format, Dt1SampleFormat::kInt16);
}

TEST(Dt1RealDataTest, TracesAdvanceByTheStepAndMatchTheBinaryLayout) {
  TRV_REQUIRE_DATA(kLineDir);
  const GprLine line = ReadGprLine(RealHd());  // from the .HD this time
  const std::string bytes = ReadFileBytes(RealDt1());
  const size_t record = 128 + 1500 * 2;
  ASSERT_EQ(bytes.size(), 531 * record);
  for (size_t i = 0; i < 531; ++i) {
    const size_t at = i * record;
    // Independent decoding of the documented words: 1 trace number, 2
    // position (ft), 3 points, 6 bytes per point, 8 stacks.
    ASSERT_EQ(FloatAt(bytes, at + 0), static_cast<float>(i + 1)) << i;
    ASSERT_EQ(FloatAt(bytes, at + 8), 1500.0f) << i;
    ASSERT_EQ(FloatAt(bytes, at + 20), 2.0f) << i;
    ASSERT_EQ(FloatAt(bytes, at + 28), 8.0f) << i;  // = NUMBER OF STACKS
    const GprTrace& trace = line.traces[i];
    EXPECT_EQ(trace.header.trace_number, static_cast<int64_t>(i + 1));
    EXPECT_EQ(trace.header.position_m, FloatAt(bytes, at + 4) * kFoot);
    EXPECT_DOUBLE_EQ(trace.header.position_m, line.start_position_m + static_cast<double>(i) * line.step_m);
    EXPECT_EQ(trace.header.stacks, 8.0);
    // Seconds past midnight, increasing through the ~2.4 h survey.
    if (i > 0) {
      EXPECT_GT(trace.header.time_of_day_s, line.traces[i - 1].header.time_of_day_s);
    }
    ASSERT_EQ(trace.samples.size(), 1500u);
    if (i == 0 || i == 265 || i == 530) {
      for (size_t j = 0; j < 1500; ++j) ASSERT_EQ(trace.samples[j], Int16At(bytes, at + 128 + 2 * j)) << i << " " << j;
    }
  }
  EXPECT_DOUBLE_EQ(line.traces.back().header.position_m, line.final_position_m);
  EXPECT_EQ(line.traces.front().header.time_of_day_s, FloatAt(bytes, 92));
}

TEST(Dt1RealDataTest, WriteReadRoundTripIsIdenticalAndByteCompatible) {
  TRV_REQUIRE_DATA(kLineDir);
  const GprLine line = ReadGprLine(RealDt1());
  TempDir dir;
  WriteGprLine(dir / "XLINE00", line);
  const GprLine again = ReadGprLine(dir / "XLINE00.HD");
  EXPECT_TRUE(again == line);
  // The DT1 is reproduced byte for byte; the HD too, except that pE PRO
  // ended its lines with CR CR LF and we write CR LF.
  EXPECT_TRUE(ReadFileBytes(dir / "XLINE00.DT1") == ReadFileBytes(RealDt1()));
  std::string original_hd = ReadFileBytes(RealHd());
  for (size_t p; (p = original_hd.find("\r\r\n")) != std::string::npos;) original_hd.replace(p, 3, "\r\n");
  EXPECT_EQ(ReadFileBytes(dir / "XLINE00.HD"), original_hd);
  // No temporary files are left behind.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), std::filesystem::directory_iterator()), 2);
}

// Copies of the real files, for corrupting.
class Dt1CorruptTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(RealDt1())) GTEST_SKIP() << "real data not found: " << RealDt1().string();
    hd_ = ReadFileBytes(RealHd());
    dt1_ = ReadFileBytes(RealDt1());
  }
  std::string ReadError() {
    WriteText(dir_ / "XLINE00.HD", hd_);
    WriteText(dir_ / "XLINE00.DT1", dt1_);
    const std::string msg = ErrorMessage([&] { ReadGprLine(dir_ / "XLINE00.DT1"); });
    // Everything starts with the full path of the offending file.
    EXPECT_THAT(msg, HasSubstr(dir_.path().string()));
    return msg.substr(msg.find("XLINE00."));
  }
  void ReplaceInHd(const std::string& from, const std::string& to) {
    const size_t p = hd_.find(from);
    ASSERT_NE(p, std::string::npos) << from;
    hd_.replace(p, from.size(), to);
  }
  static constexpr size_t kRecord = 128 + 1500 * 2;
  TempDir dir_;
  std::string hd_, dt1_;
};

TEST_F(Dt1CorruptTest, TruncatedDt1) {
  dt1_.resize(dt1_.size() - 100);
  EXPECT_EQ(ReadError(),
            "XLINE00.DT1: file size: expected 1660968 bytes = 531 traces × (128 + 1500 points × 2 bytes) as in "
            "XLINE00.HD, got 1660868 bytes: it ends inside trace 531");
  dt1_.resize(100);
  EXPECT_THAT(ReadError(), HasSubstr("got 100 bytes: it ends inside trace 1"));
}

TEST_F(Dt1CorruptTest, TraceCountDisagreesWithHd) {
  ReplaceInHd("NUMBER OF TRACES   = 531", "NUMBER OF TRACES   = 530");
  EXPECT_EQ(ReadError(),
            "XLINE00.DT1: file size: expected 1657840 bytes = 530 traces × (128 + 1500 points × 2 bytes) as in "
            "XLINE00.HD, got 1660968 bytes: it holds 531 traces");
}

TEST_F(Dt1CorruptTest, PointsWordDisagreesWithHd) {
  PutFloat(&dt1_, 11 * kRecord + 8, 0.0f);
  EXPECT_EQ(ReadError(), "XLINE00.DT1: trace 12: number of points: expected 1500 as in XLINE00.HD, got 0");
}

TEST_F(Dt1CorruptTest, PointsPerTraceDisagreesWithHd) {
  ReplaceInHd("NUMBER OF PTS/TRC  = 1500", "NUMBER OF PTS/TRC  = 1499");
  EXPECT_THAT(ReadError(), HasSubstr("XLINE00.DT1: file size: expected 1659906 bytes = 531 traces × (128 + 1499 "
                                     "points × 2 bytes) as in XLINE00.HD, got 1660968 bytes"));
}

TEST_F(Dt1CorruptTest, BadNumberInHd) {
  ReplaceInHd("NUMBER OF PTS/TRC  = 1500", "NUMBER OF PTS/TRC  = 15OO");
  EXPECT_EQ(ReadError(), "XLINE00.HD:5: NUMBER OF PTS/TRC: expected an integer, got '15OO'");
  hd_ = ReadFileBytes(RealHd());
  ReplaceInHd("TOTAL TIME WINDOW  = 1200.000", "TOTAL TIME WINDOW  = 1200,000");
  EXPECT_EQ(ReadError(), "XLINE00.HD:7: TOTAL TIME WINDOW: expected a number, got '1200,000'");
  hd_ = ReadFileBytes(RealHd());
  ReplaceInHd("TOTAL TIME WINDOW  = 1200.000", "TOTAL TIME WINDOW  = -5");
  EXPECT_EQ(ReadError(), "XLINE00.HD:7: TOTAL TIME WINDOW: expected a positive time window in ns, got -5");
  hd_ = ReadFileBytes(RealHd());
  ReplaceInHd("POSITION UNITS     = ft", "POSITION UNITS     = yards");
  EXPECT_EQ(ReadError(), "XLINE00.HD:11: POSITION UNITS: expected m or ft, got 'yards'");
}

TEST_F(Dt1CorruptTest, MissingAndDuplicateHdLines) {
  ReplaceInHd("NOMINAL FREQUENCY  = 50.00 \r\r\n", "");
  EXPECT_EQ(ReadError(), "XLINE00.HD: NOMINAL FREQUENCY: expected a line 'NOMINAL FREQUENCY = <MHz>'");
  hd_ = ReadFileBytes(RealHd());
  hd_ += "NUMBER OF TRACES = 531\r\n";
  EXPECT_EQ(ReadError(), "XLINE00.HD:25: NUMBER OF TRACES: expected one 'NUMBER OF TRACES' line, already given on line 4");
}

TEST_F(Dt1CorruptTest, NonFiniteAndOddHeaderWords) {
  PutFloat(&dt1_, 6 * kRecord + 4, std::nanf(""));
  EXPECT_EQ(ReadError(), "XLINE00.DT1: trace 7: position: expected a finite number, got nan");
  dt1_ = ReadFileBytes(RealDt1());
  PutFloat(&dt1_, 2 * kRecord + 20, 4.0f);
  EXPECT_EQ(ReadError(), "XLINE00.DT1: trace 3: bytes per point: expected 2 as in trace 1, got 4");
  dt1_ = ReadFileBytes(RealDt1());
  PutFloat(&dt1_, 20, 3.0f);
  EXPECT_EQ(ReadError(), "XLINE00.DT1: trace 1: bytes per point: expected 2 or 4, got 3");
  dt1_ = ReadFileBytes(RealDt1());
  PutFloat(&dt1_, 4 * kRecord, 4.5f);
  EXPECT_EQ(ReadError(), "XLINE00.DT1: trace 5: trace number: expected a whole number >= 0, got 4.5");
}

TEST_F(Dt1CorruptTest, ZeroBytesPerPointTakesTheSizeFromTheFile) {
  for (size_t i = 0; i < 531; ++i) PutFloat(&dt1_, i * kRecord + 20, 0.0f);
  WriteText(dir_ / "XLINE00.HD", hd_);
  WriteText(dir_ / "XLINE00.DT1", dt1_);
  const GprLine line = ReadGprLine(dir_ / "XLINE00.HD");
  EXPECT_EQ(line.sample_format, Dt1SampleFormat::kInt16);
  EXPECT_TRUE(line == ReadGprLine(RealHd()));
}

TEST(Dt1ReadTest, MissingSiblingOrWrongExtension) {
  TempDir dir;
  WriteText(dir / "A.DT1", "");
  EXPECT_THAT(ErrorMessage([&] { ReadGprLine(dir / "A.DT1"); }), HasSubstr("A.HD: expected the HD file of"));
  EXPECT_THAT(ErrorMessage([&] { ReadGprLine(dir / "A.txt"); }), HasSubstr("expected a pulseEKKO .HD or .DT1 file"));
  // Lower-case pairs are found too.
  const GprLine line = SmallLine(Dt1SampleFormat::kInt16);
  WriteText(dir / "b.hd", FormatGprHd(line));
  WriteText(dir / "b.dt1", FormatDt1(line));
  EXPECT_TRUE(ReadGprLine(dir / "b.dt1") == line);
}

// ---------------------------------------------------------------------------
// Synthetic lines.

TEST(Dt1Test, RoundTripBothSampleFormats) {
  for (const Dt1SampleFormat format : {Dt1SampleFormat::kInt16, Dt1SampleFormat::kFloat32}) {
    const GprLine line = SmallLine(format);
    TempDir dir;
    WriteGprLine(dir / "LINE01.DT1", line);  // a .DT1 extension on the stem is replaced
    ASSERT_TRUE(std::filesystem::exists(dir / "LINE01.HD"));
    const GprLine again = ReadGprLine(dir / "LINE01.DT1");
    EXPECT_TRUE(again == line) << static_cast<int>(format);
    EXPECT_EQ(ReadFileBytes(dir / "LINE01.DT1").size(), 3 * (128 + 5 * static_cast<size_t>(BytesPerSample(format))));
    EXPECT_EQ(again.traces[1].header.comment, "FIDUCIAL 1");
    EXPECT_EQ(again.traces[2].header.word5_bits, 0x7fc00001u);
  }
}

TEST(Dt1Test, FormatsTheHdLikePulseEkko) {
  GprLine line = SmallLine(Dt1SampleFormat::kInt16);
  line.position_unit = GprPositionUnit::kFeet;
  line.start_position_m = 0.0;
  line.final_position_m = 4 * kFoot;
  line.step_m = 2 * kFoot;
  line.antenna_separation_m = 3 * kFoot;
  const std::string hd = FormatGprHd(line);
  EXPECT_EQ(hd,
            "1234\r\n"
            "Data Collected with Traverse test \r\n"
            "2024-02-29 \r\n"
            "NUMBER OF TRACES   = 3 \r\n"
            "NUMBER OF PTS/TRC  = 5 \r\n"
            "TIMEZERO AT POINT  = 2.50 \r\n"
            "TOTAL TIME WINDOW  = 2.000 \r\n"
            "STARTING POSITION  = 0.0000 \r\n"
            "FINAL POSITION     = 4.0000 \r\n"
            "STEP SIZE USED     = 2.0000 \r\n"
            "POSITION UNITS     = ft \r\n"
            "NOMINAL FREQUENCY  = 250.00 \r\n"
            "ANTENNA SEPARATION = 3.0000 \r\n"
            "PULSER VOLTAGE (V) = 180 \r\n"
            "NUMBER OF STACKS   = 4 \r\n"
            "SURVEY MODE        = Reflection \r\n"
            "Odometer Cal (t/m) = 1000.00\r\n"
            "GPR Serial#        = 0000-0000-0000\r\n");
  // Values that pE PRO's decimals would round are written in full.
  line.step_m = 0.123456789;
  line.position_unit = GprPositionUnit::kMetres;
  const GprHd hd2 = ParseGprHd(FormatGprHd(line), "x.HD");
  EXPECT_EQ(hd2.line.step_m, 0.123456789);
  line.position_unit = GprPositionUnit::kFeet;
  EXPECT_EQ(ParseGprHd(FormatGprHd(line), "x.HD").line.step_m, 0.123456789);
}

TEST(Dt1Test, HdLineEndsAndVariants) {
  const std::string lf =
      "1234\n"
      "Data Collected with Noggin Plus\n"
      "12/10/2000\n"
      "NUMBER OF TRACES   = 220\n"
      "NUMBER OF PTS/TRC  = 156\n"
      "TIMEZERO AT POINT  = 31\n"
      "TOTAL TIME WINDOW  = 62\n"
      "\n"
      "STARTING POSITION  = 0.0000\n"
      "FINAL POSITION     = 10.9500\n"
      "STEP SIZE USED     = 0.0500\n"
      "POSITION UNITS     = metres\n"
      "NOMINAL FREQUENCY  = 250 MHz\n"
      "ANTENNA SEPARATION = 0.3048\n"
      "number  of stacks  = 4\n";
  const GprHd a = ParseGprHd(lf, "n.HD");
  EXPECT_EQ(a.num_traces, 220);
  EXPECT_EQ(a.line.date, "12/10/2000");
  EXPECT_EQ(a.line.position_unit, GprPositionUnit::kMetres);
  EXPECT_EQ(a.line.frequency_mhz, 250.0);
  EXPECT_EQ(a.line.stacks, 4);  // keys compare case- and blank-insensitively
  EXPECT_FALSE(a.line.pulser_voltage_v.has_value());
  EXPECT_EQ(a.line.survey_mode, "Reflection");  // default
  for (const std::string ending : {"\r\n", "\r\r\n", "\r"}) {
    std::string text;
    for (const char c : lf) text += c == '\n' ? ending : std::string(1, c);
    const GprHd b = ParseGprHd(text, "n.HD");
    EXPECT_TRUE(b.line == a.line) << ending.size();
    EXPECT_EQ(b.num_traces, a.num_traces);
  }
  // Line numbers count CR CR LF as one line end.
  std::string bad = lf;
  bad.replace(bad.find("= 220"), 5, "= many");
  std::string crcrlf;
  for (const char c : bad) crcrlf += c == '\n' ? std::string("\r\r\n") : std::string(1, c);
  bad = crcrlf;
  EXPECT_EQ(ErrorMessage([&] { ParseGprHd(bad, "b.HD"); }), "b.HD:4: NUMBER OF TRACES: expected an integer, got 'many'");
  EXPECT_EQ(ErrorMessage([&] { ParseGprHd("= 3\n", "b.HD"); }), "b.HD:1: key: expected a name before '=', got '= 3'");
}

TEST(Dt1Test, WriterRejectsWhatItCannotWriteFaithfully) {
  TempDir dir;
  GprLine line = SmallLine(Dt1SampleFormat::kInt16);
  line.traces[1].samples[2] = 0.5f;
  EXPECT_THAT(ErrorMessage([&] { WriteGprLine(dir / "L", line); }),
              HasSubstr("L.DT1: trace 2: sample 3: expected an integer in [-32768, 32767], got 0.5"));
  line = SmallLine(Dt1SampleFormat::kInt16);
  line.traces[0].samples.pop_back();
  EXPECT_THAT(ErrorMessage([&] { WriteGprLine(dir / "L", line); }),
              HasSubstr("trace 1: samples: expected 5 samples (NUMBER OF PTS/TRC), got 4"));
  line = SmallLine(Dt1SampleFormat::kInt16);
  line.traces[2].header.comment = std::string(29, 'x');
  EXPECT_THAT(ErrorMessage([&] { WriteGprLine(dir / "L", line); }), HasSubstr("trace 3: comment: expected at most 28 bytes"));
  line = SmallLine(Dt1SampleFormat::kInt16);
  line.text_lines.push_back("A = B");
  EXPECT_THAT(ErrorMessage([&] { WriteGprLine(dir / "L", line); }), HasSubstr("text line 2"));
  line = SmallLine(Dt1SampleFormat::kInt16);
  line.traces.clear();
  EXPECT_THAT(ErrorMessage([&] { WriteGprLine(dir / "L", line); }), HasSubstr("NUMBER OF TRACES: expected at least one trace"));
  // Nothing was written by the failed attempts.
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

}  // namespace
}  // namespace traverse
