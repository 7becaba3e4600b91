#include "traverse/sim/gpr_sim.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <numbers>
#include <string>
#include <vector>

#include "test_support.h"
#include "traverse/io/gpr_dt1.h"
#include "traverse/sim/surface.h"
#include "traverse/util/error.h"

namespace traverse::sim {
namespace {

using ::testing::HasSubstr;
using testing::ErrorMessage;

// A straight drive along +x at y = 0 from x0 to x1 at 0.1 m/s, one pose per
// 0.5 m, rover level and heading +x.
Trajectory StraightDrive(double x0, double x1) {
  Trajectory t;
  const int n = static_cast<int>(std::round((x1 - x0) / 0.5));
  for (int i = 0; i <= n; ++i) {
    const double x = x0 + (x1 - x0) * i / n;
    t.Add(10.0 + (x - x0) / 0.1, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(x, 0.0, 0.0)));
  }
  return t;
}

Bounds2d Area() { return {-30.0, 90.0, -30.0, 30.0}; }

// A plane with one trough across the path at x = 5 (for the wedge test).
class OneTroughSurface : public PlaneSurface {
 public:
  OneTroughSurface() : PlaneSurface(Area()) {}
  std::vector<TroughSegment> Troughs() const override {
    return {{Eigen::Vector2d(5.0, -4.0), Eigen::Vector2d(5.0, 4.0), 0.3, 1.2}};
  }
};

// Gently rolling ground with a polygon network of troughs every 12 m, for
// the realistic cases (timing, determinism).
class PolygonSurface : public Surface {
 public:
  Bounds2d bounds() const override { return Area(); }
  double Height(double x, double y) const override { return SmoothHeight(x, y); }
  double SmoothHeight(double x, double y) const override {
    return 0.3 * std::sin(0.21 * x + 0.4) * std::cos(0.17 * y) + 0.01 * x;
  }
  Eigen::Vector2d SmoothGradient(double x, double y) const override {
    return {0.3 * 0.21 * std::cos(0.21 * x + 0.4) * std::cos(0.17 * y) + 0.01,
            -0.3 * 0.17 * std::sin(0.21 * x + 0.4) * std::sin(0.17 * y)};
  }
  double Albedo(double, double) const override { return 0.3; }
  std::vector<TroughSegment> Troughs() const override {
    std::vector<TroughSegment> t;
    for (double x = -24.0; x <= 84.0; x += 12.0) {
      for (double y = -24.0; y < 24.0; y += 12.0) {
        t.push_back({Eigen::Vector2d(x + 0.7, y), Eigen::Vector2d(x - 0.4, y + 12.0), 0.25, 1.0 + 0.05 * (x + 24) / 12});
        t.push_back({Eigen::Vector2d(x - 0.4, y + 12.0), Eigen::Vector2d(x + 12.7, y + 12.3), 0.25, 1.4});
      }
    }
    return t;
  }
};

// No table contrast, no wedges, no random points: only what a test adds.
SubsurfaceOptions EmptySubsurface() {
  SubsurfaceOptions o;
  o.permafrost_velocity_m_per_ns = o.active_layer_velocity_m_per_ns;  // R = 0 at the table
  o.ice_wedges = false;
  o.point_density_per_m3 = 0.0;
  return o;
}

// Noise-free float output with no direct wave: only the reflectors.
GprSimOptions CleanOptions() {
  GprSimOptions o;
  o.noise_rms = 0.0;
  o.direct_wave_amplitude = 0.0;
  o.sample_format = Dt1SampleFormat::kFloat32;
  return o;
}

// Time [ns] and value of the largest sign × sample within [t0, t1], refined
// by a parabola through the peak and its neighbours.
struct Peak {
  double time_ns = 0.0;
  double value = 0.0;
};
Peak FindPeak(const GprTrace& trace, const GprSimOptions& o, double t0, double t1, double sign = 1.0) {
  const int lo = std::max(1, static_cast<int>(std::floor(t0 / o.sample_interval_ns)) + o.time_zero_sample);
  const int hi = std::min(static_cast<int>(trace.samples.size()) - 2,
                          static_cast<int>(std::ceil(t1 / o.sample_interval_ns)) + o.time_zero_sample);
  int best = lo;
  for (int i = lo; i <= hi; ++i) {
    if (sign * trace.samples[i] > sign * trace.samples[best]) best = i;
  }
  const double ym = sign * trace.samples[best - 1], y0 = sign * trace.samples[best], yp = sign * trace.samples[best + 1];
  const double denom = ym - 2.0 * y0 + yp;
  const double offset = denom < 0.0 ? 0.5 * (ym - yp) / denom : 0.0;
  return {(best + offset - o.time_zero_sample) * o.sample_interval_ns, sign * (y0 - 0.25 * (ym - yp) * offset)};
}
double PeakTimeNs(const GprTrace& trace, const GprSimOptions& o, double t0, double t1, double sign = 1.0) {
  return FindPeak(trace, o, t0, t1, sign).time_ns;
}

double MaxAbs(const std::vector<double>& v, const GprSimOptions& o, double t0, double t1) {
  double m = 0.0;
  for (size_t i = 0; i < v.size(); ++i) {
    const double t = (static_cast<double>(i) - o.time_zero_sample) * o.sample_interval_ns;
    if (t >= t0 && t <= t1) m = std::max(m, std::abs(v[i]));
  }
  return m;
}

// ---------------------------------------------------------------------------
// Triggering.

TEST(GprTriggerTest, StraightPathSpacingIsExact) {
  // Uneven pose times: the rover speeds up and slows down.
  Trajectory path;
  const double times[] = {0.0, 3.0, 3.5, 9.0, 9.2, 20.0};
  const double xs[] = {0.0, 1.0, 1.13, 4.0, 4.1, 10.0};
  for (int i = 0; i < 6; ++i) path.Add(times[i], Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(xs[i], 2.0, 0.5)));
  Rigid3d rover_from_antenna(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.4, 0.1, -0.3));
  const std::vector<GprTrigger> g = TriggerGprTraces(path, rover_from_antenna, 0.05);
  ASSERT_EQ(g.size(), 201u);  // 0, 0.05, ..., 10.00 m
  for (size_t k = 0; k < g.size(); ++k) {
    EXPECT_EQ(g[k].trace, static_cast<int64_t>(k + 1));
    EXPECT_DOUBLE_EQ(g[k].distance_m, 0.05 * static_cast<double>(k));
    EXPECT_NEAR(g[k].antenna_in_site.x(), -0.4 + 0.05 * static_cast<double>(k), 1e-9);
    EXPECT_NEAR(g[k].antenna_in_site.y(), 2.1, 1e-12);
    EXPECT_NEAR(g[k].antenna_in_site.z(), 0.2, 1e-12);
    EXPECT_TRUE(g[k].boresight_in_site.isApprox(-Eigen::Vector3d::UnitZ()));
    if (k > 0) {
      EXPECT_NEAR((g[k].antenna_in_site - g[k - 1].antenna_in_site).norm(), 0.05, 1e-9) << k;
      EXPECT_GT(g[k].t, g[k - 1].t);
    }
    // The time is where the trajectory puts the antenna there.
    const Rigid3d pose = *path.Interpolate(g[k].t) * rover_from_antenna;
    EXPECT_NEAR((pose.translation - g[k].antenna_in_site).norm(), 0.0, 1e-12);
  }
  EXPECT_NEAR(g[20].t, 3.0, 1e-9);  // x = 1 m is reached at the second pose
}

