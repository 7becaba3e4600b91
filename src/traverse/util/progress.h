// Progress reporting for long CLI work. On a terminal it redraws one bar
// line; otherwise (CI logs, pipes) it prints a plain line at every 10 % step,
// so logs stay short and deterministic.
//
//   Progress progress("rendering", frames.size());
//   for (...) { ...; progress.Advance(); }
//   progress.Finish();
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

namespace traverse {

class Progress {
 public:
  enum class Mode { kAuto, kBar, kLines, kSilent };

  Progress(std::string label, int64_t total, Mode mode = Mode::kAuto, std::FILE* out = stderr);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void Advance(int64_t n = 1);
  // Prints the final line. A Progress destroyed unfinished (the work failed)
  // prints no "done".
  void Finish();

  int64_t done() const { return done_; }
  Mode mode() const { return mode_; }

 private:
  void Draw(bool final_line);

  std::string label_;
  int64_t total_;
  int64_t done_ = 0;
  int last_decile_ = -1;
  bool finished_ = false;
  bool drawn_ = false;
  Mode mode_;
  std::FILE* out_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace traverse
