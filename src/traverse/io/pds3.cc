#include "traverse/io/pds3.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <system_error>
#include <unordered_map>
#include <utility>

#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/text.h"

namespace traverse {
namespace {

// ---------------------------------------------------------------------------
// ASCII helpers. <cctype> is locale-dependent and undefined for negative
// chars, and labels may contain any byte, so these are spelled out.

bool IsAlpha(char c) { return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z'); }
bool IsDigit(char c) { return c >= '0' && c <= '9'; }
bool IsIdentChar(char c) { return IsAlpha(c) || IsDigit(c) || c == '_'; }
bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f'; }
char ToUpper(char c) { return (c >= 'a' && c <= 'z') ? static_cast<char>(c - 'a' + 'A') : c; }

std::string ToUpper(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = ToUpper(c);
  return out;
}

bool EqualsIgnoreCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (ToUpper(a[i]) != ToUpper(b[i])) return false;
  }
  return true;
}

// Text for an error message: non-printable bytes as \xNN, long text cut.
std::string Printable(std::string_view s, size_t max_chars = 40) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (out.size() >= max_chars) {
      out += "...";
      break;
    }
    const auto u = static_cast<unsigned char>(s[i]);
    if (u >= 0x20 && u < 0x7F) {
      out += static_cast<char>(u);
    } else {
      out += "\\x";
      out += kHex[u >> 4];
      out += kHex[u & 0xF];
    }
  }
  return out;
}

