#include "traverse/util/progress.h"

#include <unistd.h>

#include <algorithm>
#include <utility>

namespace traverse {

Progress::Progress(std::string label, int64_t total, Mode mode, std::FILE* out)
    : label_(std::move(label)), total_(std::max<int64_t>(total, 0)), mode_(mode), out_(out) {
  if (mode_ == Mode::kAuto) mode_ = isatty(fileno(out_)) ? Mode::kBar : Mode::kLines;
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

// Unfinished (a run that failed): no "done" line; a bar is ended so that
// the error line starts a line of its own.
Progress::~Progress() {
  if (finished_) return;
  finished_ = true;
  if (mode_ == Mode::kBar && drawn_) {
    std::fputc('\n', out_);
    std::fflush(out_);
  }
}

void Progress::Advance(int64_t n) {
  done_ = std::min(total_, done_ + n);
  if (mode_ == Mode::kSilent || finished_) return;
  if (mode_ == Mode::kLines) {
    const int decile = total_ > 0 ? static_cast<int>(done_ * 10 / total_) : 10;
    if (decile != last_decile_ && decile < 10) {
      last_decile_ = decile;
      Draw(false);
    }
    return;
  }
  const auto now = std::chrono::steady_clock::now();
  if (now - last_draw_ > std::chrono::milliseconds(100)) {
    last_draw_ = now;
    Draw(false);
  }
}

void Progress::Finish() {
  if (finished_) return;
  finished_ = true;
  if (mode_ != Mode::kSilent) Draw(true);
}

void Progress::Draw(bool final_line) {
  drawn_ = true;
  const double frac = total_ > 0 ? static_cast<double>(done_) / static_cast<double>(total_) : 1.0;
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (mode_ == Mode::kBar) {
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(frac * kWidth);
    std::string bar(static_cast<size_t>(filled), '#');
    bar.resize(kWidth, '.');
    std::fprintf(out_, "\r%s [%s] %lld/%lld %5.1f%% %.1fs", label_.c_str(), bar.c_str(),
                 static_cast<long long>(done_), static_cast<long long>(total_), 100.0 * frac, secs);
    if (final_line) std::fputc('\n', out_);
  } else {
    std::fprintf(out_, "%s: %lld/%lld (%.0f%%)%s\n", label_.c_str(), static_cast<long long>(done_),
                 static_cast<long long>(total_), 100.0 * frac, final_line ? " done" : "");
  }
  std::fflush(out_);
}

}  // namespace traverse
