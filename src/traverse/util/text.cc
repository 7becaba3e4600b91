#include "traverse/util/text.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "traverse/util/error.h"

namespace traverse {

void RequireRegularFile(const std::filesystem::path& path, const std::string& field) {
  std::error_code ec;
  const std::filesystem::file_status st = std::filesystem::status(path, ec);
  const char* got = nullptr;
  switch (st.type()) {
    case std::filesystem::file_type::regular:
      return;
    case std::filesystem::file_type::not_found:
      throw Error(path.string(), field, "a readable file");
    case std::filesystem::file_type::directory:
      got = "a folder";
      break;
    case std::filesystem::file_type::fifo:
      got = "a named pipe (FIFO)";
      break;
    case std::filesystem::file_type::character:
    case std::filesystem::file_type::block:
      got = "a device";
      break;
    case std::filesystem::file_type::socket:
      got = "a socket";
      break;
    default:
      throw Error(path.string(), field, "a regular file (" + (ec ? ec.message() : std::string("cannot tell its type")) + ")");
  }
  throw Error(path.string(), field, std::string("a regular file, got ") + got);
}

std::string ReadFileBytes(const std::filesystem::path& path) {
  RequireRegularFile(path);
  std::error_code ec;
  const uintmax_t size = std::filesystem::file_size(path, ec);
  if (!ec && size > kMaxTextFileBytes) {
    throw Error(path.string(), "", "a file of at most " + std::to_string(kMaxTextFileBytes >> 20) + " MiB, got " +
                                       std::to_string(size >> 20) + " MiB");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path.string(), "", "a readable file");
  // One read of the size the file has (it may still grow or shrink while
  // read: whatever follows is appended, a short read is kept short).
  std::string bytes(ec ? 0 : static_cast<size_t>(size), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  bytes.resize(static_cast<size_t>(in.gcount()));
  if (in) {
    std::ostringstream rest;
    rest << in.rdbuf();
    bytes += rest.str();
  }
  return bytes;
}

std::string_view Trim(std::string_view s) {
  const char* ws = " \t\r\n\v\f";
  const size_t b = s.find_first_not_of(ws);
  if (b == std::string_view::npos) return {};
  const size_t e = s.find_last_not_of(ws);
  return s.substr(b, e - b + 1);
}

std::vector<std::string_view> SplitWhitespace(std::string_view line) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    size_t j = i;
    while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

std::vector<std::string_view> SplitOn(std::string_view line, char sep) {
  std::vector<std::string_view> out;
  size_t start = 0;
  for (;;) {
    const size_t p = line.find(sep, start);
    if (p == std::string_view::npos) {
      out.push_back(Trim(line.substr(start)));
      return out;
    }
    out.push_back(Trim(line.substr(start, p - start)));
    start = p + 1;
  }
}

double ParseDouble(std::string_view token, const std::string& file, int line, const std::string& field) {
  token = Trim(token);
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  double value = 0.0;
  const auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (token.empty() || ec != std::errc() || ptr != token.data() + token.size()) {
    throw Error(file, line, field, "a number, got '" + std::string(token) + "'");
  }
  if (!std::isfinite(value)) throw Error(file, line, field, "a finite number, got '" + std::string(token) + "'");
  return value;
}

int64_t ParseInt(std::string_view token, const std::string& file, int line, const std::string& field) {
  token = Trim(token);
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  int64_t value = 0;
  const auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (token.empty() || ec != std::errc() || ptr != token.data() + token.size()) {
    throw Error(file, line, field, "an integer, got '" + std::string(token) + "'");
  }
  return value;
}

bool LineReader::Next(std::string_view* line) {
  if (pos_ >= text_.size()) return false;
  size_t end = text_.find('\n', pos_);
  if (end == std::string_view::npos) end = text_.size();
  std::string_view l = text_.substr(pos_, end - pos_);
  if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
  *line = l;
  pos_ = end + 1;
  ++line_number_;
  return true;
}

}  // namespace traverse