int CountNewlines(std::string_view s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

// Splits "A/B/C" into {"A", "B", "C"}; an empty segment makes the path invalid.
bool SplitPath(std::string_view path, std::vector<std::string_view>* segments) {
  segments->clear();
  size_t start = 0;
  for (;;) {
    const size_t slash = path.find('/', start);
    const std::string_view seg = path.substr(start, slash == std::string_view::npos ? std::string_view::npos : slash - start);
    if (seg.empty()) return false;
    segments->push_back(seg);
    if (slash == std::string_view::npos) return true;
    start = slash + 1;
  }
}

// ---------------------------------------------------------------------------
// Scalar token classification (PDS3 Standards Reference ch. 12.3).

bool IsDecimalInteger(std::string_view t) {
  size_t i = (!t.empty() && (t[0] == '+' || t[0] == '-')) ? 1 : 0;
  if (i == t.size()) return false;
  for (; i < t.size(); ++i) {
    if (!IsDigit(t[i])) return false;
  }
  return true;
}

// [sign] (digits [. [digits]] | . digits) [(e|E) [sign] digits]
bool IsReal(std::string_view t) {
  size_t i = 0;
  if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
  size_t mantissa_digits = 0;
  while (i < t.size() && IsDigit(t[i])) ++i, ++mantissa_digits;
  if (i < t.size() && t[i] == '.') {
    ++i;
    while (i < t.size() && IsDigit(t[i])) ++i, ++mantissa_digits;
  }
  if (mantissa_digits == 0) return false;
  if (i < t.size() && (t[i] == 'e' || t[i] == 'E')) {
    ++i;
    if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
    size_t exponent_digits = 0;
    while (i < t.size() && IsDigit(t[i])) ++i, ++exponent_digits;
    if (exponent_digits == 0) return false;
  }
  return i == t.size();
}

// Reads exactly `n` digits at t[*i] as a number in [lo, hi].
bool Digits(std::string_view t, size_t* i, size_t n, int lo, int hi) {
  if (*i + n > t.size()) return false;
  int value = 0;
  for (size_t k = 0; k < n; ++k) {
    const char c = t[*i + k];
    if (!IsDigit(c)) return false;
    value = value * 10 + (c - '0');
  }
  *i += n;
  return value >= lo && value <= hi;
}

// YYYY-MM-DD or YYYY-DDD (day of year).
bool IsDate(std::string_view t) {
  size_t i = 0;
  if (!Digits(t, &i, 4, 0, 9999) || i >= t.size() || t[i] != '-') return false;
  ++i;
  if (t.size() - i == 3) return Digits(t, &i, 3, 1, 366) && i == t.size();
  return Digits(t, &i, 2, 1, 12) && i < t.size() && t[i++] == '-' && Digits(t, &i, 2, 1, 31) && i == t.size();
}

// hh:mm[:ss[.fff]] then optionally Z or a zone offset (+|-)hh[:mm].
bool IsTime(std::string_view t) {
  size_t i = 0;
  if (!Digits(t, &i, 2, 0, 23) || i >= t.size() || t[i++] != ':' || !Digits(t, &i, 2, 0, 59)) return false;
  if (i < t.size() && t[i] == ':') {
    ++i;
    if (!Digits(t, &i, 2, 0, 60)) return false;  // 60: leap second
    if (i < t.size() && t[i] == '.') {
      ++i;
      const size_t first = i;
      while (i < t.size() && IsDigit(t[i])) ++i;
      if (i == first) return false;
    }
  }
  if (i == t.size()) return true;
  if ((t[i] == 'Z' || t[i] == 'z') && i + 1 == t.size()) return true;
  if (t[i] != '+' && t[i] != '-') return false;
  ++i;
  if (!Digits(t, &i, 2, 0, 23)) return false;
  if (i < t.size() && t[i] == ':') {
    ++i;
    if (!Digits(t, &i, 2, 0, 59)) return false;
  }
  return i == t.size();
}

bool IsDateTime(std::string_view t) {
  const size_t tpos = t.find_first_of("Tt");
  if (tpos == std::string_view::npos) return IsDate(t) || IsTime(t);
  return IsDate(t.substr(0, tpos)) && IsTime(t.substr(tpos + 1));
}

int DigitValue(char c) {
  if (IsDigit(c)) return c - '0';
  c = ToUpper(c);
  if (c >= 'A' && c <= 'Z') return c - 'A' + 10;
  return 99;
}

// ---------------------------------------------------------------------------
// Lexer + recursive-descent parser.

enum class TokenKind {
  kEndOfInput,
  kName,  // LINES, MSL:LOCAL_MEAN_SOLAR_TIME, ^IMAGE; also bare symbol values
  kEquals,
  kOpenParen,
  kCloseParen,
  kOpenBrace,
  kCloseBrace,
  kComma,
  kString,  // text between "..."
  kSymbol,  // text between '...'
  kBare,    // a number or date/time token: starts with a digit, sign or '.'
  kUnit,    // text between <...>
};

struct Token {
  TokenKind kind = TokenKind::kEndOfInput;
  std::string_view text;
  int line = 0;
  size_t end = 0;  // offset just past the token
};

std::string DescribeToken(const Token& t) {
  switch (t.kind) {
    case TokenKind::kEndOfInput: return "the end of the label text";
    case TokenKind::kName: return "'" + Printable(t.text) + "'";
    case TokenKind::kEquals: return "'='";
    case TokenKind::kOpenParen: return "'('";
    case TokenKind::kCloseParen: return "')'";
    case TokenKind::kOpenBrace: return "'{'";
    case TokenKind::kCloseBrace: return "'}'";
    case TokenKind::kComma: return "','";
    case TokenKind::kString: return "the string \"" + Printable(t.text) + "\"";
    case TokenKind::kSymbol: return "the symbol '" + Printable(t.text) + "'";
    case TokenKind::kBare: return "'" + Printable(t.text) + "'";
    case TokenKind::kUnit: return "the unit <" + Printable(t.text) + ">";
  }
  return "?";
}

// ODL's reserved words cannot be bare values; seeing one where a value
// should be means the value is missing.
bool IsReservedWord(std::string_view name) {
  for (const char* word : {"END", "END_GROUP", "END_OBJECT", "GROUP", "OBJECT", "BEGIN_GROUP", "BEGIN_OBJECT"}) {
    if (EqualsIgnoreCase(name, word)) return true;
  }
  return false;
}

const char* BlockKeyword(Pds3Block::Kind kind) { return kind == Pds3Block::Kind::kObject ? "OBJECT" : "GROUP"; }

class Parser {
 public:
  // `text_is_prefix`: the text is the first bytes of a longer file, so a
  // missing END means "not within the size limit".
  Parser(std::string_view text, std::string file, bool text_is_prefix)
      : text_(text), file_(std::move(file)), text_is_prefix_(text_is_prefix) {
    if (text_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;  // UTF-8 byte-order mark
  }

  Pds3Block ParseLabel(size_t* label_bytes) {
    Pds3Block root;
    root.kind = Pds3Block::Kind::kLabel;
    root.line = 1;
    ParseBlockBody(&root, 0);
    // The label ends with the line that holds END.
    const size_t newline = text_.find('\n', end_offset_);
    *label_bytes = newline == std::string_view::npos ? text_.size() : newline + 1;
    return root;
  }

 private:
  [[noreturn]] void Fail(int line, const std::string& expectation) const {
    throw Error(file_, line, field_, expectation);
  }

  // Running out of text that is only the first part of a longer file means
  // the label (if it is one) is longer than the limit.
  [[noreturn]] void FailAtSizeLimit() const {
    throw Error(file_, line_, "",
                "an END statement within the first " + std::to_string(text_.size()) +
                    " bytes (the label size limit; is this a PDS3 label?)");
  }

  // ---- lexer ----

  void SkipSpaceAndComments() {
    while (pos_ < text_.size()) {
      const char c = text_[pos_];
      if (IsSpace(c)) {
        if (c == '\n') ++line_;
        ++pos_;
      } else if (c == '/' && pos_ + 1 < text_.size() && text_[pos_ + 1] == '*') {
        const size_t close = text_.find("*/", pos_ + 2);
        if (close == std::string_view::npos) {
          if (text_is_prefix_) FailAtSizeLimit();
          Fail(line_, "'*/' to close the comment that starts here");
        }
        line_ += CountNewlines(text_.substr(pos_, close - pos_));
        pos_ = close + 2;
      } else {
        return;
      }
    }
  }

  // Scans [A-Za-z][A-Za-z0-9_]* with one optional namespace part (MSL:NAME).
  void ScanIdentifier() {
    while (pos_ < text_.size() && IsIdentChar(text_[pos_])) ++pos_;
    if (pos_ + 1 < text_.size() && text_[pos_] == ':' && IsAlpha(text_[pos_ + 1])) {
      ++pos_;
      while (pos_ < text_.size() && IsIdentChar(text_[pos_])) ++pos_;
    }
  }

  // The text between the opening delimiter at pos_ and the next `close`;
  // units and symbols must close on the line they open.
  std::string_view ScanDelimited(char close, bool may_span_lines, const char* what) {
    const size_t start = pos_ + 1;
    const size_t end = text_.find(close, start);
    const std::string_view body =
        text_.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start);
    if (end == std::string_view::npos && text_is_prefix_) FailAtSizeLimit();
    if (end == std::string_view::npos || (!may_span_lines && body.find('\n') != std::string_view::npos)) {
      Fail(line_, std::string("a closing '") + close + "' for the " + what + " that starts here" +
                      (may_span_lines ? "" : " (on the same line)"));
    }
    line_ += CountNewlines(body);
    pos_ = end + 1;
    return body;
  }

  Token Lex() {
    SkipSpaceAndComments();
    Token t;
    t.line = line_;
    if (pos_ >= text_.size()) {
      if (text_is_prefix_) FailAtSizeLimit();
      t.kind = TokenKind::kEndOfInput;
      t.end = pos_;
      return t;
    }
    const size_t start = pos_;
    const char c = text_[pos_];
    switch (c) {
      case '=': t.kind = TokenKind::kEquals; ++pos_; break;
      case '(': t.kind = TokenKind::kOpenParen; ++pos_; break;
      case ')': t.kind = TokenKind::kCloseParen; ++pos_; break;
      case '{': t.kind = TokenKind::kOpenBrace; ++pos_; break;
      case '}': t.kind = TokenKind::kCloseBrace; ++pos_; break;
      case ',': t.kind = TokenKind::kComma; ++pos_; break;
      case '"':
        t.kind = TokenKind::kString;
        t.text = ScanDelimited('"', /*may_span_lines=*/true, "string");
        break;
      case '\'':
        t.kind = TokenKind::kSymbol;
        t.text = ScanDelimited('\'', /*may_span_lines=*/false, "symbol");
        if (t.text.empty()) Fail(t.line, "a symbol between the apostrophes");
        break;
      case '<':
        t.kind = TokenKind::kUnit;
        t.text = ScanDelimited('>', /*may_span_lines=*/false, "unit");
        break;
      case '^':
        if (pos_ + 1 >= text_.size() || !IsAlpha(text_[pos_ + 1])) Fail(line_, "an object name after '^'");
        ++pos_;
        ScanIdentifier();
        t.kind = TokenKind::kName;
        t.text = text_.substr(start, pos_ - start);
        break;
      default:
        if (IsAlpha(c)) {
          ScanIdentifier();
          t.kind = TokenKind::kName;
        } else if (IsDigit(c) || c == '+' || c == '-' || c == '.') {
          // Numbers, based integers and dates/times; classified by the parser.
          while (pos_ < text_.size() &&
                 (IsIdentChar(text_[pos_]) || text_[pos_] == '.' || text_[pos_] == '+' || text_[pos_] == '-' ||
                  text_[pos_] == ':' || text_[pos_] == '#')) {
            ++pos_;
          }
          t.kind = TokenKind::kBare;
        } else {
          Fail(line_, "a statement (NAME = value) or a value, got the character '" + Printable(text_.substr(pos_, 1)) +
                          "'");
        }
        t.text = text_.substr(start, pos_ - start);
        break;
    }
    t.end = pos_;
    return t;
  }

  const Token& Peek() {
    if (!has_peeked_) {
      peeked_ = Lex();
      has_peeked_ = true;
    }
    return peeked_;
  }

  Token Next() {
    if (has_peeked_) {
      has_peeked_ = false;
      return peeked_;
    }
    return Lex();
  }

  // True if the next non-blank character opens a unit. Looks at characters
  // rather than the next token, so a bad token in the next statement is
  // reported as that statement's error.
  bool UnitFollows() {
    TRV_CHECK(!has_peeked_);
    std::string field = std::move(field_);
    field_.clear();  // a bad comment here is not the value's fault
    SkipSpaceAndComments();
    field_ = std::move(field);
    return pos_ < text_.size() && text_[pos_] == '<';
  }

  // ---- parser ----

  void ExpectEquals(const Token& name) {
    const Token t = Next();
    if (t.kind != TokenKind::kEquals) {
      Fail(t.line, "'=' after " + Printable(name.text) + ", got " + DescribeToken(t));
    }
  }

  // Statements of `block` up to its END_GROUP / END_OBJECT (or, for the
  // label, up to END).
  void ParseBlockBody(Pds3Block* block, int depth) {
    const bool is_label = block->kind == Pds3Block::Kind::kLabel;
    const std::string title =
        is_label ? std::string() : std::string(BlockKeyword(block->kind)) + " = " + block->name;
    std::unordered_map<std::string, int> first_line_of;  // upper-case name → line
    for (;;) {
      field_ = title;
      const Token t = Next();
      if (t.kind == TokenKind::kEndOfInput) {
        if (!is_label) {
          Fail(t.line, std::string("END_") + BlockKeyword(block->kind) + " to close " + title + " (line " +
                           std::to_string(block->line) + ") before the end of the label text");
        }
        Fail(t.line, "an END statement to close the label");
      }
      if (t.kind == TokenKind::kUnit && !block->statements.empty()) {
        field_ = block->statements.back().name;
        Fail(t.line, "a unit only after a number, got " + DescribeToken(t));
      }
      if (t.kind != TokenKind::kName) Fail(t.line, "a statement (NAME = value), got " + DescribeToken(t));
      const std::string keyword = ToUpper(t.text);

      if (keyword == "END") {
        if (!is_label) {
          Fail(t.line, std::string("END_") + BlockKeyword(block->kind) + " to close " + title + " (line " +
                           std::to_string(block->line) + ") before END");
        }
        end_offset_ = t.end;
        return;
      }

      if (keyword == "GROUP" || keyword == "BEGIN_GROUP" || keyword == "OBJECT" || keyword == "BEGIN_OBJECT") {
        const bool is_object = keyword.find("OBJECT") != std::string::npos;
        field_ = keyword;
        ExpectEquals(t);
        const Token name = Next();
        if (name.kind != TokenKind::kName || name.text[0] == '^') {
          Fail(name.line, std::string("a name for the ") + (is_object ? "OBJECT" : "GROUP") + ", got " +
                              DescribeToken(name));
        }
        if (depth + 1 > kPds3MaxNestingDepth) {
          Fail(t.line, "GROUP/OBJECT blocks and sequences nested at most " + std::to_string(kPds3MaxNestingDepth) +
                           " deep");
        }
        Pds3Block child;
        child.kind = is_object ? Pds3Block::Kind::kObject : Pds3Block::Kind::kGroup;
        child.name = std::string(name.text);
        child.line = t.line;
        ParseBlockBody(&child, depth + 1);
        block->blocks.push_back(std::move(child));
        continue;
      }

      if (keyword == "END_GROUP" || keyword == "END_OBJECT") {
        field_ = keyword;
        if (is_label) Fail(t.line, "a matching " + keyword.substr(4) + " = NAME statement before " + keyword);
        const std::string expected_end = std::string("END_") + BlockKeyword(block->kind);
        if (keyword != expected_end) {
          Fail(t.line, expected_end + " to close " + title + " (line " + std::to_string(block->line) + "), got " +
                           keyword);
        }
        if (Peek().kind == TokenKind::kEquals) {
          Next();
          const Token name = Next();
          if (name.kind != TokenKind::kName) Fail(name.line, "a name after " + keyword + " =, got " + DescribeToken(name));
          if (!EqualsIgnoreCase(name.text, block->name)) {
            Fail(name.line, keyword + " = " + block->name + " to close " + title + " (line " +
                                std::to_string(block->line) + "), got " + keyword + " = " + Printable(name.text));
          }
        }
        return;
      }

      // NAME = value, or ^NAME = pointer.
      field_ = std::string(t.text);
      ExpectEquals(t);
      Pds3Value value = ParseValue(depth);
      const auto [it, inserted] = first_line_of.emplace(keyword, t.line);
      if (!inserted) {
        Fail(t.line, "each name at most once per " + (is_label ? std::string("label level") : title) +
                         " (first given at line " + std::to_string(it->second) + ")");
      }
      block->statements.push_back(Pds3Statement{std::string(t.text), std::move(value), t.line});
    }
  }

  Pds3Value ParseValue(int depth) {
    const Token t = Next();
    switch (t.kind) {
      case TokenKind::kOpenParen:
      case TokenKind::kOpenBrace:
        return ParseCollection(t, depth + 1);
      case TokenKind::kString: {
        Pds3Value v;
        v.kind = Pds3ValueKind::kString;
        v.text = std::string(t.text);
        v.line = t.line;
        return v;
      }
      case TokenKind::kSymbol:
      case TokenKind::kName: {
        if (t.kind == TokenKind::kName && t.text[0] == '^') {
          Fail(t.line, "a value, got the pointer name " + DescribeToken(t));
        }
        if (t.kind == TokenKind::kName && IsReservedWord(t.text)) {
          Fail(t.line, "a value, got " + DescribeToken(t) + " (a value is missing?)");
        }
        Pds3Value v;
        v.kind = Pds3ValueKind::kSymbol;
        v.text = std::string(t.text);
        v.line = t.line;
        return v;
      }
      case TokenKind::kBare: {
        Pds3Value v = ParseBare(t);
        if (UnitFollows()) {
          const Token unit = Next();
          if (!v.IsNumber()) Fail(unit.line, "a unit only after a number, got " + DescribeToken(unit));
          const size_t b = unit.text.find_first_not_of(" \t");
          const size_t e = unit.text.find_last_not_of(" \t");
          if (b == std::string_view::npos) Fail(unit.line, "a unit name between '<' and '>'");
          v.unit = std::string(unit.text.substr(b, e - b + 1));
        }
        return v;
      }
      default:
        Fail(t.line, "a value, got " + DescribeToken(t));
    }
  }

  // ( value, ... ) or { value, ... }; `open` is the consumed bracket.
  Pds3Value ParseCollection(const Token& open, int depth) {
    const bool is_set = open.kind == TokenKind::kOpenBrace;
    const char* what = is_set ? "set" : "sequence";
    const TokenKind close = is_set ? TokenKind::kCloseBrace : TokenKind::kCloseParen;
    const char close_char = is_set ? '}' : ')';
    if (depth > kPds3MaxNestingDepth) {
      Fail(open.line, "GROUP/OBJECT blocks and sequences nested at most " + std::to_string(kPds3MaxNestingDepth) +
                          " deep");
    }
    Pds3Value v;
    v.kind = is_set ? Pds3ValueKind::kSet : Pds3ValueKind::kSequence;
    v.text = is_set ? "{...}" : "(...)";
    v.line = open.line;
    if (Peek().kind == close) {
      Next();
      return v;
    }
    for (;;) {
      Pds3Value item = ParseValue(depth);
      if (is_set && (item.kind == Pds3ValueKind::kSequence || item.kind == Pds3ValueKind::kSet)) {
        Fail(item.line, "only scalar values in a set");
      }
      v.items.push_back(std::move(item));
      const Token t = Next();
      if (t.kind == TokenKind::kComma) continue;
      if (t.kind == close) return v;
      Fail(t.line, std::string("',' or '") + close_char + "' to close the " + what + " opened at line " +
                       std::to_string(open.line) + ", got " + DescribeToken(t));
    }
  }

  // Integer, based integer, real or date/time.
  Pds3Value ParseBare(const Token& t) {
    Pds3Value v;
    v.text = std::string(t.text);
    v.line = t.line;
    std::string_view s = t.text;
    if (s.find('#') != std::string_view::npos) {
      v.kind = Pds3ValueKind::kInteger;
      v.integer = ParseBasedInteger(t);
      v.real = static_cast<double>(v.integer);
      return v;
    }
    if (IsDecimalInteger(s)) {
      if (s[0] == '+') s.remove_prefix(1);
      int64_t value = 0;
      const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
      if (ec != std::errc() || ptr != s.data() + s.size()) {
        Fail(t.line, "an integer within the 64-bit range, got " + Printable(t.text));
      }
      v.kind = Pds3ValueKind::kInteger;
      v.integer = value;
      v.real = static_cast<double>(value);
      return v;
    }
    if (IsReal(s)) {
      if (s[0] == '+') s.remove_prefix(1);
      double value = 0.0;
      const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
      if (ec != std::errc() || ptr != s.data() + s.size() || !std::isfinite(value)) {
        Fail(t.line, "a real number within the double range, got " + Printable(t.text));
      }
      v.kind = Pds3ValueKind::kReal;
      v.real = value;
      return v;
    }
    if (IsDateTime(s)) {
      v.kind = Pds3ValueKind::kDateTime;
      return v;
    }
    Fail(t.line, "a number, a based integer (16#FF#) or a date/time (2016-05-17T02:09:14.164), got " +
                     Printable(t.text));
  }

  // [sign] radix # digits #, radix 2..16 (e.g. 2#0000111111111111#, 16#FF#).
  int64_t ParseBasedInteger(const Token& t) {
    const std::string expectation = "a based integer such as 16#FF# or 2#0101#, got " + Printable(t.text);
    std::string_view s = t.text;
    bool negative = false;
    if (!s.empty() && (s[0] == '+' || s[0] == '-')) {
      negative = s[0] == '-';
      s.remove_prefix(1);
    }
    const size_t hash1 = s.find('#');
    const size_t hash2 = s.find('#', hash1 + 1);
    if (hash1 == 0 || hash1 > 2 || hash2 == std::string_view::npos || hash2 + 1 != s.size() || hash2 == hash1 + 1) {
      Fail(t.line, expectation);
    }
    int radix = 0;
    for (size_t i = 0; i < hash1; ++i) {
      if (!IsDigit(s[i])) Fail(t.line, expectation);
      radix = radix * 10 + (s[i] - '0');
    }
    if (radix < 2 || radix > 16) Fail(t.line, "a radix from 2 to 16, got " + Printable(t.text));
    uint64_t magnitude = 0;
    for (size_t i = hash1 + 1; i < hash2; ++i) {
      const int d = DigitValue(s[i]);
      if (d >= radix) Fail(t.line, expectation);
      if (magnitude > (std::numeric_limits<uint64_t>::max() - static_cast<uint64_t>(d)) / static_cast<uint64_t>(radix)) {
        Fail(t.line, "an integer within the 64-bit range, got " + Printable(t.text));
      }
      magnitude = magnitude * static_cast<uint64_t>(radix) + static_cast<uint64_t>(d);
    }
    constexpr uint64_t kMaxPositive = static_cast<uint64_t>(std::numeric_limits<int64_t>::max());
    if (magnitude > kMaxPositive + (negative ? 1 : 0)) {
      Fail(t.line, "an integer within the 64-bit range, got " + Printable(t.text));
    }
    if (!negative) return static_cast<int64_t>(magnitude);
    return magnitude == kMaxPositive + 1 ? std::numeric_limits<int64_t>::min() : -static_cast<int64_t>(magnitude);
  }

  std::string_view text_;
  std::string file_;
  bool text_is_prefix_ = false;
  size_t pos_ = 0;
  int line_ = 1;
  bool has_peeked_ = false;
  Token peeked_;
  size_t end_offset_ = 0;
  std::string field_;  // the statement or block being parsed, for errors
};

// ---------------------------------------------------------------------------
// Typed getters.

[[noreturn]] void ThrowMissing(const Pds3Label& label, std::string_view path, const std::string& expectation) {
  throw Error(label.path().string(), std::string(path), expectation + " (no such keyword in the label)");
}

[[noreturn]] void ThrowWrongValue(const Pds3Label& label, std::string_view path, const Pds3Value& value,
                                  const std::string& expectation) {
  throw Error(label.path().string(), value.line, std::string(path), expectation + ", got " + value.Describe());
}

const Pds3Value& GetOrThrow(const Pds3Label& label, std::string_view path, const std::string& expectation) {
  const Pds3Value* v = label.Find(path);
  if (v == nullptr) ThrowMissing(label, path, expectation);
  return *v;
}

bool AllNumbers(const Pds3Value& v) {
  return std::all_of(v.items.begin(), v.items.end(), [](const Pds3Value& item) { return item.IsNumber(); });
}

// ---------------------------------------------------------------------------
// Image reading.

std::optional<uint64_t> CheckedMul(uint64_t a, uint64_t b) {
  if (a != 0 && b > std::numeric_limits<uint64_t>::max() / a) return std::nullopt;
  return a * b;
}

std::optional<uint64_t> CheckedAdd(uint64_t a, uint64_t b) {
  if (b > std::numeric_limits<uint64_t>::max() - a) return std::nullopt;
  return a + b;
}

struct SampleFormat {
  enum class Kind { kUnsigned, kSigned, kFloat };
  Kind kind = Kind::kUnsigned;
  bool big_endian = true;
};

std::optional<SampleFormat> ParseSampleType(const std::string& type) {
  using K = SampleFormat::Kind;
  static const std::pair<const char*, SampleFormat> kTypes[] = {
      // PDS3 Standards Reference, Appendix C: the unprefixed names are MSB.
      {"UNSIGNED_INTEGER", {K::kUnsigned, true}},     {"MSB_UNSIGNED_INTEGER", {K::kUnsigned, true}},
      {"SUN_UNSIGNED_INTEGER", {K::kUnsigned, true}}, {"MAC_UNSIGNED_INTEGER", {K::kUnsigned, true}},
      {"LSB_UNSIGNED_INTEGER", {K::kUnsigned, false}}, {"PC_UNSIGNED_INTEGER", {K::kUnsigned, false}},
      {"VAX_UNSIGNED_INTEGER", {K::kUnsigned, false}}, {"INTEGER", {K::kSigned, true}},
      {"MSB_INTEGER", {K::kSigned, true}},            {"SUN_INTEGER", {K::kSigned, true}},
      {"MAC_INTEGER", {K::kSigned, true}},            {"LSB_INTEGER", {K::kSigned, false}},
      {"PC_INTEGER", {K::kSigned, false}},            {"VAX_INTEGER", {K::kSigned, false}},
      {"IEEE_REAL", {K::kFloat, true}},               {"REAL", {K::kFloat, true}},
      {"FLOAT", {K::kFloat, true}},                   {"SUN_REAL", {K::kFloat, true}},
      {"MAC_REAL", {K::kFloat, true}},                {"PC_REAL", {K::kFloat, false}},
  };
  for (const auto& [name, format] : kTypes) {
    if (EqualsIgnoreCase(type, name)) return format;
  }
  return std::nullopt;
}

std::optional<int> CvDepth(const SampleFormat& f, int64_t bits) {
  using K = SampleFormat::Kind;
  if (f.kind == K::kUnsigned && bits == 8) return CV_8U;
  if (f.kind == K::kUnsigned && bits == 16) return CV_16U;
  if (f.kind == K::kSigned && bits == 8) return CV_8S;
  if (f.kind == K::kSigned && bits == 16) return CV_16S;
  if (f.kind == K::kSigned && bits == 32) return CV_32S;
  if (f.kind == K::kFloat && bits == 32) return CV_32F;
  if (f.kind == K::kFloat && bits == 64) return CV_64F;
  return std::nullopt;  // e.g. 32-bit unsigned: OpenCV has no such type
}

}  // namespace

