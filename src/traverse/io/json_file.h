// JSON files with errors that name the file and the field path:
//
//   JsonReader root = JsonReader::FromFile("dataset.json");
//   double fx = root["cameras"][0].Double("fx");   // "dataset.json: cameras[0].fx: expected a number"
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "traverse/geometry/rigid3.h"

namespace traverse {

// The deepest nesting of arrays and objects a JSON input may have; none of
// ours comes near it, and values much deeper would overflow the stack of
// the library's recursive copy and print.
inline constexpr int kMaxJsonDepth = 100;

// Parses a JSON file; syntax errors become Error with the line number, as do
// numbers beyond double range and nesting deeper than kMaxJsonDepth.
nlohmann::json ReadJsonFile(const std::filesystem::path& path);
nlohmann::json ParseJson(const std::string& text, const std::string& source);

// Writes `value` (2-space indent) atomically.
void WriteJsonFile(const std::filesystem::path& path, const nlohmann::json& value);

// A read-only view of one JSON node that remembers the file and the path to
// the node, so every type or range error says exactly where it is.
class JsonReader {
 public:
  JsonReader(const nlohmann::json* node, std::string file, std::string path)
      : node_(node), file_(std::move(file)), path_(std::move(path)) {}

  const nlohmann::json& json() const { return *node_; }
  const std::string& path() const { return path_; }
  const std::string& file() const { return file_; }

  bool Has(const std::string& key) const;
  // Child object member (required) / array element.
  JsonReader operator[](const std::string& key) const;
  JsonReader operator[](size_t index) const;
  std::optional<JsonReader> Optional(const std::string& key) const;
  size_t ArraySize() const;  // throws unless an array

  double Double(const std::string& key) const;
  double Double(const std::string& key, double fallback) const;
  double PositiveDouble(const std::string& key) const;
  int64_t Int(const std::string& key) const;
  int64_t Int(const std::string& key, int64_t fallback) const;
  std::string String(const std::string& key) const;
  std::string String(const std::string& key, const std::string& fallback) const;
  bool Bool(const std::string& key, bool fallback) const;
  // An array of exactly n numbers (n = 0: any length).
  std::vector<double> Doubles(const std::string& key, size_t n = 0) const;
  Eigen::Vector3d Vector3(const std::string& key) const;
  // {"translation": [x, y, z], "rotation_xyzw": [qx, qy, qz, qw]}; the
  // quaternion must have unit norm within 1e-6 (it is then renormalised).
  Rigid3d Pose(const std::string& key) const;

  // Throws Error for this node (or its `key` member) with the expectation.
  [[noreturn]] void Fail(const std::string& expectation) const;
  [[noreturn]] void Fail(const std::string& key, const std::string& expectation) const;

 private:
  std::string ChildPath(const std::string& key) const;
  const nlohmann::json& Member(const std::string& key) const;

  const nlohmann::json* node_;
  std::string file_;
  std::string path_;
};

// Parses `root` from `file`; keep the returned document alive while using readers.
struct JsonDocument {
  explicit JsonDocument(const std::filesystem::path& file) : value(ReadJsonFile(file)), file_name(file.string()) {}
  JsonReader Root() const { return JsonReader(&value, file_name, ""); }
  nlohmann::json value;
  std::string file_name;
};

// {"translation": [...], "rotation_xyzw": [...]}
nlohmann::json PoseToJson(const Rigid3d& pose);

}  // namespace traverse