TEST(GprTriggerTest, TurningInPlaceFiresAlongTheAntennaArc) {
  // The rover turns 90° on the spot, pauses, then turns back: an antenna 1 m
  // ahead of the centre travels two quarter circles (π/2 m each).
  Trajectory path;
  const Eigen::Vector3d p(3.0, 4.0, 0.0);
  const Eigen::Quaterniond yaw0 = Eigen::Quaterniond::Identity();
  const Eigen::Quaterniond yaw90(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ()));
  path.Add(0.0, Rigid3d(yaw0, p));
  path.Add(10.0, Rigid3d(yaw90, p));
  path.Add(20.0, Rigid3d(yaw90, p));  // pause: nothing fires
  path.Add(30.0, Rigid3d(yaw0, p));
  const Rigid3d lever(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1.0, 0.0, 0.0));
  const std::vector<GprTrigger> g = TriggerGprTraces(path, lever, 0.05);
  ASSERT_EQ(g.size(), static_cast<size_t>(std::floor(std::numbers::pi / 0.05)) + 1);  // 0 .. 3.10 m of arc
  for (size_t k = 0; k < g.size(); ++k) {
    // Trace k fires 0.05 k m of arc along: at that angle on the way out, and
    // at π - that angle on the way back.
    const double s = 0.05 * static_cast<double>(k);
    const double angle = s <= std::numbers::pi / 2 ? s : std::numbers::pi - s;
    EXPECT_NEAR((g[k].antenna_in_site - (p + Eigen::Vector3d(std::cos(angle), std::sin(angle), 0.0))).norm(), 0.0, 5e-6)
        << k;
    EXPECT_TRUE(g[k].t < 10.0 + 1e-9 || g[k].t > 20.0 - 1e-9) << "fired during the pause at t = " << g[k].t;
  }
}