// ---------------------------------------------------------------------------

std::string_view Pds3ValueKindName(Pds3ValueKind kind) {
  switch (kind) {
    case Pds3ValueKind::kInteger: return "integer";
    case Pds3ValueKind::kReal: return "real";
    case Pds3ValueKind::kString: return "string";
    case Pds3ValueKind::kSymbol: return "symbol";
    case Pds3ValueKind::kDateTime: return "date/time";
    case Pds3ValueKind::kSequence: return "sequence";
    case Pds3ValueKind::kSet: return "set";
  }
  return "?";
}

std::string Pds3Value::NormalizedText() const {
  if (kind != Pds3ValueKind::kString) return text;
  std::string out;
  out.reserve(text.size());
  bool pending_space = false;
  for (const char c : text) {
    if (IsSpace(c)) {
      pending_space = !out.empty();
    } else {
      if (pending_space) out += ' ';
      pending_space = false;
      out += c;
    }
  }
  return out;
}

std::string Pds3Value::Describe() const {
  std::string out;
  switch (kind) {
    case Pds3ValueKind::kInteger: out = "the integer " + Printable(text); break;
    case Pds3ValueKind::kReal: out = "the real number " + Printable(text); break;
    case Pds3ValueKind::kString: out = "the string \"" + Printable(NormalizedText()) + "\""; break;
    case Pds3ValueKind::kSymbol: out = "the symbol " + Printable(text); break;
    case Pds3ValueKind::kDateTime: out = "the date/time " + Printable(text); break;
    case Pds3ValueKind::kSequence:
    case Pds3ValueKind::kSet:
      out = std::string(kind == Pds3ValueKind::kSet ? "a set of " : "a sequence of ") + std::to_string(items.size()) +
            (items.size() == 1 ? " value" : " values");
      break;
  }
  if (!unit.empty()) out += " <" + Printable(unit) + ">";
  return out;
}

