// Cost of one target-tracker update (tracking/target_tracker.h) on the mast
// stereo pair of the simulated target approach at 1024x768: prediction, NCC
// search, the affine templates, the recent template and stereo verification
// of one target; and of several independent targets updated in parallel
// (one tracker per target, one thread each).
//
//   ./bench_tracking
#include <benchmark/benchmark.h>

#include <memory>
#include <thread>
#include <vector>

#include "traverse/sim/baked_surface.h"
#include "traverse/sim/render.h"
#include "traverse/sim/scenario.h"
#include "traverse/sim/simulate.h"
#include "traverse/tracking/target_tracker.h"

namespace traverse {
namespace {

// Two consecutive mast stereo pairs 8 m from the target and the camera motion between them.
struct Frames {
  cv::Mat left0, right0, left1, right1;
  Rigid3d cur_from_prev;
  RectifiedGeometry geometry;
  Eigen::Vector2d target;
};

const Frames& TwoFrames() {
  static const Frames frames = [] {
    sim::ScenarioOverrides o;
    o.resolution = "1024x768";
    o.max_frames = 14;
    const sim::Scenario s = sim::MakeScenario("target-approach", o);
    const sim::SimulatedWorld world(s);
    const sim::BakedSurface baked(world.surface());
    const sim::ScenarioGeometry& g = world.geometry();
    const auto pose = [&](size_t c, size_t i) {
      return world.SiteFromCamera(s.cameras[c], g.site_from_rover[i].pose, g.mast_azimuth_rad[i], g.mast_elevation_rad[i]);
    };
    const auto image = [&](size_t c, size_t i) {
      return sim::Render(baked, s.cameras[c].intrinsics, pose(c, i), s.lighting,
                         sim::FrameRenderOptions(s, 600.0, static_cast<int64_t>(i), c, 2))
          .image;
    };
    Frames f;
    f.left0 = image(0, 11);
    f.right0 = image(1, 11);
    f.left1 = image(0, 13);
    f.right1 = image(1, 13);
    f.cur_from_prev = pose(0, 13).Inverse() * pose(0, 11);
    const PinholeCamera& k = s.cameras[0].intrinsics;
    f.geometry = {k.fx(), k.fy(), k.cx(), k.cy(), 0.2};
    const Eigen::Vector3d top = world.placed_rock_surface().RockTop(0);
    f.target = *k.Project(pose(0, 11).Inverse() * Eigen::Vector3d(top.x(), top.y(), top.z() - 0.03));
    return f;
  }();
  return frames;
}

void BM_TrackerUpdate(benchmark::State& state) {
  const Frames& f = TwoFrames();
  for (auto _ : state) {
    state.PauseTiming();
    TargetTracker t = [&] {
      TargetTracker copy(f.geometry);
      copy.Designate(f.left0, f.right0, f.target);
      return copy;
    }();
    state.ResumeTiming();
    benchmark::DoNotOptimize(t.Update(f.left1, f.right1, f.cur_from_prev));
  }
  state.counters["updates_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_TrackerUpdate)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Designate(benchmark::State& state) {
  const Frames& f = TwoFrames();
  for (auto _ : state) {
    TargetTracker t(f.geometry);
    benchmark::DoNotOptimize(t.Designate(f.left0, f.right0, f.target));
  }
}
BENCHMARK(BM_Designate)->Unit(benchmark::kMillisecond);

// range(0) targets around the designated one (offsets of 40 px), each
// updated by its own thread.
void BM_TrackerUpdateParallel(benchmark::State& state) {
  const Frames& f = TwoFrames();
  const int n = static_cast<int>(state.range(0));
  for (auto _ : state) {
    state.PauseTiming();
    std::vector<std::unique_ptr<TargetTracker>> trackers;
    for (int k = 0; k < n; ++k) {
      trackers.push_back(std::make_unique<TargetTracker>(f.geometry));
      trackers.back()->Designate(f.left0, f.right0, f.target + Eigen::Vector2d(40.0 * (k % 3 - 1), 40.0 * (k / 3)));
    }
    state.ResumeTiming();
    std::vector<std::thread> threads;
    for (int k = 0; k < n; ++k) {
      threads.emplace_back([&, k] { trackers[static_cast<size_t>(k)]->Update(f.left1, f.right1, f.cur_from_prev); });
    }
    for (std::thread& t : threads) t.join();
  }
  state.counters["target_updates_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations() * n), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_TrackerUpdateParallel)->Arg(1)->Arg(2)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace traverse

BENCHMARK_MAIN();