// ---------------------------------------------------------------------------
// Physics with closed-form answers.

TEST(GprSimTest, PointReflectorGivesTheHyperbola) {
  const PlaneSurface ground(Area());
  const Trajectory path = StraightDrive(0.0, 10.0);
  GprSimOptions o = CleanOptions();
  const std::vector<GprTrigger> triggers = TriggerGprTraces(path, o.rover_from_antenna, o.trace_spacing_m);
  const SubsurfaceOptions so = EmptySubsurface();
  SubsurfaceModel model(ground, so, SubsurfaceRegion(triggers, so, o));
  const double d = 1.0, x0 = 5.02, v = so.active_layer_velocity_m_per_ns;
  model.AddPointReflector({Eigen::Vector3d(x0, 0.0, -d), 0.1, 0.5});
  const GprSimResult r = SimulateGpr(ground, model, triggers, o);
  ASSERT_EQ(r.line.num_traces(), 201);
  const double one_sample = o.sample_interval_ns;

  // The apex: nearest approach at x = 5.00 m (trace 101), t = 2 d / v.
  int apex = 0;
  double earliest = 1e9;
  std::vector<double> picks(201);
  for (int k = 0; k < 201; ++k) {
    const double x = 0.05 * k;
    const double expected = 2.0 * std::hypot(d, x - x0) / v;
    if (std::abs(x - x0) > 1.6) continue;  // inside the aperture (60°: ±1.73 m)
    picks[k] = PeakTimeNs(r.line.traces[k], o, expected - 3.0, expected + 3.0);
    if (picks[k] < earliest) {
      earliest = picks[k];
      apex = k;
    }
  }
  EXPECT_EQ(apex, 100);
  EXPECT_NEAR(picks[100], 2.0 * d / v, one_sample);
  // The flanks follow t(x) = 2 sqrt(d² + (x - x0)²) / v.
  for (const int k : {75, 80, 90, 110, 120, 130}) {
    const double x = 0.05 * k;
    EXPECT_NEAR(picks[k], 2.0 * std::hypot(d, x - x0) / v, one_sample) << "x = " << x;
  }
  // Geometric optics of the sphere and the attenuation fix the amplitude.
  const double r_apex = std::hypot(d, 0.02);
  const double expected_peak = 0.5 * 0.1 / (2.0 * r_apex * r_apex) * std::exp(-2.0 * o.attenuation_np_per_m * r_apex) *
                               std::pow(d / r_apex, 2) * o.counts_per_unit;
  EXPECT_NEAR(FindPeak(r.line.traces[100], o, 14.0, 20.0).value, expected_peak, 0.01 * expected_peak);
  // The truth names the apex.
  const nlohmann::json& p = r.truth["point_reflectors"][0];
  EXPECT_EQ(p["apex"]["trace"], 101);
  EXPECT_NEAR(p["apex"]["time_ns"].get<double>(), 2.0 * r_apex / v, 1e-9);
  EXPECT_NEAR(p["apex"]["offset_m"].get<double>(), 0.02, 1e-9);
  EXPECT_NEAR(p["depth_m"].get<double>(), d, 1e-12);
}

