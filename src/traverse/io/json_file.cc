#include "traverse/io/json_file.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <limits>
#include <utility>
#include <vector>

#include "traverse/util/atomic_file.h"
#include "traverse/util/error.h"
#include "traverse/util/text.h"

namespace traverse {

namespace {

// The deepest nesting of arrays and objects, walked without recursion.
int NestingDepth(const nlohmann::json& root) {
  int deepest = 0;
  std::vector<std::pair<const nlohmann::json*, int>> stack = {{&root, 0}};
  while (!stack.empty()) {
    const auto [node, depth] = stack.back();
    stack.pop_back();
    if (!node->is_structured()) continue;
    deepest = std::max(deepest, depth + 1);
    if (deepest > kMaxJsonDepth) return deepest;
    for (const nlohmann::json& child : *node) stack.emplace_back(&child, depth + 1);
  }
  return deepest;
}

// The line and field path of the first number token in `text` beyond the
// range of a double (numbers), or of the first array or object opened
// deeper than kMaxJsonDepth (!numbers): a scan that follows strings, keys
// and indices without building anything, run only once a parse has failed.
struct JsonSpot {
  int line = 1;
  std::string path;
  std::string token;
};

std::optional<JsonSpot> FindJsonSpot(const std::string& text, bool numbers) {
  struct Level {
    bool object;
    size_t index = 0;
    std::string key;
    bool expecting_key = true;
  };
  std::vector<Level> stack;
  int line = 1;
  const auto spot = [&](std::string token) {
    JsonSpot s{line, "", std::move(token)};
    constexpr size_t kShown = 6;  // a path 100 levels deep is cut short
    for (size_t k = 0; k < stack.size() && k < kShown; ++k) {
      const Level& lv = stack[k];
      if (lv.object) {
        if (!lv.key.empty()) s.path += (s.path.empty() ? "" : ".") + lv.key;
      } else {
        s.path += "[" + std::to_string(lv.index) + "]";
      }
    }
    if (stack.size() > kShown) s.path += "...";
    return s;
  };
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '\n') {
      ++line;
    } else if (c == '"') {
      std::string content;
      for (++i; i < text.size() && text[i] != '"'; ++i) {
        if (text[i] == '\\' && i + 1 < text.size()) content += text[i++];
        content += text[i];
      }
      if (!stack.empty() && stack.back().object && stack.back().expecting_key) {
        stack.back().key = content;
        stack.back().expecting_key = false;
      }
    } else if (c == '{' || c == '[') {
      if (!numbers && static_cast<int>(stack.size()) + 1 > kMaxJsonDepth) return spot("");
      stack.push_back(Level{c == '{'});
    } else if (c == '}' || c == ']') {
      if (!stack.empty()) stack.pop_back();
    } else if (c == ',') {
      if (!stack.empty()) {
        if (stack.back().object) {
          stack.back().expecting_key = true;
        } else {
          ++stack.back().index;
        }
      }
    } else if (c == '-' || (c >= '0' && c <= '9')) {
      size_t j = i;
      while (j < text.size() && (std::isdigit(static_cast<unsigned char>(text[j])) != 0 || text[j] == '-' ||
                                 text[j] == '+' || text[j] == '.' || text[j] == 'e' || text[j] == 'E')) {
        ++j;
      }
      const std::string token = text.substr(i, j - i);
      if (numbers && std::isinf(std::strtod(token.c_str(), nullptr))) return spot(token);
      i = j - 1;
    }
  }
  return std::nullopt;
}

// nlohmann's message without its "[json.exception.x.y] " tag.
std::string Untagged(const char* what) {
  std::string s = what;
  if (s.rfind("[json.exception.", 0) == 0) {
    if (const size_t end = s.find("] "); end != std::string::npos) s.erase(0, end + 2);
  }
  return s;
}

}  // namespace

nlohmann::json ParseJson(const std::string& text, const std::string& source) {
  // The parser itself keeps its own stack (no recursion), but copying,
  // printing and comparing values recurse: refuse deep nesting here, and
  // the callback stops the parse early when a document goes deeper still.
  bool too_deep = false;
  const nlohmann::json::parser_callback_t depth_guard = [&too_deep](int depth, nlohmann::json::parse_event_t,
                                                                    nlohmann::json&) {
    if (depth <= kMaxJsonDepth) return true;
    too_deep = true;
    return false;  // not kept: the document is refused below
  };
  nlohmann::json value;
  try {
    value = nlohmann::json::parse(text, depth_guard);
  } catch (const nlohmann::json::out_of_range& e) {
    // A number beyond the range of a double (1e400), which nlohmann reports
    // as "number overflow parsing '1e400'", without saying where.
    if (const std::optional<JsonSpot> at = FindJsonSpot(text, /*numbers=*/true)) {
      throw Error(source, at->line, at->path.empty() ? "<root>" : at->path,
                  "a number within the range of a double, got " + at->token);
    }
    throw Error(source, "", "numbers within the range of a double (" + Untagged(e.what()) + ")");
  } catch (const nlohmann::json::parse_error& e) {
    const size_t pos = std::min<size_t>(e.byte, text.size());
    const int line = 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(pos > 0 ? pos - 1 : 0), '\n'));
    std::string what = e.what();
    // nlohmann's message: "[json.exception.parse_error.101] parse error at line 3, column 5: ..."
    if (const size_t colon = what.find(": "); colon != std::string::npos) what = what.substr(colon + 2);
    throw Error(source, line, "", "valid JSON (" + what + ")");
  } catch (const nlohmann::json::exception& e) {
    throw Error(source, "", "valid JSON (" + Untagged(e.what()) + ")");
  }
  if (too_deep || NestingDepth(value) > kMaxJsonDepth) {
    const std::string expectation = "JSON nested at most " + std::to_string(kMaxJsonDepth) + " levels deep";
    if (const std::optional<JsonSpot> at = FindJsonSpot(text, /*numbers=*/false)) {
      throw Error(source, at->line, at->path.empty() ? "<root>" : at->path, expectation);
    }
    throw Error(source, "", expectation);
  }
  return value;
}

