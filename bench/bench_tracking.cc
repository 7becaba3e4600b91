// Cost of one target-tracker update (tracking/target_tracker.h) on the mast
// stereo pair of the simulated target approach at 1024x768: prediction, NCC
// search, the affine templates, the recent template and stereo verification
// of one target; and of several independent targets updated in parallel
// (one tracker per target, one thread each). And of the monocular landmark
// tracker (tracking/landmark_tracker.h) on the same left images: one
// landmark, and four landmarks on 1, 2 or 4 threads (one task each), two
// stops after designation and near the end of the approach.
//
//   ./bench_tracking
#include <benchmark/benchmark.h>

#include <algorithm>
#include <memory>
#include <thread>
#include <vector>

#include "traverse/sim/baked_surface.h"
#include "traverse/sim/render.h"
#include "traverse/sim/scenario.h"
#include "traverse/sim/simulate.h"
#include "traverse/tracking/landmark_tracker.h"
#include "traverse/tracking/target_tracker.h"

namespace traverse {
namespace {

// The simulated target approach at 1024x768 over its first `frames` stops:
// camera poses (true pose, commanded mast angles) and rendered images.
class ApproachScene {
 public:
  explicit ApproachScene(int frames)
      : scenario_(MakeScenario(frames)), world_(scenario_), baked_(world_.surface()) {}
  const sim::Scenario& scenario() const { return scenario_; }
  const sim::SimulatedWorld& world() const { return world_; }
  Rigid3d Pose(size_t camera, size_t i) const {
    const sim::ScenarioGeometry& g = world_.geometry();
    return world_.SiteFromCamera(scenario_.cameras[camera], g.site_from_rover[i].pose, g.mast_azimuth_rad[i],
                                 g.mast_elevation_rad[i]);
  }
  sim::RenderedImage Render(size_t camera, size_t i) const {
    return sim::Render(baked_, scenario_.cameras[camera].intrinsics, Pose(camera, i), scenario_.lighting,
                       sim::FrameRenderOptions(scenario_, 600.0, static_cast<int64_t>(i), camera, 2));
  }

