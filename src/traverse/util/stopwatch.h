// Wall-clock timing of pipeline stages for the summaries (`ms` fields of
// odometry.json and the like). Timings are reported, never used to decide
// anything: the same input gives the same output however long it took.
//
//   const Stopwatch::TimePoint t0 = Stopwatch::Now();
//   DetectFeatures(...);
//   step.ms_features = MsSince(t0);
#pragma once

#include <chrono>

namespace traverse {

struct Stopwatch {
  using Clock = std::chrono::steady_clock;  // monotonic: unaffected by clock adjustments
  using TimePoint = Clock::time_point;
  static TimePoint Now() { return Clock::now(); }
};

// Milliseconds elapsed since `start` (steady clock).
inline double MsSince(Stopwatch::TimePoint start) {
  return std::chrono::duration<double, std::milli>(Stopwatch::Clock::now() - start).count();
}

}  // namespace traverse