TEST(GprSimTest, FlatTableGivesAHorizontalReflection) {
  const PlaneSurface ground(Area(), 1.5);  // the plane z = 1.5
  const std::vector<GprTrigger> triggers =
      TriggerGprTraces(StraightDrive(0.0, 10.0), Rigid3d(), CleanOptions().trace_spacing_m);
  SubsurfaceOptions so = EmptySubsurface();
  so.active_layer_depth_m = 0.8;
  so.active_layer_depth_variation_m = 0.0;
  so.permafrost_velocity_m_per_ns = 0.14;
  const SubsurfaceModel model(ground, so, SubsurfaceRegion(triggers, so, CleanOptions()));
  EXPECT_NEAR(model.TableHeight(3.0, 1.0), 0.7, 1e-12);
  const double v = so.active_layer_velocity_m_per_ns, d = 0.8;
  const double reflection = (0.14 - 0.12) / (0.14 + 0.12);
  // The Kirchhoff sum over the facets reproduces the image source, R / (2 d)
  // at t = 2 d / v: to 1.5 % with an isotropic antenna and no loss; with the
  // default pattern and attenuation (weighted facet by facet) to 8 %, the
  // O(1 / (k d)) Fresnel-zone effect of weighting across the zone.
  for (const bool ideal : {true, false}) {
    GprSimOptions o = CleanOptions();
    if (ideal) {
      o.directivity_exponent = 0.0;
      o.attenuation_np_per_m = 0.0;
    }
    const GprSimResult r = SimulateGpr(ground, model, triggers, o);
    const double expected_peak = reflection / (2.0 * d) * std::exp(-2.0 * o.attenuation_np_per_m * d) * o.counts_per_unit;
    for (int k = 0; k < r.line.num_traces(); k += 10) {
      const GprTrace& trace = r.line.traces[static_cast<size_t>(k)];
      const Peak peak = FindPeak(trace, o, 8.0, 20.0);
      EXPECT_NEAR(peak.time_ns, 2.0 * d / v, (ideal ? 0.1 : 0.5) * o.sample_interval_ns) << k;
      EXPECT_NEAR(peak.value, expected_peak, (ideal ? 0.015 : 0.08) * expected_peak) << k << " ideal " << ideal;
      EXPECT_NEAR(r.truth["traces"][k]["time_ns"].get<double>(), 2.0 * d / v, 1e-9);
    }
  }
}