const Pds3Block* Pds3Block::FindBlock(std::string_view path) const {
  std::vector<std::string_view> segments;
  if (!SplitPath(path, &segments)) return nullptr;
  const Pds3Block* block = this;
  for (const std::string_view seg : segments) {
    const auto it = std::find_if(block->blocks.begin(), block->blocks.end(),
                                 [&](const Pds3Block& b) { return EqualsIgnoreCase(b.name, seg); });
    if (it == block->blocks.end()) return nullptr;
    block = &*it;
  }
  return block;
}

const Pds3Statement* Pds3Block::FindStatement(std::string_view path) const {
  const size_t slash = path.rfind('/');
  const Pds3Block* block = this;
  if (slash != std::string_view::npos) {
    block = FindBlock(path.substr(0, slash));
    if (block == nullptr) return nullptr;
  }
  const std::string_view name = slash == std::string_view::npos ? path : path.substr(slash + 1);
  if (name.empty()) return nullptr;
  for (const Pds3Statement& s : block->statements) {
    if (EqualsIgnoreCase(s.name, name)) return &s;
  }
  return nullptr;
}

const Pds3Value* Pds3Block::Find(std::string_view path) const {
  const Pds3Statement* s = FindStatement(path);
  return s == nullptr ? nullptr : &s->value;
}

