#include "traverse/io/pds3.h"

#include <gdal_priv.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "test_support.h"
#include "traverse/util/error.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

using ::testing::HasSubstr;

constexpr char kNavcamLbl[] = "msl_navcam/NLB_516721703EDR_F0540992CCAM15900M1.LBL";
constexpr char kNavcamImg[] = "msl_navcam/NLB_516721703EDR_F0540992CCAM15900M1.IMG";
constexpr uint64_t kNavcamImgBytes = 2142208;  // 1046 records of 2048 bytes (FILE_RECORDS × RECORD_BYTES)

Pds3Label Parse(const std::string& text) { return Pds3Label::Parse(text, "t.lbl"); }

// The message of the Error that parsing `text` throws; fails the test if none.
std::string ParseError(const std::string& text) {
  try {
    Parse(text);
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no error for:\n" << text;
  return "";
}

using testing::ErrorMessage;

// ---------------------------------------------------------------------------
// Grammar.

TEST(Pds3LabelTest, ParsesEveryScalarKind) {
  const Pds3Label label = Parse(
      "PDS_VERSION_ID = PDS3\n"
      "I1 = 42\n"
      "I2 = -7\n"
      "I3 = +3\n"
      "R1 = 1.0\n"
      "R2 = -4.2e-3\n"
      "R3 = .5\n"
      "R4 = 1E3\n"
      "R5 = 7.\n"
      "B1 = 2#0000111111111111#\n"
      "B2 = 16#FF#\n"
      "B3 = -8#17#\n"
      "B4 = 16#ffff#\n"
      "S1 = \"NAV_LEFT_B\"\n"
      "S2 = \"\"\n"
      "Y1 = CAHVOR\n"
      "Y2 = 'A symbol'\n"
      "T1 = 2016-09-01T01:19:42.000\n"
      "T2 = 2016-138T02:09:14.164\n"
      "T3 = 2016-05-17\n"
      "T4 = 12:30:00Z\n"
      "T5 = 2016-05-17T02:09:14-07:00\n"
      "END\n");
  const auto kind = [&](const char* name) { return label.Get(name).kind; };
  EXPECT_EQ(label.GetInt("I1"), 42);
  EXPECT_EQ(label.GetInt("I2"), -7);
  EXPECT_EQ(label.GetInt("I3"), 3);
  EXPECT_EQ(kind("I1"), Pds3ValueKind::kInteger);
  EXPECT_DOUBLE_EQ(label.GetReal("I1"), 42.0);  // integers are numbers too
  EXPECT_DOUBLE_EQ(label.GetReal("R1"), 1.0);
  EXPECT_DOUBLE_EQ(label.GetReal("R2"), -4.2e-3);
  EXPECT_DOUBLE_EQ(label.GetReal("R3"), 0.5);
  EXPECT_DOUBLE_EQ(label.GetReal("R4"), 1000.0);
  EXPECT_DOUBLE_EQ(label.GetReal("R5"), 7.0);
  EXPECT_EQ(kind("R4"), Pds3ValueKind::kReal);
  EXPECT_EQ(label.GetInt("B1"), 0x0FFF);
  EXPECT_EQ(label.Get("B1").text, "2#0000111111111111#");  // raw text kept
  EXPECT_EQ(label.GetInt("B2"), 255);
  EXPECT_EQ(label.GetInt("B3"), -15);
  EXPECT_EQ(label.GetInt("B4"), 65535);
  EXPECT_EQ(label.GetString("S1"), "NAV_LEFT_B");
  EXPECT_EQ(kind("S1"), Pds3ValueKind::kString);
  EXPECT_EQ(label.GetString("S2"), "");
  EXPECT_EQ(label.GetString("Y1"), "CAHVOR");
  EXPECT_EQ(kind("Y1"), Pds3ValueKind::kSymbol);
  EXPECT_EQ(label.GetString("Y2"), "A symbol");
  EXPECT_EQ(kind("Y2"), Pds3ValueKind::kSymbol);
  for (const char* t : {"T1", "T2", "T3", "T4", "T5"}) EXPECT_EQ(kind(t), Pds3ValueKind::kDateTime) << t;
  EXPECT_EQ(label.GetString("T1"), "2016-09-01T01:19:42.000");
  EXPECT_EQ(label.GetString("T2"), "2016-138T02:09:14.164");
  EXPECT_EQ(label.root().statements.size(), 22u);
}

TEST(Pds3LabelTest, UnitsFollowNumbers) {
  const Pds3Label label = Parse(
      "AZIMUTH_FOV = 45.3642 <deg>\n"
      "EXPOSURE_DURATION = 409.6 <ms>\n"
      "INSTRUMENT_IDLE_TIMEOUT = 300 <s>\n"
      "SPEED = 1.5<M/S>\n"
      "AREA = 2 < KM**2 >\n"
      "END\n");
  EXPECT_DOUBLE_EQ(label.GetReal("AZIMUTH_FOV"), 45.3642);
  EXPECT_EQ(label.Get("AZIMUTH_FOV").unit, "deg");
  EXPECT_EQ(label.Get("EXPOSURE_DURATION").unit, "ms");
  EXPECT_EQ(label.GetInt("INSTRUMENT_IDLE_TIMEOUT"), 300);
  EXPECT_EQ(label.Get("INSTRUMENT_IDLE_TIMEOUT").unit, "s");
  EXPECT_EQ(label.Get("SPEED").unit, "M/S");
  EXPECT_EQ(label.Get("AREA").unit, "KM**2");
}

TEST(Pds3LabelTest, StringsSpanLinesAndKeepTheirRawText) {
  const Pds3Label label = Parse(
      "PRODUCER_INSTITUTION_NAME = \"MULTIMISSION INSTRUMENT PROCESSING \r\n"
      "                             LAB, JET PROPULSION LAB\"\r\n"
      "NEXT = 1\r\n"
      "END\r\n");
  const Pds3Value& v = label.Get("PRODUCER_INSTITUTION_NAME");
  EXPECT_EQ(v.text,
            "MULTIMISSION INSTRUMENT PROCESSING \r\n"
            "                             LAB, JET PROPULSION LAB");
  EXPECT_EQ(v.NormalizedText(), "MULTIMISSION INSTRUMENT PROCESSING LAB, JET PROPULSION LAB");
  EXPECT_EQ(label.GetString("PRODUCER_INSTITUTION_NAME"), v.NormalizedText());
  EXPECT_EQ(v.line, 1);
  EXPECT_EQ(label.Find("NEXT")->line, 3);  // lines inside the string were counted
}

TEST(Pds3LabelTest, SequencesAndSets) {
  const Pds3Label label = Parse(
      "C = (1.01824,0.66285,-1.84556)\n"
      "MATRIX = ((1, 2), (3, 4))\n"
      "ANGLES = (4.73721 <rad>,0.769993 <rad>,0.0 <rad>\n"
      "          ,0.0 <rad>)\n"
      "NAMES = (\"SITE\",\"DRIVE\",\n"
      "         \"POSE\")\n"
      "SET = {RED, 'GREEN', \"BLUE\"}\n"
      "EMPTY = ()\n"
      "END\n");
  EXPECT_EQ(label.GetVector3("C"), Eigen::Vector3d(1.01824, 0.66285, -1.84556));
  const Pds3Value& m = label.Get("MATRIX");
  ASSERT_EQ(m.kind, Pds3ValueKind::kSequence);
  ASSERT_EQ(m.items.size(), 2u);
  EXPECT_EQ(m.items[1].items[0].integer, 3);
  EXPECT_EQ(m.items[1].items[1].integer, 4);
  const Pds3Value& a = label.Get("ANGLES");
  ASSERT_EQ(a.items.size(), 4u);
  EXPECT_DOUBLE_EQ(a.items[1].real, 0.769993);
  EXPECT_EQ(a.items[3].unit, "rad");
  EXPECT_EQ(label.GetReals("ANGLES", 4), (std::vector<double>{4.73721, 0.769993, 0.0, 0.0}));
  EXPECT_EQ(label.GetStrings("NAMES"), (std::vector<std::string>{"SITE", "DRIVE", "POSE"}));
  const Pds3Value& s = label.Get("SET");
  EXPECT_EQ(s.kind, Pds3ValueKind::kSet);
  EXPECT_EQ(s.items.size(), 3u);
  EXPECT_EQ(label.Get("EMPTY").items.size(), 0u);
  EXPECT_EQ(label.Get("NAMES").line, 5);
}

TEST(Pds3LabelTest, NamespacesPointersAndOptionalSpacing) {
  const Pds3Label label = Parse(
      "MSL:LOCAL_MEAN_SOLAR_TIME = \"Sol-01343M13:50:33.488\"\n"
      "MSL:INSTRUMENT_COORD_FRAME_INDEX= \"N/A\"\n"
      "^IMAGE=23\n"
      "TIGHT=(1,2,3)\n"
      "END\n");
  EXPECT_EQ(label.GetString("MSL:LOCAL_MEAN_SOLAR_TIME"), "Sol-01343M13:50:33.488");
  EXPECT_EQ(label.GetString("MSL:INSTRUMENT_COORD_FRAME_INDEX"), "N/A");
  EXPECT_EQ(label.GetInt("^IMAGE"), 23);
  EXPECT_EQ(label.GetReals("TIGHT").size(), 3u);
  EXPECT_EQ(label.root().statements[0].name, "MSL:LOCAL_MEAN_SOLAR_TIME");
}

TEST(Pds3LabelTest, CommentsAreIgnoredAnywhereBetweenTokens) {
  const Pds3Label label = Parse(
      "/* FILE DATA ELEMENTS */\n"
      "RECORD_BYTES /* in bytes */ = /* here */ 2048\n"
      "/* a comment\n"
      "   over two lines */\n"
      "V = (1, /* two */ 2)\n"
      "END /* trailing */\n");
  EXPECT_EQ(label.GetInt("RECORD_BYTES"), 2048);
  EXPECT_EQ(label.GetReals("V").size(), 2u);
  EXPECT_EQ(label.Get("V").line, 5);
}

TEST(Pds3LabelTest, NestedGroupsAndObjects) {
  const Pds3Label label = Parse(
      "LINES = 7\n"
      "GROUP = GEOMETRIC_CAMERA_MODEL_PARMS\n"
      "  MODEL_TYPE = CAHVOR\n"
      "  GROUP = INNER\n"
      "    LINES = 9\n"
      "  END_GROUP\n"  // the name after END_GROUP is optional
      "END_GROUP = GEOMETRIC_CAMERA_MODEL_PARMS\n"
      "OBJECT = TABLE\n"
      "  OBJECT = COLUMN\n    NAME = A\n  END_OBJECT = COLUMN\n"
      "  OBJECT = COLUMN\n    NAME = B\n  END_OBJECT = COLUMN\n"
      "END_OBJECT = TABLE\n"
      "BEGIN_OBJECT = IMAGE\n  LINES = 1024\nEND_OBJECT = image\n"  // names match ignoring case
      "END\n");
  EXPECT_EQ(label.GetInt("LINES"), 7);
  EXPECT_EQ(label.GetInt("GEOMETRIC_CAMERA_MODEL_PARMS/INNER/LINES"), 9);  // keys repeat across blocks
  EXPECT_EQ(label.GetString("geometric_camera_model_parms/model_type"), "CAHVOR");  // lookups ignore case
  EXPECT_EQ(label.GetInt("IMAGE/LINES"), 1024);
  const Pds3Block* table = label.FindBlock("TABLE");
  ASSERT_NE(table, nullptr);
  EXPECT_EQ(table->kind, Pds3Block::Kind::kObject);
  ASSERT_EQ(table->blocks.size(), 2u);  // blocks of the same name are all kept, in order
  EXPECT_EQ(table->blocks[1].Find("NAME")->text, "B");
  EXPECT_EQ(label.FindBlock("TABLE/COLUMN")->Find("NAME")->text, "A");  // the first one
  EXPECT_EQ(label.FindBlock("GEOMETRIC_CAMERA_MODEL_PARMS")->kind, Pds3Block::Kind::kGroup);
  EXPECT_EQ(label.FindBlock("GEOMETRIC_CAMERA_MODEL_PARMS")->line, 2);
  EXPECT_EQ(label.FindBlock("NOPE"), nullptr);
  EXPECT_EQ(label.Find("IMAGE/NOPE"), nullptr);
  EXPECT_EQ(label.Find("NOPE/LINES"), nullptr);
  EXPECT_EQ(label.Find("IMAGE//LINES"), nullptr);
}

TEST(Pds3LabelTest, StopsAtEndAndNeverLooksAtTheBytesAfterIt) {
  std::string text = "A = 1\r\nEND\r\n";
  const size_t label_bytes = text.size();
  text += std::string("\x00\xFF\x89PNG binary\"( unterminated", 26) + "    ";
  const Pds3Label label = Parse(text);
  EXPECT_EQ(label.GetInt("A"), 1);
  EXPECT_EQ(label.label_bytes(), label_bytes);
  // END as the last bytes of the text, without a newline.
  EXPECT_EQ(Parse("A = 1\nEND").label_bytes(), 9u);
}

// ---------------------------------------------------------------------------
// Syntax errors: each names the file, the line and what was expected.

TEST(Pds3LabelTest, SyntaxErrorsNameFileLineAndField) {
  EXPECT_EQ(ParseError("A = 1\nGROUP = G\n  B = 2\nEND_GROUP = H\nEND\n"),
            "t.lbl:4: END_GROUP: expected END_GROUP = G to close GROUP = G (line 2), got END_GROUP = H");
  EXPECT_EQ(ParseError("OBJECT = IMAGE\nEND_GROUP = IMAGE\nEND\n"),
            "t.lbl:2: END_GROUP: expected END_OBJECT to close OBJECT = IMAGE (line 1), got END_GROUP");
  EXPECT_EQ(ParseError("A = 1\nEND_GROUP = X\nEND\n"),
            "t.lbl:2: END_GROUP: expected a matching GROUP = NAME statement before END_GROUP");
  EXPECT_EQ(ParseError("GROUP = G\n  A = 1\nEND\n"),
            "t.lbl:3: GROUP = G: expected END_GROUP to close GROUP = G (line 1) before END");
  EXPECT_EQ(ParseError("GROUP = G\n  A = 1\n"),
            "t.lbl:3: GROUP = G: expected END_GROUP to close GROUP = G (line 1) before the end of the label text");
  EXPECT_EQ(ParseError("A = 1\nB = 2\n"), "t.lbl:3: expected an END statement to close the label");
  EXPECT_EQ(ParseError(""), "t.lbl:1: expected an END statement to close the label");
}

TEST(Pds3LabelTest, UnterminatedStringSequenceCommentUnitAndSymbol) {
  EXPECT_EQ(ParseError("A = 1\nNAME = \"MULTIMISSION\n  LAB\nEND\n"),
            "t.lbl:2: NAME: expected a closing '\"' for the string that starts here");
  EXPECT_EQ(ParseError("GROUP = M\n  MODEL_COMPONENT_2 = (-0.00209933,0.687818,0.725869\n"
                       "  MODEL_COMPONENT_3 = (1, 2, 3)\nEND_GROUP = M\nEND\n"),
            "t.lbl:3: MODEL_COMPONENT_2: expected ',' or ')' to close the sequence opened at line 2, got "
            "'MODEL_COMPONENT_3'");
  EXPECT_EQ(ParseError("S = {A, B\nEND\n"),
            "t.lbl:2: S: expected ',' or '}' to close the set opened at line 1, got 'END'");
  EXPECT_EQ(ParseError("A = (1, 2,\n"), "t.lbl:2: A: expected a value, got the end of the label text");
  EXPECT_EQ(ParseError("A = 1\n/* comment\nB = 2\nEND\n"),
            "t.lbl:2: expected '*/' to close the comment that starts here");
  EXPECT_EQ(ParseError("T = 300 <s\nEND\n"),
            "t.lbl:1: T: expected a closing '>' for the unit that starts here (on the same line)");
  EXPECT_EQ(ParseError("T = 'abc\nEND\n"),
            "t.lbl:1: T: expected a closing ''' for the symbol that starts here (on the same line)");
}

TEST(Pds3LabelTest, MalformedStatementsAndValues) {
  EXPECT_EQ(ParseError("A = 1\nA = 2\nEND\n"),
            "t.lbl:2: A: expected each name at most once per label level (first given at line 1)");
  EXPECT_EQ(ParseError("GROUP = G\n  X = 1\n  x = 2\nEND_GROUP\nEND\n"),
            "t.lbl:3: x: expected each name at most once per GROUP = G (first given at line 2)");
  EXPECT_EQ(ParseError("A 1\nEND\n"), "t.lbl:1: A: expected '=' after A, got '1'");
  EXPECT_EQ(ParseError("A =\nEND\n"), "t.lbl:2: A: expected a value, got 'END' (a value is missing?)");
  EXPECT_EQ(ParseError("A = N/A\nEND\n"),
            "t.lbl:1: expected a statement (NAME = value) or a value, got the character '/'");
  EXPECT_EQ(ParseError("= 1\nEND\n"), "t.lbl:1: expected a statement (NAME = value), got '='");
  EXPECT_EQ(ParseError("A = \x01\nEND\n"),
            "t.lbl:1: A: expected a statement (NAME = value) or a value, got the character '\\x01'");
  EXPECT_EQ(ParseError("A = ^B\nEND\n"), "t.lbl:1: A: expected a value, got the pointer name '^B'");
  EXPECT_EQ(ParseError("A = 1.2.3\nEND\n"),
            "t.lbl:1: A: expected a number, a based integer (16#FF#) or a date/time (2016-05-17T02:09:14.164), got "
            "1.2.3");
  EXPECT_EQ(ParseError("A = 2016-13-01\nEND\n"),
            "t.lbl:1: A: expected a number, a based integer (16#FF#) or a date/time (2016-05-17T02:09:14.164), got "
            "2016-13-01");
  EXPECT_EQ(ParseError("A = 2#0102#\nEND\n"),
            "t.lbl:1: A: expected a based integer such as 16#FF# or 2#0101#, got 2#0102#");
  EXPECT_EQ(ParseError("A = 17#1#\nEND\n"), "t.lbl:1: A: expected a radix from 2 to 16, got 17#1#");
  EXPECT_EQ(ParseError("A = 16#FFFFFFFFFFFFFFFFF#\nEND\n"),
            "t.lbl:1: A: expected an integer within the 64-bit range, got 16#FFFFFFFFFFFFFFFFF#");
  EXPECT_EQ(ParseError("A = 99999999999999999999\nEND\n"),
            "t.lbl:1: A: expected an integer within the 64-bit range, got 99999999999999999999");
  EXPECT_EQ(ParseError("A = 1e999\nEND\n"),
            "t.lbl:1: A: expected a real number within the double range, got 1e999");
  EXPECT_EQ(ParseError("A = \"x\" <m>\nEND\n"),
            "t.lbl:1: A: expected a unit only after a number, got the unit <m>");
  EXPECT_EQ(ParseError("A = 2016-05-17 <d>\nEND\n"), "t.lbl:1: A: expected a unit only after a number, got the unit <d>");
  EXPECT_EQ(ParseError("S = {(1, 2)}\nEND\n"), "t.lbl:1: S: expected only scalar values in a set");
  EXPECT_EQ(ParseError("GROUP = ^X\nEND_GROUP\nEND\n"), "t.lbl:1: GROUP: expected a name for the GROUP, got '^X'");
  // Extreme 64-bit values are exact.
  EXPECT_EQ(Parse("A = -9223372036854775808\nB = -16#8000000000000000#\nEND").GetInt("B"),
            std::numeric_limits<int64_t>::min());
}

TEST(Pds3LabelTest, NestingDepthIsBounded) {
  std::string deep_groups;
  for (int i = 0; i < kPds3MaxNestingDepth; ++i) deep_groups += "GROUP = G" + std::to_string(i) + "\n";
  std::string closing;
  for (int i = 0; i < kPds3MaxNestingDepth; ++i) closing += "END_GROUP\n";
  EXPECT_NO_THROW(Parse(deep_groups + closing + "END\n"));
  EXPECT_THAT(ParseError(deep_groups + "GROUP = TOO_DEEP\n"),
              HasSubstr(":65: GROUP: expected GROUP/OBJECT blocks and sequences nested at most 64 deep"));
  const std::string parens(100000, '(');
  EXPECT_THAT(ParseError("A = " + parens), HasSubstr("t.lbl:1: A: expected GROUP/OBJECT blocks and sequences nested"));
  EXPECT_NO_THROW(Parse("A = " + std::string(64, '(') + "1" + std::string(64, ')') + "\nEND"));
}

// ---------------------------------------------------------------------------
// Typed getters.

TEST(Pds3LabelTest, TypedGettersReportMissingAndMistypedKeywords) {
  const Pds3Label label = Parse(
      "GROUP = GEOMETRIC_CAMERA_MODEL_PARMS\n"
      "  MODEL_COMPONENT_1 = (1.0, 2.0)\n"
      "  MODEL_TYPE = CAHVOR\n"
      "  NAMES = (\"A\", 2)\n"
      "END_GROUP = GEOMETRIC_CAMERA_MODEL_PARMS\n"
      "END\n");
  EXPECT_EQ(ErrorMessage([&] { label.GetVector3("GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1"); }),
            "t.lbl:2: GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1: expected a sequence of 3 numbers, got a "
            "sequence of 2 values");
  EXPECT_EQ(ErrorMessage([&] { label.GetVector3("GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_2"); }),
            "t.lbl: GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_2: expected a sequence of 3 numbers (no such "
            "keyword in the label)");
  EXPECT_EQ(ErrorMessage([&] { label.GetReal("GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_TYPE"); }),
            "t.lbl:3: GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_TYPE: expected a number, got the symbol CAHVOR");
  EXPECT_EQ(ErrorMessage([&] { label.GetInt("GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1"); }),
            "t.lbl:2: GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1: expected an integer, got a sequence of 2 "
            "values");
  EXPECT_EQ(ErrorMessage([&] { label.GetString("GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1"); }),
            "t.lbl:2: GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1: expected a string or symbol, got a "
            "sequence of 2 values");
  EXPECT_EQ(ErrorMessage([&] { label.GetStrings("GEOMETRIC_CAMERA_MODEL_PARMS/NAMES"); }),
            "t.lbl:4: GEOMETRIC_CAMERA_MODEL_PARMS/NAMES: expected a sequence of strings, got a sequence of 2 "
            "values");
  EXPECT_EQ(ErrorMessage([&] { label.GetBlock("IMAGE"); }),
            "t.lbl: IMAGE: expected a GROUP or OBJECT of that name (not in the label)");
  EXPECT_THAT(ErrorMessage([&] { Parse("X = 1.5 <m>\nEND").GetInt("X"); }),
              HasSubstr("expected an integer, got the real number 1.5 <m>"));
  EXPECT_THAT(ErrorMessage([&] { Parse("X = \"a\n  b\"\nEND").GetInt("X"); }),
              HasSubstr("expected an integer, got the string \"a b\""));
}

// ---------------------------------------------------------------------------
// Pointers.

TEST(Pds3LabelTest, ResolvesEveryPointerForm) {
  const std::string records = "RECORD_BYTES = 2048\n";
  const auto pointer = [&](const std::string& value) {
    return Pds3Label::Parse(records + "^IMAGE = " + value + "\nEND\n", "/data/sol1343/x.LBL").GetPointer("IMAGE");
  };
  Pds3Pointer p = pointer("23");
  EXPECT_TRUE(p.attached);
  EXPECT_EQ(p.file, std::filesystem::path("/data/sol1343/x.LBL"));
  EXPECT_EQ(p.offset, 22u * 2048u);  // records count from 1
  p = pointer("12289 <BYTES>");
  EXPECT_TRUE(p.attached);
  EXPECT_EQ(p.offset, 12288u);  // so do bytes
  p = pointer("\"X.IMG\"");
  EXPECT_FALSE(p.attached);
  EXPECT_EQ(p.file, std::filesystem::path("/data/sol1343/X.IMG"));
  EXPECT_EQ(p.offset, 0u);
  p = pointer("(\"X.IMG\"\n       ,23)");
  EXPECT_EQ(p.file, std::filesystem::path("/data/sol1343/X.IMG"));
  EXPECT_EQ(p.offset, 22u * 2048u);
  p = pointer("(\"X.IMG\", 13 <bytes>)");
  EXPECT_EQ(p.offset, 12u);
  p = pointer("(\"X.IMG\")");
  EXPECT_EQ(p.offset, 0u);
}

TEST(Pds3LabelTest, RejectsMalformedPointers) {
  const auto error = [](const std::string& text) {
    return ErrorMessage([&] { Pds3Label::Parse(text, "x.LBL").GetPointer("IMAGE"); });
  };
  EXPECT_EQ(error("^IMAGE = 23\nEND"), "x.LBL: RECORD_BYTES: expected an integer (no such keyword in the label)");
  EXPECT_EQ(error("RECORD_BYTES = 0\n^IMAGE = 23\nEND"), "x.LBL:1: RECORD_BYTES: expected a positive integer, got 0");
  EXPECT_EQ(error("RECORD_BYTES = 10\n^IMAGE = 0\nEND"),
            "x.LBL:2: ^IMAGE: expected a record or byte number >= 1 (PDS3 counts from 1), got 0");
  EXPECT_EQ(error("^IMAGE = 5 <KB>\nEND"), "x.LBL:1: ^IMAGE: expected a location in records or <BYTES>, got the unit <KB>");
  EXPECT_EQ(error("^IMAGE = (\"/etc/X.IMG\", 1)\nEND"),
            "x.LBL:1: ^IMAGE: expected a data file name relative to the label's folder, got \"/etc/X.IMG\"");
  EXPECT_THAT(error("^IMAGE = (1, 2)\nEND"), HasSubstr("x.LBL:1: ^IMAGE: expected a record number, N <BYTES>"));
  EXPECT_EQ(error("RECORD_BYTES = 9223372036854775807\n^IMAGE = 4\nEND"),
            "x.LBL:2: ^IMAGE: expected a record number whose byte offset fits 64 bits");
  EXPECT_THAT(error("A = 1\nEND"), HasSubstr("x.LBL: ^IMAGE: expected a record number"));
}

// ---------------------------------------------------------------------------
// Reading files and images.

TEST(Pds3LabelTest, BinaryFileWithoutEndFailsCleanly) {
  testing::TempDir dir;
  std::string bytes(3 << 20, '\0');
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>((i * 2654435761u) >> 13);
  testing::WriteText(dir / "noise.img", bytes);
  EXPECT_THAT(ErrorMessage([&] { Pds3Label::Read(dir / "noise.img"); }),
              HasSubstr("noise.img:1: expected a statement (NAME = value)"));
  // A label-like file that is too long: the error names the limit.
  std::string long_label;
  while (long_label.size() < (2 << 20)) long_label += "K" + std::to_string(long_label.size()) + " = 1\n";
  testing::WriteText(dir / "long.lbl", long_label);
  EXPECT_THAT(ErrorMessage([&] { Pds3Label::Read(dir / "long.lbl"); }),
              HasSubstr("expected an END statement within the first 1048576 bytes"));
  EXPECT_EQ(ErrorMessage([&] { Pds3Label::Read(dir / "missing.lbl"); }),
            (dir / "missing.lbl").string() + ": expected a readable file");
}

// Writes an image with an attached label: `label` (without END), padded to
// `label_bytes`, then `pixels`.
std::filesystem::path WriteAttached(const testing::TempDir& dir, const std::string& name, const std::string& label,
                                    size_t label_bytes, const std::string& pixels) {
  std::string text = label + "END\r\n";
  EXPECT_LE(text.size(), label_bytes);
  text.resize(label_bytes, ' ');
  testing::WriteText(dir / name, text + pixels);
  return dir / name;
}

TEST(Pds3ImageTest, ReadsEachSampleTypeAndByteOrder) {
  testing::TempDir dir;
  const std::string header = "RECORD_BYTES = 8\nLABEL_RECORDS = 64\n^IMAGE = 65\n";
  const auto image = [&](const std::string& type, int bits, const std::string& pixels, const std::string& extra = "") {
    const std::string label = header + "OBJECT = IMAGE\n LINES = 2\n LINE_SAMPLES = 2\n SAMPLE_TYPE = " + type +
                              "\n SAMPLE_BITS = " + std::to_string(bits) + "\n" + extra +
                              "END_OBJECT = IMAGE\n";
    return ReadPds3Image(WriteAttached(dir, "i.img", label, 512, pixels));
  };
  const std::string be16("\x01\x02\x80\x00\x00\x03\xFF\xFF", 8);
  Pds3Image u = image("MSB_UNSIGNED_INTEGER", 16, be16, " SAMPLE_BIT_MASK = 16#0FFF#\n");
  ASSERT_EQ(u.pixels.type(), CV_16UC1);
  EXPECT_EQ(u.pixels.at<uint16_t>(0, 0), 0x0102);
  EXPECT_EQ(u.pixels.at<uint16_t>(0, 1), 0x8000);
  EXPECT_EQ(u.pixels.at<uint16_t>(1, 0), 3);
  EXPECT_EQ(u.pixels.at<uint16_t>(1, 1), 0xFFFF);  // raw: the mask is reported, not applied
  EXPECT_EQ(u.sample_bit_mask, std::optional<uint64_t>(0x0FFF));
  EXPECT_EQ(u.location.offset, 512u);
  EXPECT_TRUE(u.location.attached);

  Pds3Image s = image("MSB_INTEGER", 16, be16);
  ASSERT_EQ(s.pixels.type(), CV_16SC1);
  EXPECT_EQ(s.pixels.at<int16_t>(0, 1), -32768);
  EXPECT_EQ(s.pixels.at<int16_t>(1, 1), -1);
  EXPECT_FALSE(s.sample_bit_mask.has_value());

  Pds3Image l = image("LSB_UNSIGNED_INTEGER", 16, be16);
  EXPECT_EQ(l.pixels.at<uint16_t>(0, 0), 0x0201);
  EXPECT_EQ(l.pixels.at<uint16_t>(1, 0), 0x0300);
  Pds3Image pc = image("PC_INTEGER", 16, be16);
  EXPECT_EQ(pc.pixels.at<int16_t>(0, 1), 0x0080);

  Pds3Image b = image("UNSIGNED_INTEGER", 8, std::string("\x00\x7F\x80\xFF", 4));
  ASSERT_EQ(b.pixels.type(), CV_8UC1);
  EXPECT_EQ(b.pixels.at<uint8_t>(1, 1), 255);
  Pds3Image sb = image("INTEGER", 8, std::string("\x00\x7F\x80\xFF", 4));
  ASSERT_EQ(sb.pixels.type(), CV_8SC1);
  EXPECT_EQ(sb.pixels.at<int8_t>(1, 0), -128);

  // 1.5f = 0x3FC00000 big-endian; -2.0f = 0xC0000000.
  const std::string be_float("\x3F\xC0\x00\x00\xC0\x00\x00\x00\x00\x00\x00\x00\x3F\x80\x00\x00", 16);
  Pds3Image f = image("IEEE_REAL", 32, be_float);
  ASSERT_EQ(f.pixels.type(), CV_32FC1);
  EXPECT_EQ(f.pixels.at<float>(0, 0), 1.5f);
  EXPECT_EQ(f.pixels.at<float>(0, 1), -2.0f);
  EXPECT_EQ(f.pixels.at<float>(1, 1), 1.0f);

  EXPECT_THAT(ErrorMessage([&] { image("VAX_REAL", 32, be_float); }),
              HasSubstr(":7: IMAGE/SAMPLE_TYPE: expected an integer or IEEE/PC real sample type"));
  EXPECT_THAT(ErrorMessage([&] { image("MSB_UNSIGNED_INTEGER", 32, be_float); }),
              HasSubstr(":8: IMAGE/SAMPLE_BITS: expected 8 or 16 bits for integers"));
  EXPECT_THAT(ErrorMessage([&] { image("MSB_INTEGER", 16, be16, " BANDS = 3\n"); }),
              HasSubstr(":9: IMAGE/BANDS: expected 1 (multi-band images are not supported), got 3"));
  EXPECT_EQ(image("MSB_INTEGER", 16, be16, " BANDS = 1\n").pixels.rows, 2);
  EXPECT_EQ(image("MSB_INTEGER", 16, be16, " ENCODING_TYPE = \"N/A\"\n").pixels.rows, 2);
  EXPECT_THAT(ErrorMessage([&] { image("MSB_INTEGER", 16, be16, " ENCODING_TYPE = \"MSLMMM-COMPRESSED\"\n"); }),
              HasSubstr(":9: IMAGE/ENCODING_TYPE: expected uncompressed samples (N/A or NONE), got MSLMMM-COMPRESSED"));
}

TEST(Pds3ImageTest, SkipsLinePrefixAndSuffixBytes) {
  testing::TempDir dir;
  const std::string label =
      "RECORD_BYTES = 64\n^IMAGE = 257 <BYTES>\nOBJECT = IMAGE\n LINES = 2\n LINE_SAMPLES = 3\n"
      " SAMPLE_TYPE = MSB_UNSIGNED_INTEGER\n SAMPLE_BITS = 8\n LINE_PREFIX_BYTES = 2\n LINE_SUFFIX_BYTES = 1\n"
      "END_OBJECT = IMAGE\n";
  const Pds3Image image = ReadPds3Image(WriteAttached(dir, "p.img", label, 256, "pp123spp456s"));
  EXPECT_EQ(image.pixels.at<uint8_t>(0, 0), '1');
  EXPECT_EQ(image.pixels.at<uint8_t>(0, 2), '3');
  EXPECT_EQ(image.pixels.at<uint8_t>(1, 0), '4');
  EXPECT_EQ(image.pixels.at<uint8_t>(1, 2), '6');
}

// A label may not ask for more than kMaxPds3ImageBytes, whatever the data
// file's size (a sparse file passes any size check): refused before
// anything is allocated, naming LINES and the sizes.
TEST(Pds3ImageTest, AbsurdImageSizesAreRefusedBeforeAllocating) {
  testing::TempDir dir;
  const auto label = [](const std::string& lines, const std::string& samples, int bits) {
    return "RECORD_BYTES = 64\n^IMAGE = 257 <BYTES>\nOBJECT = IMAGE\n LINES = " + lines + "\n LINE_SAMPLES = " +
           samples + "\n SAMPLE_TYPE = MSB_UNSIGNED_INTEGER\n SAMPLE_BITS = " + std::to_string(bits) +
           "\nEND_OBJECT = IMAGE\n";
  };
  const std::filesystem::path huge = WriteAttached(dir, "h.img", label("200000", "200000", 16), 256, "xx");
  std::error_code ec;
  std::filesystem::resize_file(huge, uintmax_t{80'000'000'256}, ec);  // sparse
  EXPECT_EQ(ErrorMessage([&] { ReadPds3Image(huge); }),
            huge.string() + ":4: IMAGE/LINES: expected an image of at most 4096 MiB (LINES x LINE_SAMPLES x "
                            "SAMPLE_BITS / 8), got 76293 MiB (200000 x 200000 x 2)");
  std::filesystem::remove(huge);
  // Just above the bound, and the largest side PDS3 allows with one sample per line.
  EXPECT_THAT(ErrorMessage([&] { ReadPds3Image(WriteAttached(dir, "a.img", label("65537", "65536", 8), 256, "")); }),
              HasSubstr("IMAGE/LINES: expected an image of at most 4096 MiB"));
  EXPECT_THAT(ErrorMessage([&] { ReadPds3Image(WriteAttached(dir, "b.img", label("2147483647", "1", 8), 256, "")); }),
              HasSubstr("IMAGE: expected 2147483903 bytes"));  // 2 GiB asked, within the bound: the size check speaks
}

TEST(Pds3ImageTest, DetachedLabelFindsItsDataFileIgnoringCase) {
  testing::TempDir dir;
  testing::WriteText(dir / "scene.lbl",
                     "RECORD_BYTES = 4\n^IMAGE = (\"SCENE.IMG\", 2)\nOBJECT = IMAGE\n LINES = 1\n LINE_SAMPLES = 2\n"
                     " SAMPLE_TYPE = LSB_INTEGER\n SAMPLE_BITS = 16\nEND_OBJECT = IMAGE\nEND\n");
  testing::WriteText(dir / "scene.img", std::string("....\x01\x00\xFE\xFF", 8));
  const Pds3Image image = ReadPds3Image(dir / "scene.lbl");
  EXPECT_FALSE(image.location.attached);
  EXPECT_EQ(image.location.file, dir / "scene.img");
  EXPECT_EQ(image.location.offset, 4u);
  EXPECT_EQ(image.pixels.at<int16_t>(0, 0), 1);
  EXPECT_EQ(image.pixels.at<int16_t>(0, 1), -2);
  std::filesystem::remove(dir / "scene.img");
  EXPECT_THAT(ErrorMessage([&] { ReadPds3Image(dir / "scene.lbl"); }),
              HasSubstr("SCENE.IMG: expected a readable data file (named by ^IMAGE in"));
}

// ---------------------------------------------------------------------------
// The real MSL Navcam product.

class Pds3NavcamTest : public ::testing::Test {
 protected:
  static std::filesystem::path Lbl() { return testing::DataDir() / kNavcamLbl; }
  static std::filesystem::path Img() { return testing::DataDir() / kNavcamImg; }
};

TEST_F(Pds3NavcamTest, ParsesTheDetachedAndTheAttachedLabel) {
  TRV_REQUIRE_DATA("msl_navcam");
  const Pds3Label lbl = Pds3Label::Read(Lbl());
  const Pds3Label img = Pds3Label::Read(Img());
  for (const Pds3Label* label : {&lbl, &img}) {
    SCOPED_TRACE(label->path().string());
    EXPECT_EQ(label->GetInt("RECORD_BYTES"), 2048);
    EXPECT_EQ(label->GetInt("FILE_RECORDS"), 1046);
    EXPECT_EQ(label->GetInt("LABEL_RECORDS"), 14);
    EXPECT_EQ(label->GetInt("IMAGE/LINES"), 1024);
    EXPECT_EQ(label->GetInt("IMAGE/LINE_SAMPLES"), 1024);
    EXPECT_EQ(label->GetString("IMAGE/SAMPLE_TYPE"), "MSB_INTEGER");
    EXPECT_EQ(label->GetInt("IMAGE/SAMPLE_BIT_MASK"), 0x0FFF);
    EXPECT_EQ(label->GetString("INSTRUMENT_ID"), "NAV_LEFT_B");
    EXPECT_EQ(label->GetString("START_TIME"), "2016-05-17T02:09:14.164");
    EXPECT_EQ(label->GetString("PRODUCER_INSTITUTION_NAME"),
              "MULTIMISSION INSTRUMENT PROCESSING LAB, JET PROPULSION LAB");
    // The image object starts at record 23 in both: 22 × 2048 bytes into the IMG.
    const Pds3Pointer p = label->GetPointer("IMAGE");
    EXPECT_EQ(p.offset, 22u * 2048u);
    EXPECT_EQ(p.file.filename(), "NLB_516721703EDR_F0540992CCAM15900M1.IMG");
  }
  EXPECT_FALSE(lbl.GetPointer("IMAGE").attached);
  EXPECT_TRUE(img.GetPointer("IMAGE").attached);
  // The detached label's group and namespaced names.
  EXPECT_EQ(lbl.GetVector3("GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1"),
            Eigen::Vector3d(1.01824, 0.66285, -1.84556));
  EXPECT_EQ(lbl.GetString("MSL:LOCAL_MEAN_SOLAR_TIME"), "Sol-01343M13:50:33.488");
  EXPECT_EQ(lbl.GetString("OBSERVATION_REQUEST_PARMS/MSL:INSTRUMENT_COORD_FRAME_INDEX"), "N/A");
  EXPECT_EQ(lbl.Get("INSTRUMENT_STATE_PARMS/EXPOSURE_DURATION").unit, "ms");
  EXPECT_DOUBLE_EQ(lbl.GetReal("INSTRUMENT_STATE_PARMS/EXPOSURE_DURATION"), 409.6);
  EXPECT_EQ(lbl.Get("MSL:TELEMETRY_SOURCE_START_TIME").kind, Pds3ValueKind::kDateTime);
  EXPECT_EQ(lbl.GetReals("COMPRESSION_PARMS/INST_CMPRS_SEGMENT_QUALITY").size(), 32u);
  EXPECT_EQ(lbl.GetStrings("INSTRUMENT_STATE_PARMS/INSTRUMENT_TEMPERATURE_NAME").size(), 24u);
  // The attached one stops at its END, inside the 14 label records.
  EXPECT_LE(img.label_bytes(), 14u * 2048u);
  EXPECT_EQ(img.GetVector3("GEOMETRIC_CAMERA_MODEL/MODEL_COMPONENT_1"), Eigen::Vector3d(1.01824, 0.66285, -1.84556));
}

// The label's IMAGE statistics are an independent check of offset and byte
// order: a wrong offset or byte swap changes every one of them.
TEST_F(Pds3NavcamTest, PixelsReproduceTheLabelStatistics) {
  TRV_REQUIRE_DATA("msl_navcam");
  for (const std::filesystem::path& path : {Lbl(), Img()}) {
    SCOPED_TRACE(path.string());
    const Pds3Label label = Pds3Label::Read(path);
    const Pds3Image image = ReadPds3Image(label);
    ASSERT_EQ(image.pixels.rows, label.GetInt("IMAGE/LINES"));
    ASSERT_EQ(image.pixels.cols, label.GetInt("IMAGE/LINE_SAMPLES"));
    ASSERT_EQ(image.pixels.type(), CV_16SC1);
    EXPECT_EQ(image.sample_bit_mask, std::optional<uint64_t>(label.GetInt("IMAGE/SAMPLE_BIT_MASK")));

    double sum = 0.0, sum_sq = 0.0;
    int64_t checksum = 0;
    int minimum = 1 << 30, maximum = -(1 << 30);
    std::vector<int> values;
    values.reserve(image.pixels.total());
    for (int r = 0; r < image.pixels.rows; ++r) {
      for (int c = 0; c < image.pixels.cols; ++c) {
        const int v = image.pixels.at<int16_t>(r, c);
        sum += v;
        sum_sq += static_cast<double>(v) * v;
        checksum += v;
        minimum = std::min(minimum, v);
        maximum = std::max(maximum, v);
        values.push_back(v);
      }
    }
    const double n = static_cast<double>(image.pixels.total());
    const double sample_std = std::sqrt((sum_sq - sum * sum / n) / (n - 1.0));
    std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
    // CHECKSUM is the exact sum of all samples: it pins offset and byte order.
    EXPECT_EQ(checksum, label.GetInt("IMAGE/CHECKSUM"));  // 1236466374
    // MEAN and STANDARD_DEVIATION are printed to 4 decimals; both match when
    // divided by N - 1, as the producing software evidently does for both:
    // Σx/(N-1) = 1179.18735 → 1179.1873, while Σx/N = 1179.18622 would not.
    EXPECT_NEAR(sum / (n - 1.0), label.GetReal("IMAGE/MEAN"), 0.5e-4);                // 1179.1873
    EXPECT_NEAR(sample_std, label.GetReal("IMAGE/STANDARD_DEVIATION"), 0.5e-4);      // 405.8745
    EXPECT_EQ(minimum, label.GetInt("IMAGE/MINIMUM"));                                 // 99
    EXPECT_EQ(maximum, label.GetInt("IMAGE/MAXIMUM"));                                 // 4095
    EXPECT_EQ(values[values.size() / 2], label.GetInt("IMAGE/MEDIAN"));                // 1227
    EXPECT_LE(maximum, *image.sample_bit_mask);           // 12-bit data
  }
}

TEST_F(Pds3NavcamTest, PixelsEqualGdalsPdsDriver) {
  TRV_REQUIRE_DATA("msl_navcam");
  GDALAllRegister();
  const CPLConfigOptionSetter no_aux_files("GDAL_PAM_ENABLED", "NO", false);  // never write beside the data
  for (const std::filesystem::path& path : {Lbl(), Img()}) {
    SCOPED_TRACE(path.string());
    const Pds3Image image = ReadPds3Image(path);
    GDALDataset* ds = static_cast<GDALDataset*>(GDALOpen(path.c_str(), GA_ReadOnly));
    ASSERT_NE(ds, nullptr);
    EXPECT_STREQ(ds->GetDriver()->GetDescription(), "PDS");
    ASSERT_EQ(ds->GetRasterXSize(), image.pixels.cols);
    ASSERT_EQ(ds->GetRasterYSize(), image.pixels.rows);
    GDALRasterBand* band = ds->GetRasterBand(1);
    EXPECT_EQ(band->GetRasterDataType(), GDT_Int16);
    cv::Mat gdal_pixels(image.pixels.rows, image.pixels.cols, CV_16SC1);
    ASSERT_EQ(band->RasterIO(GF_Read, 0, 0, gdal_pixels.cols, gdal_pixels.rows, gdal_pixels.data, gdal_pixels.cols,
                             gdal_pixels.rows, GDT_Int16, 0, 0),
              CE_None);
    GDALClose(ds);
    EXPECT_EQ(cv::countNonZero(gdal_pixels != image.pixels), 0);
  }
}

TEST_F(Pds3NavcamTest, TruncatedImageFailsNamingTheExpectedSize) {
  TRV_REQUIRE_DATA("msl_navcam");
  testing::TempDir dir;
  const std::string bytes = ReadFileBytes(Img());
  ASSERT_EQ(bytes.size(), kNavcamImgBytes);
  const std::filesystem::path truncated = dir / "NLB_516721703EDR_F0540992CCAM15900M1.IMG";
  testing::WriteText(truncated, bytes.substr(0, bytes.size() - 1000));
  EXPECT_EQ(ErrorMessage([&] { ReadPds3Image(truncated); }),
            truncated.string() +
                ": IMAGE: expected 2142208 bytes (1024 lines of 2048 bytes from byte offset 45056), got 2141208");
  // The detached label beside it reads the same truncated file and fails the same way.
  std::filesystem::copy_file(Lbl(), dir / "NLB_516721703EDR_F0540992CCAM15900M1.LBL");
  EXPECT_THAT(ErrorMessage([&] { ReadPds3Image(dir / "NLB_516721703EDR_F0540992CCAM15900M1.LBL"); }),
              HasSubstr(": IMAGE: expected 2142208 bytes"));
  // Cut inside the attached label (in the middle of a name on line 112): no END.
  testing::WriteText(truncated, bytes.substr(0, 5000));
  EXPECT_EQ(ErrorMessage([&] { ReadPds3Image(truncated); }),
            truncated.string() + ":112: MODEL_CO: expected '=' after MODEL_CO, got the end of the label text");
}

}  // namespace
}  // namespace traverse