TEST(GprSimTest, IceWedgeUnderATroughAtTheExpectedTimes) {
  const OneTroughSurface ground;
  GprSimOptions o = CleanOptions();
  const std::vector<GprTrigger> triggers = TriggerGprTraces(StraightDrive(0.0, 10.0), o.rover_from_antenna, o.trace_spacing_m);
  SubsurfaceOptions so = EmptySubsurface();
  so.permafrost_velocity_m_per_ns = 0.14;
  so.active_layer_depth_m = 0.6;
  so.active_layer_depth_variation_m = 0.0;
  so.ice_wedges = true;
  so.wedge_height_min_m = so.wedge_height_max_m = 2.0;
  const Bounds2d region = SubsurfaceRegion(triggers, so, o);
  const SubsurfaceModel with(ground, so, region);
  ASSERT_EQ(with.ice_wedges().size(), 1u);
  SubsurfaceOptions no_wedges = so;
  no_wedges.ice_wedges = false;
  const SubsurfaceModel without(ground, no_wedges, region);
  const GprSimResult a = SimulateGpr(ground, with, triggers, o);
  const GprSimResult b = SimulateGpr(ground, without, triggers, o);

  const double v1 = 0.12, v_ice = 0.168;
  const double top_time = 2.0 * 0.6 / v1;                      // 10 ns
  const double edge_time = 2.0 * std::hypot(0.6, 0.6) / v1;    // the shoulders, 0.6 m to each side
  const double tip_time = 2.0 * (0.6 / v1 + 2.0 / v_ice);      // straight down through the ice
  const nlohmann::json& crossing = a.truth["ice_wedges"][0]["crossings"][0];
  EXPECT_EQ(crossing["trace"], 101);
  EXPECT_NEAR(crossing["distance_m"].get<double>(), 5.0, 1e-9);
  EXPECT_NEAR(crossing["top_time_ns"].get<double>(), top_time, 1e-9);
  EXPECT_NEAR(crossing["edge_times_ns"][0].get<double>(), edge_time, 1e-9);
  EXPECT_NEAR(crossing["edge_times_ns"][1].get<double>(), edge_time, 1e-9);
  EXPECT_NEAR(crossing["tip_time_ns"].get<double>(), tip_time, 1e-9);

  // What the wedge adds: the difference of the sections with and without it.
  auto difference = [&](int k) {
    std::vector<double> diff;
    for (size_t s = 0; s < a.line.traces[k].samples.size(); ++s) {
      diff.push_back(a.line.traces[k].samples[s] - b.line.traces[k].samples[s]);
    }
    return diff;
  };
  auto strongest = [&](const std::vector<double>& v, double t0, double t1) {
    double best_t = 0.0, best = 0.0;
    for (size_t s = 0; s < v.size(); ++s) {
      const double t = (static_cast<double>(s) - o.time_zero_sample) * o.sample_interval_ns;
      if (t >= t0 && t <= t1 && std::abs(v[s]) > best) {
        best = std::abs(v[s]);
        best_t = t;
      }
    }
    return best_t;
  };
  const std::vector<double> above = difference(100);
  // The ice top reflects more strongly than the permafrost table (R 0.167 vs
  // 0.077): more than half the image-source difference R / (2 d).
  const double image_difference = o.counts_per_unit * (with.WedgeTopReflection() - with.TableReflection()) / 1.2 *
                                  std::exp(-2.0 * o.attenuation_np_per_m * 0.6);
  EXPECT_GT(MaxAbs(above, o, top_time - 1.0, top_time + 1.0), 0.5 * image_difference);
  // The shoulders diffract: the strongest added energy past the top's
  // wavelet is at their time, within a quarter period.
  EXPECT_NEAR(strongest(above, top_time + 3.0, 30.0), edge_time, 1.0);
  // The tip diffracts, weakly (a sharp wedge of small angle), at its
  // straight-ray time through the ice; beyond it nothing.
  const double at_tip = MaxAbs(above, o, tip_time - 2.0, tip_time + 2.0);
  EXPECT_NEAR(strongest(above, edge_time + 8.0, 95.0), tip_time, 1.0);
  EXPECT_GT(at_tip, 10.0 * MaxAbs(above, o, tip_time + 8.0, 95.0));
  EXPECT_GT(at_tip, 0.5);  // counts
  // Far from the wedge (x = 0.5 m, 4.5 m away) nothing changes.
  EXPECT_LT(MaxAbs(difference(10), o, 0.0, 95.0), 1e-3 * image_difference);
  // The wedge shows in every trace within the aperture of its shoulders.
  EXPECT_GT(MaxAbs(difference(80), o, 5.0, 30.0), 0.05 * image_difference);  // 1 m away
}

// ---------------------------------------------------------------------------
// The whole simulator on a realistic scene.

struct Scene {
  PolygonSurface ground;
  SubsurfaceOptions so;
  GprSimOptions o;
  std::vector<GprTrigger> triggers;
};

Scene MakeScene(double length_m) {
  Scene s;
  s.o.seed = 7;
  s.so.seed = 7;
  Trajectory path;
  // A gentle S-curve at 0.1 m/s.
  const int n = static_cast<int>(length_m / 0.25);
  for (int i = 0; i <= n; ++i) {
    const double x = length_m * i / n;
    const double y = 1.5 * std::sin(x / 9.0);
    const double yaw = std::atan(1.5 / 9.0 * std::cos(x / 9.0));
    path.Add(2.5 * i, Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
                              Eigen::Vector3d(x, y, s.ground.SmoothHeight(x, y) + 0.3)));
  }
  s.o.rover_from_antenna = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.6, 0.0, -0.25));
  s.triggers = TriggerGprTraces(path, s.o.rover_from_antenna, s.o.trace_spacing_m);
  return s;
}