Pds3Label Pds3Label::Parse(std::string_view text, const std::filesystem::path& label_path) {
  Pds3Label label;
  label.path_ = label_path;
  Parser parser(text, label_path.string(), /*text_is_prefix=*/false);
  label.root_ = parser.ParseLabel(&label.label_bytes_);
  return label;
}

Pds3Label Pds3Label::Read(const std::filesystem::path& path, size_t max_label_bytes) {
  RequireRegularFile(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path.string(), "", "a readable file");
  std::string buffer(max_label_bytes, '\0');
  in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
  buffer.resize(static_cast<size_t>(in.gcount()));
  // Whether the file goes on past what was read.
  const bool is_prefix = buffer.size() == max_label_bytes && in.peek() != std::char_traits<char>::eof();
  Pds3Label label;
  label.path_ = path;
  Parser parser(buffer, path.string(), is_prefix);
  label.root_ = parser.ParseLabel(&label.label_bytes_);
  return label;
}

const Pds3Value& Pds3Label::Get(std::string_view path) const { return GetOrThrow(*this, path, "a value"); }

const Pds3Block& Pds3Label::GetBlock(std::string_view path) const {
  const Pds3Block* b = FindBlock(path);
  if (b == nullptr) throw Error(path_.string(), std::string(path), "a GROUP or OBJECT of that name (not in the label)");
  return *b;
}