nlohmann::json ReadJsonFile(const std::filesystem::path& path) {
  return ParseJson(ReadFileBytes(path), path.string());
}

void WriteJsonFile(const std::filesystem::path& path, const nlohmann::json& value) {
  WriteFileAtomic(path, value.dump(2) + "\n");
}

std::string JsonReader::ChildPath(const std::string& key) const {
  return path_.empty() ? key : path_ + "." + key;
}

void JsonReader::Fail(const std::string& expectation) const {
  throw Error(file_, path_.empty() ? "<root>" : path_, expectation);
}

void JsonReader::Fail(const std::string& key, const std::string& expectation) const {
  throw Error(file_, ChildPath(key), expectation);
}

bool JsonReader::Has(const std::string& key) const { return node_->is_object() && node_->contains(key); }

const nlohmann::json& JsonReader::Member(const std::string& key) const {
  if (!node_->is_object()) Fail("an object");
  const auto it = node_->find(key);
  if (it == node_->end()) Fail(key, "a value (missing)");
  return *it;
}

JsonReader JsonReader::operator[](const std::string& key) const {
  return JsonReader(&Member(key), file_, ChildPath(key));
}

JsonReader JsonReader::operator[](size_t index) const {
  if (!node_->is_array() || index >= node_->size()) Fail("an array with element " + std::to_string(index));
  return JsonReader(&(*node_)[index], file_, path_ + "[" + std::to_string(index) + "]");
}

std::optional<JsonReader> JsonReader::Optional(const std::string& key) const {
  if (!Has(key) || (*node_)[key].is_null()) return std::nullopt;
  return (*this)[key];
}

size_t JsonReader::ArraySize() const {
  if (!node_->is_array()) Fail("an array");
  return node_->size();
}

double JsonReader::Double(const std::string& key) const {
  const nlohmann::json& v = Member(key);
  if (!v.is_number()) Fail(key, "a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) Fail(key, "a finite number");
  return d;
}

double JsonReader::Double(const std::string& key, double fallback) const {
  return Has(key) ? Double(key) : fallback;
}

double JsonReader::PositiveDouble(const std::string& key) const {
  const double d = Double(key);
  if (!(d > 0.0)) Fail(key, "a positive number, got " + std::to_string(d));
  return d;
}

int64_t JsonReader::Int(const std::string& key) const {
  const nlohmann::json& v = Member(key);
  if (!v.is_number_integer()) Fail(key, "an integer");
  if (v.is_number_unsigned() && v.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
    Fail(key, "an integer within 64-bit range, got " + v.dump());
  }
  return v.get<int64_t>();
}

int64_t JsonReader::Int(const std::string& key, int64_t fallback) const { return Has(key) ? Int(key) : fallback; }

std::string JsonReader::String(const std::string& key) const {
  const nlohmann::json& v = Member(key);
  if (!v.is_string()) Fail(key, "a string");
  return v.get<std::string>();
}

std::string JsonReader::String(const std::string& key, const std::string& fallback) const {
  return Has(key) ? String(key) : fallback;
}

bool JsonReader::Bool(const std::string& key, bool fallback) const {
  if (!Has(key)) return fallback;
  const nlohmann::json& v = Member(key);
  if (!v.is_boolean()) Fail(key, "true or false");
  return v.get<bool>();
}

std::vector<double> JsonReader::Doubles(const std::string& key, size_t n) const {
  const nlohmann::json& v = Member(key);
  const std::string what = n > 0 ? "an array of " + std::to_string(n) + " numbers" : "an array of numbers";
  if (!v.is_array() || (n > 0 && v.size() != n)) Fail(key, what);
  std::vector<double> out;
  for (const nlohmann::json& e : v) {
    if (!e.is_number() || !std::isfinite(e.get<double>())) Fail(key, what);
    out.push_back(e.get<double>());
  }
  return out;
}

Eigen::Vector3d JsonReader::Vector3(const std::string& key) const {
  const std::vector<double> v = Doubles(key, 3);
  return Eigen::Vector3d(v[0], v[1], v[2]);
}

Rigid3d JsonReader::Pose(const std::string& key) const {
  const JsonReader p = (*this)[key];
  const Eigen::Vector3d t = p.Vector3("translation");
  const std::vector<double> q = p.Doubles("rotation_xyzw", 4);
  const Eigen::Quaterniond quat(q[3], q[0], q[1], q[2]);
  if (std::abs(quat.norm() - 1.0) > 1e-6) p.Fail("rotation_xyzw", "a unit quaternion (x, y, z, w)");
  return Rigid3d(quat, t);
}

nlohmann::json PoseToJson(const Rigid3d& pose) {
  const Eigen::Quaterniond& q = pose.rotation;
  return {{"translation", {pose.translation.x(), pose.translation.y(), pose.translation.z()}},
          {"rotation_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

}  // namespace traverse