TEST(GprSimTest, DeterministicBySeedAndThreadCount) {
  Scene s = MakeScene(4.0);
  const Bounds2d region = SubsurfaceRegion(s.triggers, s.so, s.o);
  const SubsurfaceModel model(s.ground, s.so, region);
  EXPECT_FALSE(model.ice_wedges().empty());
  EXPECT_FALSE(model.point_reflectors().empty());
  const GprSimResult a = SimulateGpr(s.ground, model, s.triggers, s.o);
  const GprSimResult b = SimulateGpr(s.ground, SubsurfaceModel(s.ground, s.so, region), s.triggers, s.o);
  EXPECT_TRUE(a.line == b.line);
  EXPECT_EQ(a.truth, b.truth);
  s.o.num_threads = 2;
  EXPECT_TRUE(SimulateGpr(s.ground, model, s.triggers, s.o).line == a.line);
  s.o.num_threads = 1;
  s.o.seed = 8;  // other noise
  const GprSimResult c = SimulateGpr(s.ground, model, s.triggers, s.o);
  EXPECT_FALSE(c.line == a.line);
  SubsurfaceOptions other = s.so;
  other.seed = 8;  // other subsurface
  const SubsurfaceModel model2(s.ground, other, region);
  EXPECT_NE(model2.ToJson(), model.ToJson());
  // Each trough's wedge does not depend on the region it was built for.
  const SubsurfaceModel wider(s.ground, s.so, {region.x_min - 12, region.x_max + 12, region.y_min - 12, region.y_max + 12});
  for (const IceWedge& w : model.ice_wedges()) {
    bool found = false;
    for (const IceWedge& u : wider.ice_wedges()) found = found || (u.trough_index == w.trough_index && u.height_m == w.height_m);
    EXPECT_TRUE(found) << w.trough_index;
  }
}

TEST(GprSimTest, TableStaysWithinTheDepthRangeAndFollowsTheTopography) {
  Scene s = MakeScene(15.0);
  const SubsurfaceModel model(s.ground, s.so, SubsurfaceRegion(s.triggers, s.so, s.o));
  for (double x = 0.0; x <= 15.0; x += 0.37) {
    for (double y = -3.0; y <= 3.0; y += 0.91) {
      const double depth = model.ActiveLayerDepth(x, y);
      EXPECT_GE(depth, 0.5 - 1e-12);
      EXPECT_LE(depth, 0.9 + 1e-12);
      // A Gaussian of σ scales a plane wave of wave vector k by exp(-σ² |k|² / 2).
      const double sigma = s.so.table_smoothing_m;
      const double gain = std::exp(-0.5 * sigma * sigma * (0.21 * 0.21 + 0.17 * 0.17));
      EXPECT_NEAR(model.SmoothedSurface(x, y), 0.3 * gain * std::sin(0.21 * x + 0.4) * std::cos(0.17 * y) + 0.01 * x, 1e-3);
      // The gradient is that of the height (finite differences).
      const double h = 1e-4;
      const Eigen::Vector2d g = model.TableGradient(x, y);
      EXPECT_NEAR(g.x(), (model.TableHeight(x + h, y) - model.TableHeight(x - h, y)) / (2 * h), 1e-6);
      EXPECT_NEAR(g.y(), (model.TableHeight(x, y + h) - model.TableHeight(x, y - h)) / (2 * h), 1e-6);
    }
  }
}

