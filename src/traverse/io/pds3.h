// PDS3 labels and the images they describe.
//
// A PDS3 label is text in the Object Description Language (ODL; PDS3
// Standards Reference, ch. 12): `NAME = value` statements, nested
// `GROUP = X ... END_GROUP = X` and `OBJECT = X ... END_OBJECT = X` blocks,
// and a closing `END`. The label either heads the data file ("attached",
// e.g. an MSL EDR .IMG) or sits in its own file ("detached", .LBL) and points
// at the data with `^IMAGE = ("FILE.IMG", 23)`.
//
//   Pds3Label label = Pds3Label::Read("NLB_..._M1.LBL");
//   Eigen::Vector3d c = label.GetVector3("GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1");
//   int64_t lines = label.GetInt("IMAGE/LINES");
//   Pds3Pointer where = label.GetPointer("IMAGE");  // file + byte offset
//
//   Pds3Image image = ReadPds3Image("NLB_..._M1.IMG");  // attached or detached label
//   cv::Mat pixels = image.pixels;                      // CV_16S for MSB_INTEGER, 16 bits
//
// The parser is a recursive-descent parser over the whole ODL value grammar
// (integers, reals, based integers, strings, symbols, dates/times, units,
// sequences, sets). It reads the file from its start and stops at END, so it
// never interprets image bytes; a file without END within the size limit
// fails with an Error. Every syntax error names the file and line. Nesting
// (blocks and sequences together) is bounded by kPds3MaxNestingDepth.
//
// What is not supported, and why, is listed in docs/formats/pds3.md.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace traverse {

// Labels longer than this are refused: a binary file that happens to have no
// END statement fails after reading at most this many bytes.
inline constexpr size_t kPds3MaxLabelBytes = size_t{1} << 20;  // 1 MiB
// Maximum nesting of GROUP/OBJECT blocks and sequences/sets, counted together.
// Real labels nest 2-3 deep; the bound keeps hostile input from exhausting
// the stack of the recursive-descent parser.
inline constexpr int kPds3MaxNestingDepth = 64;

enum class Pds3ValueKind {
  kInteger,   // 42, -7, +3, 2#0000111111111111#, 16#FF#; `real` holds it too
  kReal,      // 1.0, -4.2e-3, .5, 1E3
  kString,    // "quoted text", may span lines
  kSymbol,    // a bare literal (CAHVOR, N) or a 'symbol' in apostrophes
  kDateTime,  // 2016-05-17T02:09:14.164, 2016-138T02:09:14.164, 12:00:00Z
  kSequence,  // (1, 2, 3), ((1, 2), (3, 4)), ("A", "B")
  kSet,       // {RED, GREEN}
};

// "integer", "real", "string", "symbol", "date/time", "sequence", "set".
std::string_view Pds3ValueKindName(Pds3ValueKind kind);

struct Pds3Value {
  Pds3ValueKind kind = Pds3ValueKind::kSymbol;
  // The text as written: for strings the characters between the quotes with
  // line breaks and indentation kept; for symbols without apostrophes; for
  // numbers and dates the token (e.g. "2#0000111111111111#").
  std::string text;
  int64_t integer = 0;  // kInteger
  double real = 0.0;    // kInteger and kReal: the numeric value
  std::string unit;     // "rad" for `4.73721 <rad>`; empty when none
  std::vector<Pds3Value> items;  // kSequence and kSet, in order
  int line = 0;                  // 1-based line where the value starts

  bool IsNumber() const { return kind == Pds3ValueKind::kInteger || kind == Pds3ValueKind::kReal; }
  // String, symbol or date/time.
  bool IsText() const {
    return kind == Pds3ValueKind::kString || kind == Pds3ValueKind::kSymbol || kind == Pds3ValueKind::kDateTime;
  }
  // For strings: every run of whitespace (line breaks and the indentation of
  // continuation lines included) collapsed to one space, ends trimmed, which
  // is how PDS3 says multi-line text is to be read. Other kinds: `text`.
  std::string NormalizedText() const;
  // For error messages: `the integer 42`, `the string "abc"`, `a sequence of 2 values`.
  std::string Describe() const;
};

struct Pds3Statement {
  std::string name;  // as written: "LINES", "MSL:LOCAL_MEAN_SOLAR_TIME", "^IMAGE"
  Pds3Value value;
  int line = 0;
};

// The label itself, or one GROUP or OBJECT in it. Names are unique among the
// statements of one block (ODL requires it; a repeat is a parse error), but
// the same name may appear in other blocks, and several child blocks may
// share a name (e.g. the COLUMN objects of a TABLE). Lookups ignore case.
struct Pds3Block {
  enum class Kind { kLabel, kGroup, kObject };
  Kind kind = Kind::kLabel;
  std::string name;  // "IMAGE"; empty for the label
  int line = 0;      // line of the GROUP/OBJECT statement
  std::vector<Pds3Statement> statements;  // attributes and pointers, in file order
  std::vector<Pds3Block> blocks;          // nested GROUPs and OBJECTs, in file order

  // `path` is "NAME" or "BLOCK/.../NAME", relative to this block; each BLOCK
  // is the first child of that name. nullptr when absent.
  const Pds3Statement* FindStatement(std::string_view path) const;
  const Pds3Value* Find(std::string_view path) const;
  // `path` is "BLOCK" or "BLOCK/BLOCK/...". nullptr when absent.
  const Pds3Block* FindBlock(std::string_view path) const;
};

