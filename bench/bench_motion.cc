// Cost of one stereo VO step's estimation core on the Devon Island rig
// (f = 387.6 px, b = 0.24 m, 512×384): triangulating the matches with their
// covariances, and the full EstimateStereoMotion (RANSAC with local
// optimisation, then the maximum-likelihood refinement) on 400
// correspondences of which 20 % are gross mismatches. Inputs are made once,
// seeded; every iteration solves the same problem from scratch.
//
//   ./bench_motion --benchmark_repetitions=9 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "traverse/geometry/se3.h"
#include "traverse/odometry/motion_estimation.h"
#include "traverse/stereo/triangulation.h"

namespace traverse {
namespace {

const RectifiedGeometry kRig{387.6, 387.6, 253.76, 185.11, 0.24};
constexpr int kWidth = 512, kHeight = 384;

// A 0.2 m forward step with a 2° turn, as on the Devon traverse.
const Rigid3d kStep(ExpSO3(Eigen::Vector3d(0.01, 0.035, -0.01)), Eigen::Vector3d(0.01, -0.05, 0.2));

struct Step {
  std::vector<StereoObservation> frame1, frame2;
};

// n matches of scene points 1.5–40 m away, 0.5 px noise, the given fraction
// replaced in frame 2 by a random pixel with a random disparity.
Step MakeStep(int n, double outlier_fraction, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, kWidth - 1.0), v(0.0, kHeight - 1.0), z(1.5, 40.0), unit(0.0, 1.0),
      disparity(1.0, 60.0);
  std::normal_distribution<double> noise(0.0, 0.5);
  auto noisy = [&](StereoObservation o) {
    o.u_left += noise(rng);
    o.v_left += noise(rng);
    o.u_right += noise(rng);
    o.v_right += noise(rng);
    return o;
  };
  Step s;
  while (static_cast<int>(s.frame1.size()) < n) {
    const double depth = z(rng);
    const Eigen::Vector3d p2((u(rng) - kRig.cu_px) * depth / kRig.fx_px, (v(rng) - kRig.cv_px) * depth / kRig.fy_px,
                             depth);
    const Eigen::Vector3d p1 = kStep * p2;
    if (p1.z() < 1.0) continue;
    StereoObservation o2 = noisy(ProjectToStereo(kRig, p2));
    if (unit(rng) < outlier_fraction) {
      o2.u_left = u(rng);
      o2.v_left = v(rng);
      o2.u_right = o2.u_left - disparity(rng);
      o2.v_right = o2.v_left;
    }
    s.frame1.push_back(noisy(ProjectToStereo(kRig, p1)));
    s.frame2.push_back(o2);
  }
  return s;
}

void BM_TriangulateAll(benchmark::State& state) {
  const Step s = MakeStep(static_cast<int>(state.range(0)), 0.0, 1);
  const TriangulationOptions options;
  for (auto _ : state) {
    TriangulationBatch batch = TriangulateAll(kRig, s.frame1, options);
    benchmark::DoNotOptimize(batch.points.data());
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_TriangulateAll)->Arg(1000)->Unit(benchmark::kMicrosecond);

// Triangulated correspondences of a step (both frames' points valid).
struct Correspondences {
  std::vector<Eigen::Vector3d> p1, p2;
  std::vector<Eigen::Matrix3d> c1, c2;
};
Correspondences Triangulated(const Step& s) {
  const TriangulationOptions options;
  const TriangulationBatch a = TriangulateAll(kRig, s.frame1, options), b = TriangulateAll(kRig, s.frame2, options);
  Correspondences c;
  for (size_t i = 0; i < a.points.size(); ++i) {
    if (!a.points[i].ok() || !b.points[i].ok()) continue;
    c.p1.push_back(a.points[i].point);
    c.c1.push_back(a.points[i].covariance);
    c.p2.push_back(b.points[i].point);
    c.c2.push_back(b.points[i].covariance);
  }
  return c;
}

void BM_EstimateStereoMotion(benchmark::State& state) {
  const Correspondences c = Triangulated(MakeStep(static_cast<int>(state.range(0)), 0.2, 2));
  const StereoMotionOptions options;
  int inliers = 0, ransac = 0, refinement = 0;
  for (auto _ : state) {
    const StereoMotionResult r = EstimateStereoMotion(c.p1, c.c1, c.p2, c.c2, options);
    if (!r.success) state.SkipWithError(r.failure_reason.c_str());
    inliers = r.inliers;
    ransac = r.ransac_iterations;
    refinement = r.refinement_iterations;
    benchmark::DoNotOptimize(r.cam1_from_cam2.translation.data());
  }
  state.counters["correspondences"] = static_cast<double>(c.p1.size());
  state.counters["inliers"] = inliers;
  state.counters["ransac_iterations"] = ransac;
  state.counters["ml_iterations"] = refinement;
}
BENCHMARK(BM_EstimateStereoMotion)->Arg(400)->Unit(benchmark::kMillisecond);

// The parts: RANSAC alone (with local optimisation) and the ML refinement
// alone from the truth over the true inliers.
void BM_RansacRigidMotion(benchmark::State& state) {
  const Correspondences c = Triangulated(MakeStep(static_cast<int>(state.range(0)), 0.2, 2));
  const RansacOptions options;
  for (auto _ : state) {
    const RansacReport r = RansacRigidMotion(c.p1, c.c1, c.p2, c.c2, options);
    benchmark::DoNotOptimize(r.num_inliers);
  }
}
BENCHMARK(BM_RansacRigidMotion)->Arg(400)->Unit(benchmark::kMillisecond);

void BM_RefineMotionMaximumLikelihood(benchmark::State& state) {
  const Correspondences c = Triangulated(MakeStep(static_cast<int>(state.range(0)), 0.0, 3));
  const MlRefinementOptions options;
  for (auto _ : state) {
    const MlRefinementReport r = RefineMotionMaximumLikelihood(c.p1, c.c1, c.p2, c.c2, {}, kStep, options);
    benchmark::DoNotOptimize(r.final_cost);
  }
}
BENCHMARK(BM_RefineMotionMaximumLikelihood)->Arg(320)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace traverse

BENCHMARK_MAIN();