TEST(GprSimTest, WritesAPulseEkkoLineAndTruth) {
  Scene s = MakeScene(4.0);
  const SubsurfaceModel model(s.ground, s.so, SubsurfaceRegion(s.triggers, s.so, s.o));
  const GprSimResult r = SimulateGpr(s.ground, model, s.triggers, s.o);
  testing::TempDir dir;
  WriteGprLine(dir / "LINE00", r.line);
  const GprLine back = ReadGprLine(dir / "LINE00.DT1");
  EXPECT_TRUE(back == r.line);
  EXPECT_EQ(back.points_per_trace, 500);
  EXPECT_EQ(back.time_zero_point, 31.0);
  EXPECT_DOUBLE_EQ(back.sample_interval_ns(), 0.2);
  EXPECT_DOUBLE_EQ(back.SampleTimeNs(30), 0.0);
  EXPECT_EQ(back.frequency_mhz, 250.0);
  ASSERT_EQ(r.stamps.size(), r.triggers.size());
  for (size_t k = 0; k < r.stamps.size(); ++k) {
    EXPECT_EQ(r.stamps[k].trace, back.traces[k].header.trace_number);
    EXPECT_NEAR(back.traces[k].header.position_m, r.triggers[k].distance_m, 1e-6);
  }
  // The direct wave saturates nothing and peaks at time zero.
  EXPECT_NEAR(PeakTimeNs(back.traces[3], s.o, -2.0, 2.0), 0.0, 0.05);
  EXPECT_NEAR(back.traces[3].samples[30], s.o.counts_per_unit, 100.0);
  // The truth has every part the docs promise.
  for (const char* key : {"format", "version", "frame", "gpr", "velocities_m_per_ns", "reflection_coefficients",
                          "permafrost_table", "traces", "ice_wedges", "point_reflectors", "region"}) {
    EXPECT_TRUE(r.truth.contains(key)) << key;
  }
  EXPECT_EQ(r.truth["traces"].size(), r.triggers.size());
  const GprConfig config = MakeGprConfig(s.o, "LINE00");
  EXPECT_EQ(config.samples_per_trace, 500);
  EXPECT_EQ(config.sample_interval_ns, 0.2);
}

TEST(GprSimTest, OptionsAreChecked) {
  GprSimOptions o;
  o.sample_interval_ns = 2.0;
  EXPECT_EQ(ErrorMessage([&] { o.Check(); }),
            "GprSimOptions: sample_interval_ns: expected an interval in (0, 1] ns (a quarter period at 250 MHz), got 2");
  o = GprSimOptions();
  o.time_window_ns = 100.1;
  EXPECT_THAT(ErrorMessage([&] { o.Check(); }), HasSubstr("time_window_ns: expected a whole number"));
  o = GprSimOptions();
  o.facet_size_m = 0.3;
  const PlaneSurface ground(Area());
  const SubsurfaceModel model(ground, EmptySubsurface(), {0, 1, 0, 1});
  EXPECT_THAT(ErrorMessage([&] { SimulateGpr(ground, model, StraightDrive(0, 1), o); }),
              HasSubstr("facet_size_m: expected at most v_min / (4 f sin(max_incidence)) = 0.1386 m"));
  SubsurfaceOptions so;
  so.active_layer_depth_variation_m = 0.8;
  EXPECT_THAT(ErrorMessage([&] { so.Check(); }), HasSubstr("SubsurfaceOptions: active_layer_depth_variation_m"));
  so = SubsurfaceOptions();
  so.ice_velocity_m_per_ns = 0.31;
  EXPECT_THAT(ErrorMessage([&] { SubsurfaceModel(ground, so, {0, 1, 0, 1}); }), HasSubstr("ice_velocity_m_per_ns"));
}

// Sanitizers make timing meaningless and a 60 m line slow (~1.5 min).
using testing::kSanitized;

// Speed is reported, not asserted (STYLE.md).
TEST(GprSimTest, SixtyMetreLineTiming) {
  if (kSanitized) GTEST_SKIP() << "timing under a sanitizer says nothing";
  Scene s = MakeScene(60.0);
  const auto start = std::chrono::steady_clock::now();
  const std::clock_t cpu_start = std::clock();
  const SubsurfaceModel model(s.ground, s.so, SubsurfaceRegion(s.triggers, s.so, s.o));
  const GprSimResult r = SimulateGpr(s.ground, model, s.triggers, s.o);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  EXPECT_GE(r.line.num_traces(), 1200);
  std::printf("[ timing ] 60 m line: %lld traces x %d samples, %zu wedges, %zu point reflectors: %.2f s wall, "
              "%.2f s CPU (1 thread)\n",
              static_cast<long long>(r.line.num_traces()), r.line.points_per_trace, model.ice_wedges().size(),
              model.point_reflectors().size(), seconds, cpu_seconds);
  RecordProperty("seconds", std::to_string(seconds));
}

}  // namespace
}  // namespace traverse::sim