 private:
  static sim::Scenario MakeScenario(int frames) {
    sim::ScenarioOverrides o;
    o.resolution = "1024x768";
    o.max_frames = frames;
    return sim::MakeScenario("target-approach", o);
  }
  sim::Scenario scenario_;
  sim::SimulatedWorld world_;
  sim::BakedSurface baked_;
};

// Two consecutive mast stereo pairs 8 m from the target and the camera motion between them.
struct Frames {
  cv::Mat left0, right0, left1, right1;
  Rigid3d cur_from_prev;
  RectifiedGeometry geometry;
  Eigen::Vector2d target;
};

const Frames& TwoFrames() {
  static const Frames frames = [] {
    const ApproachScene scene(14);
    Frames f;
    const sim::RenderedImage view = scene.Render(0, 11);
    f.left0 = view.image;
    f.right0 = scene.Render(1, 11).image;
    f.left1 = scene.Render(0, 13).image;
    f.right1 = scene.Render(1, 13).image;
    f.cur_from_prev = scene.Pose(0, 13).Inverse() * scene.Pose(0, 11);
    const PinholeCamera& k = scene.scenario().cameras[0].intrinsics;
    f.geometry = {k.fx(), k.fy(), k.cx(), k.cy(), 0.2};
    // Designated as the simulator designates: deepest inside the rock's image.
    f.target = scene.world().DesignateTarget(k, scene.Pose(0, 11), view.depth)->pixel;
    return f;
  }();
  return frames;
}

// Argument 1: with the 3D refinement (the default), 0: without. Counter
// "refined": 1 when the refinement's result was kept.
void BM_TrackerUpdate(benchmark::State& state) {
  const Frames& f = TwoFrames();
  TargetTrackerOptions options;
  options.refine_3d = state.range(0) != 0;
  bool refined = false;
  for (auto _ : state) {
    state.PauseTiming();
    TargetTracker t = [&] {
      TargetTracker copy(f.geometry, options);
      copy.Designate(f.left0, f.right0, f.target);
      return copy;
    }();
    state.ResumeTiming();
    const TargetState s = t.Update(f.left1, f.right1, f.cur_from_prev);
    refined = options.refine_3d &&
              std::find(s.fallbacks.begin(), s.fallbacks.end(), "3d refinement") == s.fallbacks.end();
  }
  state.counters["updates_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["refined"] = refined ? 1.0 : 0.0;
}
BENCHMARK(BM_TrackerUpdate)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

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

// The left mast image 8 m from the target (frame 11, the designation) and
// two later ones: two stops on (frame 13) and near the end of the approach
// (frame 61), each with the target's true growth since the designation
// (its depth ratio) and its true image motion (what the caller passes as
// scale and shift_px).
struct LandmarkFrames {
  cv::Mat first;
  std::vector<cv::Mat> later;
  std::vector<double> scale;
  std::vector<Eigen::Vector2d> shift;
  Eigen::Vector2d target;
};

const LandmarkFrames& LandmarkImages() {
  static const LandmarkFrames frames = [] {
    const ApproachScene scene(62);
    const PinholeCamera& k = scene.scenario().cameras[0].intrinsics;
    const auto pose = [&](size_t i) { return scene.Pose(0, i); };
    const Eigen::Vector3d top = scene.world().placed_rock_surface().RockTop(0);
    const Eigen::Vector3d point(top.x(), top.y(), top.z() - 0.03);
    LandmarkFrames f;
    f.first = scene.Render(0, 11).image;
    f.target = *k.Project(pose(11).Inverse() * point);
    for (const size_t i : {13, 61}) {
      f.later.push_back(scene.Render(0, i).image);
      f.scale.push_back((pose(11).Inverse() * point).z() / (pose(i).Inverse() * point).z());
      f.shift.push_back(*k.Project(pose(i).Inverse() * point) - f.target);
    }
    return f;
  }();
  return frames;
}

// n landmarks on the target rock around the target point (3 px apart, so
// each template stays on the rock).
std::vector<Eigen::Vector2d> Landmarks(const LandmarkFrames& f, int n) {
  std::vector<Eigen::Vector2d> out;
  for (int k = 0; k < n; ++k) out.push_back(f.target + Eigen::Vector2d(3.0 * (k % 2) - 1.5, 3.0 * (k / 2) - 1.5));
  return out;
}

// range(0): 0 two stops after the designation (scale 1.07), 1 near the end
// of the approach (scale ~3: a wider window to prefilter and reduce).
void BM_LandmarkUpdate(benchmark::State& state) {
  const LandmarkFrames& f = LandmarkImages();
  const auto later = static_cast<size_t>(state.range(0));
  LandmarkTracker tracker;
  for (auto _ : state) {
    state.PauseTiming();
    tracker.Designate(f.first, Landmarks(f, 1));
    state.ResumeTiming();
    benchmark::DoNotOptimize(tracker.Update(f.later[later], f.scale[later], f.shift[later]));
  }
  state.counters["scale"] = f.scale[later];
  state.counters["tracked"] = tracker.num_tracked();
  state.counters["updates_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LandmarkUpdate)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

// Four landmarks on range(1) threads (one task per landmark); range(0) as above.
void BM_LandmarkUpdateThreads(benchmark::State& state) {
  const LandmarkFrames& f = LandmarkImages();
  const auto later = static_cast<size_t>(state.range(0));
  LandmarkTrackerOptions o;
  o.num_threads = static_cast<int>(state.range(1));
  LandmarkTracker tracker(o);
  for (auto _ : state) {
    state.PauseTiming();
    tracker.Designate(f.first, Landmarks(f, 4));
    state.ResumeTiming();
    benchmark::DoNotOptimize(tracker.Update(f.later[later], f.scale[later], f.shift[later]));
  }
  state.counters["tracked"] = tracker.num_tracked();
  state.counters["landmark_updates_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations() * 4), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LandmarkUpdateThreads)
    ->ArgsProduct({{0, 1}, {1, 2, 4}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace traverse

BENCHMARK_MAIN();
