// Primitives for line-based text formats, throwing Error with file:line and
// the field name on anything malformed.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace traverse {

// Throws Error(path, field, ...) unless `path` is, after following symbolic
// links, a regular file: a FIFO would block the reader, a device never ends,
// a folder is not a file. "missing" and "not a regular file" read differently.
void RequireRegularFile(const std::filesystem::path& path, const std::string& field = "");

// The largest text file ReadFileBytes reads (1 GiB): every text input of
// ours is far smaller, so a larger one is refused before it is read.
inline constexpr uintmax_t kMaxTextFileBytes = uintmax_t{1} << 30;

// Whole file as bytes. Throws Error(path, "", ...) if missing, not a regular
// file (RequireRegularFile), larger than kMaxTextFileBytes or unreadable.
std::string ReadFileBytes(const std::filesystem::path& path);

std::string_view Trim(std::string_view s);
std::vector<std::string_view> SplitWhitespace(std::string_view line);
// Splits on `sep`, keeping empty fields; each field trimmed.
std::vector<std::string_view> SplitOn(std::string_view line, char sep);

// A finite floating-point number; "nan"/"inf" and trailing junk are rejected.
double ParseDouble(std::string_view token, const std::string& file, int line, const std::string& field);
int64_t ParseInt(std::string_view token, const std::string& file, int line, const std::string& field);

// Iterates over lines (without '\n' / '\r'), counting from 1.
class LineReader {
 public:
  explicit LineReader(std::string_view text) : text_(text) {}
  // Returns false at the end.
  bool Next(std::string_view* line);
  int line_number() const { return line_number_; }

 private:
  std::string_view text_;
  size_t pos_ = 0;
  int line_number_ = 0;
};

}  // namespace traverse