// Where a pointer statement (`^IMAGE = ...`) says an object's bytes start.
struct Pds3Pointer {
  // The data file: the label's own path for attached data, otherwise the
  // named file in the label's folder, spelled as the label spells it (see
  // FindPds3DataFile for archives whose file names changed case).
  std::filesystem::path file;
  uint64_t offset = 0;    // of the object's first byte from the file start (0-based)
  bool attached = true;   // the data follow the label in the same file
};

class Pds3Label {
 public:
  // Parses ODL text up to its END statement; text after END is ignored.
  // `label_path` names the source in errors and anchors the file names of
  // pointers; the text is not read from it.
  static Pds3Label Parse(std::string_view text, const std::filesystem::path& label_path);

  // Reads the label at the start of `path`: a detached .LBL or a data file
  // with an attached label. Reads at most `max_label_bytes` and never past
  // END's line; throws Error if END is not found within them.
  static Pds3Label Read(const std::filesystem::path& path, size_t max_label_bytes = kPds3MaxLabelBytes);

  const Pds3Block& root() const { return root_; }
  const std::filesystem::path& path() const { return path_; }
  // Bytes of the label text up to and including the line that holds END.
  size_t label_bytes() const { return label_bytes_; }

  // Lookups by path relative to the label, e.g. "IMAGE/LINES",
  // "GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1", "^IMAGE".
  const Pds3Value* Find(std::string_view path) const { return root_.Find(path); }
  const Pds3Block* FindBlock(std::string_view path) const { return root_.FindBlock(path); }

  // Typed getters. Each throws Error(label file, path, expectation) when the
  // keyword is missing, and Error(label file, line, path, expectation) when
  // it holds the wrong kind of value, e.g.
  //   "x.LBL:93: GEOMETRIC_CAMERA_MODEL_PARMS/MODEL_COMPONENT_1: expected a
  //    sequence of 3 numbers, got a sequence of 2 values".
  // Units are not checked here: read them from Get(path).unit.
  const Pds3Value& Get(std::string_view path) const;
  const Pds3Block& GetBlock(std::string_view path) const;
  double GetReal(std::string_view path) const;        // an integer or a real
  int64_t GetInt(std::string_view path) const;        // an integer (any base)
  std::string GetString(std::string_view path) const;  // string (normalised), symbol or date/time
  Eigen::Vector3d GetVector3(std::string_view path) const;  // a sequence of 3 numbers
  std::vector<double> GetReals(std::string_view path) const;  // a sequence of numbers
  std::vector<double> GetReals(std::string_view path, size_t count) const;  // ... of exactly `count`
  std::vector<std::string> GetStrings(std::string_view path) const;  // a sequence of texts (normalised)

  // Resolves `^<object>` (e.g. object = "IMAGE") in the label's top level.
  // Accepted forms, with record and byte numbers counted from 1 as PDS3
  // specifies, and records of RECORD_BYTES bytes:
  //   ^IMAGE = 23                        record 23 of this file
  //   ^IMAGE = 12289 <BYTES>             byte 12289 of this file
  //   ^IMAGE = "FILE.IMG"                start of FILE.IMG
  //   ^IMAGE = ("FILE.IMG", 23)          record 23 of FILE.IMG
  //   ^IMAGE = ("FILE.IMG", 12289 <BYTES>)
  // Does not touch the file system.
  Pds3Pointer GetPointer(std::string_view object) const;

 private:
  Pds3Block root_;
  std::filesystem::path path_;
  size_t label_bytes_ = 0;
};

// `file` if it exists; otherwise a file in the same folder whose name equals
// it ignoring ASCII case (archives copied between systems often change
// "FILE.IMG" to "file.img"); otherwise `file` unchanged.
std::filesystem::path FindPds3DataFile(const std::filesystem::path& file);

struct Pds3Image {
  // LINES × LINE_SAMPLES, one channel, host byte order, raw values. The type
  // follows SAMPLE_TYPE and SAMPLE_BITS: unsigned integers → CV_8U / CV_16U;
  // signed integers (PDS3's INTEGER, MSB_INTEGER, LSB_INTEGER, ...) →
  // CV_8S / CV_16S / CV_32S; IEEE_REAL / PC_REAL → CV_32F / CV_64F.
  // MSL EDRs are MSB_INTEGER, i.e. CV_16S, as GDAL reads them (Int16).
  cv::Mat pixels;
  std::string sample_type;  // as in the label, e.g. "MSB_INTEGER"
  int sample_bits = 0;
  // SAMPLE_BIT_MASK when the label has one (0x0FFF for 12-bit data in 16-bit
  // samples). Reported, not applied: the pixels keep their raw values.
  std::optional<uint64_t> sample_bit_mask;
  Pds3Pointer location;  // where the pixels were read from
};

// The largest image a label may ask for, 4 GiB of samples: above any single
// PDS3 product of the cameras we read, and refused before allocating.
inline constexpr uint64_t kMaxPds3ImageBytes = uint64_t{1} << 32;

// Reads the IMAGE object of the product whose label is at `label_path`
// (attached: the .IMG itself; detached: the .LBL). Supports BANDS = 1,
// SAMPLE_BITS 8/16/32/64 and LINE_PREFIX_BYTES / LINE_SUFFIX_BYTES. Checks
// the data file is long enough before reading (Error naming the file and the
// byte count it needs) and never reads past its end; a label asking for more
// than kMaxPds3ImageBytes is refused before anything is allocated.
Pds3Image ReadPds3Image(const std::filesystem::path& label_path);
Pds3Image ReadPds3Image(const Pds3Label& label);

}  // namespace traverse