double Pds3Label::GetReal(std::string_view path) const {
  const char* expectation = "a number";
  const Pds3Value& v = GetOrThrow(*this, path, expectation);
  if (!v.IsNumber()) ThrowWrongValue(*this, path, v, expectation);
  return v.real;
}

int64_t Pds3Label::GetInt(std::string_view path) const {
  const char* expectation = "an integer";
  const Pds3Value& v = GetOrThrow(*this, path, expectation);
  if (v.kind != Pds3ValueKind::kInteger) ThrowWrongValue(*this, path, v, expectation);
  return v.integer;
}

std::string Pds3Label::GetString(std::string_view path) const {
  const char* expectation = "a string or symbol";
  const Pds3Value& v = GetOrThrow(*this, path, expectation);
  if (!v.IsText()) ThrowWrongValue(*this, path, v, expectation);
  return v.NormalizedText();
}

Eigen::Vector3d Pds3Label::GetVector3(std::string_view path) const {
  const std::vector<double> r = GetReals(path, 3);
  return Eigen::Vector3d(r[0], r[1], r[2]);
}

std::vector<double> Pds3Label::GetReals(std::string_view path) const {
  const char* expectation = "a sequence of numbers";
  const Pds3Value& v = GetOrThrow(*this, path, expectation);
  if (v.kind != Pds3ValueKind::kSequence || !AllNumbers(v)) ThrowWrongValue(*this, path, v, expectation);
  std::vector<double> out;
  out.reserve(v.items.size());
  for (const Pds3Value& item : v.items) out.push_back(item.real);
  return out;
}

