// Shared by the fuzz targets that read folders: a scratch folder of this
// process's own, the "==> NAME <==" convention that splits one input into
// files, and safe file names. Header-only; each target is one program.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "traverse/util/error.h"

namespace traverse::fuzz {

namespace fs = std::filesystem;

// Where Scratch() made its folder (for the exit handler).
inline fs::path* ScratchPath() {
  static fs::path path;
  return &path;
}

// $TMPDIR if set, else /dev/shm (memory: the fuzzer writes files for every
// input) if there is one, else the system's temporary folder.
inline fs::path TempRoot() {
  std::error_code ec;
  if (std::getenv("TMPDIR") == nullptr && fs::is_directory("/dev/shm", ec)) return "/dev/shm";
  return fs::temp_directory_path();
}

// This process's folder, <root>/traverse_<target>.<pid>, made on first
// use and removed at exit (never destroyed before the exit handler runs). A
// crash skips the exit handler, so first the folders of processes that no
// longer run are removed.
inline const fs::path& Scratch(const char* target) {
  static const fs::path* dir = [target] {
    const std::string prefix = std::string("traverse_") + target + ".";
    const fs::path root = TempRoot();
    std::error_code ec;
    std::vector<fs::path> stale;
    for (fs::directory_iterator it(root, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string entry = it->path().filename().string();
      const std::string pid = entry.substr(std::min(prefix.size(), entry.size()));
      if (entry.rfind(prefix, 0) == 0 && !pid.empty() && pid.find_first_not_of("0123456789") == std::string::npos &&
          !fs::exists("/proc/" + pid, ec)) {
        stale.push_back(it->path());
      }
    }
    for (const fs::path& s : stale) fs::remove_all(s, ec);
    auto* path = new fs::path(root / (prefix + std::to_string(getpid())));
    *ScratchPath() = *path;
    fs::remove_all(*path, ec);
    if (!fs::create_directory(*path, ec)) {
      std::fprintf(stderr, "cannot create %s: %s\n", path->c_str(), ec.message().c_str());
      std::abort();
    }
    std::atexit([] {
      std::error_code ignored;
      fs::remove_all(*ScratchPath(), ignored);
    });
    return path;
  }();
  return *dir;
}

struct Section {
  std::string name;
  std::string_view body;
};

// Splits `text` at lines "==> NAME <==" (as `head` prints several files);
// the text before the first such line is the section `first`.
inline std::vector<Section> SplitSections(std::string_view text, const std::string& first) {
  std::vector<Section> out{{first, {}}};
  size_t body_start = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.size() >= 8 && line.substr(0, 4) == "==> " && line.substr(line.size() - 4) == " <==") {
      out.back().body = text.substr(body_start, pos - body_start);
      out.push_back({std::string(line.substr(4, line.size() - 8)), {}});
      body_start = end < text.size() ? end + 1 : text.size();
    }
    if (end == text.size()) break;
    pos = end + 1;
  }
  out.back().body = text.substr(body_start);
  return out;
}

inline void WriteFile(const fs::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) {
    std::perror(path.c_str());
    std::abort();
  }
}

// A plain file name: 1 to 40 of [A-Za-z0-9._-], not "." or "..".
inline bool SafeName(std::string_view name) {
  if (name.empty() || name.size() > 40 || name == "." || name == "..") return false;
  for (const char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

// Runs `fn`, for which traverse::Error is the expected failure of bad input
// (anything else escapes to the fuzzer and is a finding).
template <typename Fn>
void Try(Fn fn) {
  try {
    fn();
  } catch (const traverse::Error&) {
  }
}

// Removes the files `names` from `dir`, then writes each section of `text`
// (SplitSections, the text before the first "==> NAME <==" line being
// `first`) whose name is one of them.
template <size_t N>
void WriteNamedSections(const fs::path& dir, std::string_view text, const std::string& first,
                        const char* const (&names)[N]) {
  std::error_code ec;
  for (const char* name : names) fs::remove(dir / name, ec);
  for (const Section& s : SplitSections(text, first)) {
    for (const char* name : names) {
      if (s.name == name) WriteFile(dir / name, s.body);
    }
  }
}

}  // namespace traverse::fuzz