std::vector<double> Pds3Label::GetReals(std::string_view path, size_t count) const {
  const std::string expectation = "a sequence of " + std::to_string(count) + (count == 1 ? " number" : " numbers");
  const Pds3Value& v = GetOrThrow(*this, path, expectation);
  if (v.kind != Pds3ValueKind::kSequence || v.items.size() != count || !AllNumbers(v)) {
    ThrowWrongValue(*this, path, v, expectation);
  }
  std::vector<double> out;
  out.reserve(count);
  for (const Pds3Value& item : v.items) out.push_back(item.real);
  return out;
}

std::vector<std::string> Pds3Label::GetStrings(std::string_view path) const {
  const char* expectation = "a sequence of strings";
  const Pds3Value& v = GetOrThrow(*this, path, expectation);
  const bool all_text =
      std::all_of(v.items.begin(), v.items.end(), [](const Pds3Value& item) { return item.IsText(); });
  if (v.kind != Pds3ValueKind::kSequence || !all_text) ThrowWrongValue(*this, path, v, expectation);
  std::vector<std::string> out;
  out.reserve(v.items.size());
  for (const Pds3Value& item : v.items) out.push_back(item.NormalizedText());
  return out;
}

Pds3Pointer Pds3Label::GetPointer(std::string_view object) const {
  const std::string key = "^" + std::string(object);
  const std::string expectation =
      "a record number, N <BYTES>, \"FILE\", (\"FILE\", record) or (\"FILE\", N <BYTES>)";
  const Pds3Value& v = GetOrThrow(*this, key, expectation);

  const Pds3Value* location = nullptr;  // record or byte number, if any
  const Pds3Value* file_name = nullptr;
  if (v.kind == Pds3ValueKind::kInteger) {
    location = &v;
  } else if (v.kind == Pds3ValueKind::kString) {
    file_name = &v;
  } else if (v.kind == Pds3ValueKind::kSequence && (v.items.size() == 1 || v.items.size() == 2) &&
             v.items[0].kind == Pds3ValueKind::kString &&
             (v.items.size() == 1 || v.items[1].kind == Pds3ValueKind::kInteger)) {
    file_name = &v.items[0];
    if (v.items.size() == 2) location = &v.items[1];
  } else {
    ThrowWrongValue(*this, key, v, expectation);
  }

  Pds3Pointer pointer;
  if (file_name != nullptr) {
    const std::string name = file_name->NormalizedText();
    const std::filesystem::path relative(name);
    if (name.empty() || relative.has_root_path()) {
      throw Error(path_.string(), file_name->line, key, "a data file name relative to the label's folder, got \"" +
                                                            Printable(name) + "\"");
    }
    pointer.file = path_.parent_path() / relative;
    pointer.attached = false;
  } else {
    pointer.file = path_;
    pointer.attached = true;
  }
  if (location == nullptr) return pointer;  // the object starts the file

  if (location->integer < 1) {
    throw Error(path_.string(), location->line, key, "a record or byte number >= 1 (PDS3 counts from 1), got " +
                                                         location->text);
  }
  const auto number = static_cast<uint64_t>(location->integer);
  if (location->unit.empty()) {
    const int64_t record_bytes = GetInt("RECORD_BYTES");
    if (record_bytes < 1) {
      throw Error(path_.string(), Find("RECORD_BYTES")->line, "RECORD_BYTES", "a positive integer, got " +
                                                                                  std::to_string(record_bytes));
    }
    const std::optional<uint64_t> offset = CheckedMul(number - 1, static_cast<uint64_t>(record_bytes));
    if (!offset) throw Error(path_.string(), location->line, key, "a record number whose byte offset fits 64 bits");
    pointer.offset = *offset;
  } else if (EqualsIgnoreCase(location->unit, "BYTES")) {
    pointer.offset = number - 1;
  } else {
    throw Error(path_.string(), location->line, key, "a location in records or <BYTES>, got the unit <" +
                                                         Printable(location->unit) + ">");
  }
  return pointer;
}

std::filesystem::path FindPds3DataFile(const std::filesystem::path& file) {
  std::error_code ec;
  if (std::filesystem::exists(file, ec)) return file;
  const std::filesystem::path folder = file.has_parent_path() ? file.parent_path() : std::filesystem::path(".");
  const std::string wanted = file.filename().string();
  for (std::filesystem::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string candidate = it->path().filename().string();
    if (EqualsIgnoreCase(candidate, wanted)) return file.has_parent_path() ? folder / candidate : std::filesystem::path(candidate);
  }
  return file;
}

Pds3Image ReadPds3Image(const std::filesystem::path& label_path) { return ReadPds3Image(Pds3Label::Read(label_path)); }

Pds3Image ReadPds3Image(const Pds3Label& label) {
  const std::string label_file = label.path().string();
  const Pds3Block& object = label.GetBlock("IMAGE");
  if (object.kind != Pds3Block::Kind::kObject) {
    throw Error(label_file, object.line, "IMAGE", "an OBJECT = IMAGE, got a GROUP");
  }
  const auto get_count = [&](std::string_view path, int64_t lo, int64_t hi, std::optional<int64_t> fallback) {
    if (fallback && label.Find(path) == nullptr) return *fallback;
    const int64_t n = label.GetInt(path);
    if (n < lo || n > hi) {
      throw Error(label_file, label.Find(path)->line, std::string(path),
                  "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + std::to_string(n));
    }
    return n;
  };
  constexpr int64_t kMaxSide = std::numeric_limits<int32_t>::max();
  const int64_t lines = get_count("IMAGE/LINES", 1, kMaxSide, std::nullopt);
  const int64_t samples = get_count("IMAGE/LINE_SAMPLES", 1, kMaxSide, std::nullopt);
  const int64_t bands = get_count("IMAGE/BANDS", 1, kMaxSide, 1);
  const int64_t prefix_bytes = get_count("IMAGE/LINE_PREFIX_BYTES", 0, kMaxSide, 0);
  const int64_t suffix_bytes = get_count("IMAGE/LINE_SUFFIX_BYTES", 0, kMaxSide, 0);
  if (bands != 1) {
    throw Error(label_file, label.Find("IMAGE/BANDS")->line, "IMAGE/BANDS",
                "1 (multi-band images are not supported), got " + std::to_string(bands));
  }

  if (label.Find("IMAGE/ENCODING_TYPE") != nullptr) {
    const std::string encoding = ToUpper(label.GetString("IMAGE/ENCODING_TYPE"));
    if (encoding != "N/A" && encoding != "NONE") {
      throw Error(label_file, label.Find("IMAGE/ENCODING_TYPE")->line, "IMAGE/ENCODING_TYPE",
                  "uncompressed samples (N/A or NONE), got " + Printable(encoding));
    }
  }

  Pds3Image image;
  image.sample_type = label.GetString("IMAGE/SAMPLE_TYPE");
  image.sample_bits = static_cast<int>(get_count("IMAGE/SAMPLE_BITS", 1, 64, std::nullopt));
  const std::optional<SampleFormat> format = ParseSampleType(image.sample_type);
  if (!format) {
    throw Error(label_file, label.Find("IMAGE/SAMPLE_TYPE")->line, "IMAGE/SAMPLE_TYPE",
                "an integer or IEEE/PC real sample type (e.g. MSB_INTEGER, LSB_UNSIGNED_INTEGER, PC_REAL), got " +
                    Printable(image.sample_type));
  }
  const std::optional<int> depth = CvDepth(*format, image.sample_bits);
  if (!depth) {
    throw Error(label_file, label.Find("IMAGE/SAMPLE_BITS")->line, "IMAGE/SAMPLE_BITS",
                "8 or 16 bits for integers (also 32 for signed), 32 or 64 for reals, got " +
                    std::to_string(image.sample_bits) + " for " + Printable(image.sample_type));
  }
  if (const Pds3Value* mask = label.Find("IMAGE/SAMPLE_BIT_MASK");
      mask != nullptr && mask->kind == Pds3ValueKind::kInteger && mask->integer >= 0) {
    image.sample_bit_mask = static_cast<uint64_t>(mask->integer);
  }

  image.location = label.GetPointer("IMAGE");
  image.location.file = FindPds3DataFile(image.location.file);
  const std::string data_file = image.location.file.string();

  const auto sample_bytes = static_cast<uint64_t>(image.sample_bits / 8);
  const uint64_t row_bytes = static_cast<uint64_t>(samples) * sample_bytes;  // < 2^34
  const uint64_t line_bytes = static_cast<uint64_t>(prefix_bytes) + row_bytes + static_cast<uint64_t>(suffix_bytes);
  const std::optional<uint64_t> image_bytes = CheckedMul(static_cast<uint64_t>(lines), line_bytes);
  const std::optional<uint64_t> needed =
      image_bytes ? CheckedAdd(image.location.offset, *image_bytes) : std::optional<uint64_t>();
  if (!needed) throw Error(label_file, object.line, "IMAGE", "an image size that fits 64 bits");
  // Before the data file's size is even looked at: a label may not ask for
  // more memory than any real product needs (a sparse data file of that
  // size would pass the size check below).
  if (const uint64_t pixel_bytes = static_cast<uint64_t>(lines) * row_bytes; pixel_bytes > kMaxPds3ImageBytes) {
    throw Error(label_file, label.Find("IMAGE/LINES")->line, "IMAGE/LINES",
                "an image of at most " + std::to_string(kMaxPds3ImageBytes >> 20) + " MiB (LINES x LINE_SAMPLES x " +
                    "SAMPLE_BITS / 8), got " + std::to_string(pixel_bytes >> 20) + " MiB (" + std::to_string(lines) +
                    " x " + std::to_string(samples) + " x " + std::to_string(sample_bytes) + ")");
  }
  std::error_code exists_ec;
  if (std::filesystem::exists(image.location.file, exists_ec)) RequireRegularFile(image.location.file, "^IMAGE");

  std::error_code ec;
  const uint64_t file_size = std::filesystem::file_size(image.location.file, ec);
  if (ec) throw Error(data_file, "", "a readable data file (named by ^IMAGE in " + label_file + ")");
  if (file_size < *needed) {
    throw Error(data_file, "IMAGE",
                std::to_string(*needed) + " bytes (" + std::to_string(lines) + " lines of " +
                    std::to_string(line_bytes) + " bytes from byte offset " + std::to_string(image.location.offset) +
                    "), got " + std::to_string(file_size));
  }

  std::ifstream in(image.location.file, std::ios::binary);
  if (!in) throw Error(data_file, "", "a readable data file");
  in.seekg(static_cast<std::streamoff>(image.location.offset));
  image.pixels.create(static_cast<int>(lines), static_cast<int>(samples), CV_MAKETYPE(*depth, 1));
  for (int r = 0; r < image.pixels.rows; ++r) {
    if (prefix_bytes > 0) in.seekg(prefix_bytes, std::ios::cur);
    in.read(reinterpret_cast<char*>(image.pixels.ptr(r)), static_cast<std::streamsize>(row_bytes));
    if (suffix_bytes > 0) in.seekg(suffix_bytes, std::ios::cur);
    if (!in) throw Error(data_file, "IMAGE", std::to_string(*needed) + " readable bytes; reading failed at line " +
                                                 std::to_string(r + 1));
  }

  const bool host_big_endian = std::endian::native == std::endian::big;
  if (sample_bytes > 1 && format->big_endian != host_big_endian) {
    for (int r = 0; r < image.pixels.rows; ++r) {
      auto* row = image.pixels.ptr(r);
      for (uint64_t i = 0; i < row_bytes; i += sample_bytes) std::reverse(row + i, row + i + sample_bytes);
    }
  }
  return image;
}

}  // namespace traverse
