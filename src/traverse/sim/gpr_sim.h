// Simulated ground-penetrating radar: a periglacial (Mars-analogue)
// subsurface under a Surface, and common-offset traces synthesised along the
// rover's antenna path, written as a pulseEKKO line (io/gpr_dt1.h) with a
// ground-truth JSON of every reflector.
//
//   std::vector<GprTrigger> triggers =
//       TriggerGprTraces(site_from_rover, gpr_options.rover_from_antenna, gpr_options.trace_spacing_m);
//   SubsurfaceModel subsurface(terrain, subsurface_options,
//                              SubsurfaceRegion(triggers, subsurface_options, gpr_options));
//   GprSimResult gpr = SimulateGpr(terrain, subsurface, triggers, gpr_options);
//   WriteGprLine(dir / "gpr/LINE00", gpr.line);          // + gpr.stamps → gpr/traces.csv
//   WriteJsonFile(dir / "gpr/LINE00_truth.json", gpr.truth);
//
// The subsurface (SubsurfaceModel):
// - An active layer above the permafrost table. The table follows the
//   topography (Surface::SmoothHeight, Gaussian-smoothed further) at a depth
//   that varies slowly between active_layer_depth_m ± variation.
// - An ice wedge beneath every polygon trough (Surface::Troughs()): a prism of
//   triangular cross-section whose top, as wide as the trough, lies on the
//   permafrost table and whose faces taper to a tip line height_m below it.
// - Point reflectors (clasts) scattered through the volume.
// - Three media, each of constant EM velocity: active layer, permafrost, ice.
//   Normal-incidence reflection coefficients follow from the velocities,
//   R = (v2 - v1) / (v2 + v1) (electric field, non-magnetic media).
//
// The trace model (SimulateGpr), zero offset, antenna on the ground:
// - The antenna sits on Surface::SmoothHeight below the rover_from_antenna
//   point (a ground-coupled antenna); its -z axis is the boresight.
// - Straight rays; along a ray the two-way time sums the lengths in each
//   medium over its velocity (no refraction). The permafrost table is taken
//   as locally planar (its tangent plane under the antenna) to split a ray
//   into active-layer and permafrost parts; the ice part is the exact
//   intersection of the ray with the wedge prisms (for a facet of a wedge
//   face, with its own wedge).
// - Interfaces (the permafrost table with the wedge tops, and the wedge faces)
//   are cut into facets of facet_size_m and summed in the Kirchhoff
//   (tangent-plane) approximation for coincident source and receiver: a facet
//   of area dA and reflection coefficient R at range r, the ray at angle φ to
//   its normal, contributes
//       R cos φ dA / (2π r²) · [ẇ(t - τ) / v + w(t - τ) / r],
//   τ the two-way time, v = 2r / τ, ẇ the time derivative of the wavelet w.
//   Over a whole plane at depth d the integrand is an exact derivative in r
//   and sums to the image source R / (2d) · w(t - 2d/v); at wedge edges and
//   tips it gives their diffraction hyperbolae. The sign of R follows the
//   side of a wedge face the ray arrives from.
// - Point reflectors are points: travel time to the point; strength from
//   geometric optics of a small sphere of radius a, R a / (2 r²).
// - Every arrival is further weighted by the attenuation exp(-2 α r), the
//   two-way antenna pattern cos^(2n) θ (θ from the boresight), a (1 - R²)
//   transmission loss through the permafrost table (or the wedge top) for
//   anything below it, and a C¹ taper (smoothstep in cos θ) from 70 % of
//   max_incidence_deg to zero at it: the aperture. Weighting facet by facet,
//   attenuation and pattern act across the Fresnel zone, so a plane's
//   reflection departs from R / (2d) D(0)² exp(-2αd) by O(1 / (k d)) (6 % for
//   the defaults at 0.8 m).
// - The wavelet w is a Ricker of peak frequency antenna_frequency_mhz,
//   zero-phase, so an arrival's peak sits at its travel time. The direct
//   (air/ground) wave is a wavelet at t = 0 (sample time_zero_sample); white
//   Gaussian noise is added, seeded per trace.
// - Not modelled: antenna offset and height, refraction and ray bending,
//   dispersion, multiples, surface clutter, system ringing.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "traverse/geometry/trajectory.h"
#include "traverse/io/dataset.h"
#include "traverse/io/gpr_dt1.h"
#include "traverse/sim/surface.h"

namespace traverse::sim {

struct SubsurfaceOptions {
  // --- Permafrost table (base of the active layer) ---
  // Mean depth of the table below the smoothed surface [m] (> 0).
  double active_layer_depth_m = 0.7;
  // Amplitude of its slow variation [m] (>= 0, < active_layer_depth_m): the
  // depth stays within mean ± variation (0.5-0.9 m by default).
  double active_layer_depth_variation_m = 0.2;
  // Shortest wavelength of that variation [m] (> 0); it is a sum of four
  // seeded plane waves of 1×, 1.7×, 2.9× and 4.6× this wavelength.
  double active_layer_depth_wavelength_m = 15.0;
  // Gaussian σ [m] applied to Surface::SmoothHeight before the depth is
  // subtracted (>= 0; 0: the table follows SmoothHeight exactly).
  double table_smoothing_m = 1.0;
  // Spacing of the grid on which the smoothed surface is sampled [m] (> 0);
  // values between nodes are Catmull-Rom interpolated (C¹). Coarsened if the
  // region would need more than 16 M nodes.
  double table_grid_m = 0.25;

  // --- EM velocities [m/ns] (each in (0, 0.2998]) ---
  // Dry, ice-poor regolith (ε ≈ 6.2).
  double active_layer_velocity_m_per_ns = 0.12;
  // Ice-cemented regolith below the table (ε ≈ 4.6).
  double permafrost_velocity_m_per_ns = 0.14;
  // Wedge ice (ε ≈ 3.2, close to pure ice's 3.15).
  double ice_velocity_m_per_ns = 0.168;

  // --- Ice wedges, one per Surface::Troughs() segment ---
  bool ice_wedges = true;
  // Vertical extent from the wedge top (on the table) to its tip [m],
  // uniform in [min, max] per wedge (0 < min <= max).
  double wedge_height_min_m = 1.0;
  double wedge_height_max_m = 3.0;
  // Top width as a multiple of the trough width (> 0).
  double wedge_width_factor = 1.0;

  // --- Point reflectors ---
  // Expected number per m³ of the region × depth range (>= 0); the count is
  // the rounded expectation.
  double point_density_per_m3 = 0.02;
  // Depth of the points below Surface::SmoothHeight [m] (0 <= min <= max).
  double point_depth_min_m = 0.2;
  double point_depth_max_m = 3.0;
  // Equivalent sphere radius [m] (0 < min <= max) and normal-incidence
  // reflection coefficient (in [-1, 1], min <= max), each uniform. Clasts of
  // rock are slower than the regolith: negative R.
  double point_radius_min_m = 0.05;
  double point_radius_max_m = 0.25;
  double point_reflection_min = -0.4;
  double point_reflection_max = -0.1;

  uint64_t seed = 0;

  // Throws Error("SubsurfaceOptions", field, expectation) for a value out of range.
  void Check() const;
};

// A point reflector (site frame).
struct PointReflector {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double radius_m = 0.1;                // sets the strength only (see above)
  double reflection_coefficient = -0.2;
};

// An ice wedge beneath the trough centre line a-b: its top (width
// top_width_m) lies on the permafrost table, linearly from top_z_a at a to
// top_z_b at b; both faces are planar and meet in the tip line height_m below.
struct IceWedge {
  Eigen::Vector2d a = Eigen::Vector2d::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  double top_width_m = 1.0;
  double height_m = 2.0;
  double top_z_a = 0.0;
  double top_z_b = 0.0;
  int trough_index = -1;  // into Surface::Troughs(), -1 if added by hand

  double length_m() const { return (b - a).norm(); }
  // Unit vector along a→b and its left normal (horizontal).
  Eigen::Vector2d along() const { return (b - a).normalized(); }
  Eigen::Vector2d across() const { return Eigen::Vector2d(-along().y(), along().x()); }
  double TopZ(double s) const { return top_z_a + (top_z_b - top_z_a) * s; }  // s in [0, 1] from a
  // The two top edges (left, right of a→b) and the tip line, as 3D segments.
  std::pair<Eigen::Vector3d, Eigen::Vector3d> TopEdge(int side) const;  // side -1 or +1
  std::pair<Eigen::Vector3d, Eigen::Vector3d> TipLine() const;
  // Whether (x, y) lies inside the wedge's top footprint.
  bool TopContains(const Eigen::Vector2d& xy) const;
};

class SubsurfaceModel {
 public:
  // Builds the subsurface under `region` (site xy; see SubsurfaceRegion):
  // samples the smoothed surface there, places an ice wedge under every
  // trough that comes within the region (options.ice_wedges) and point
  // reflectors through it, all from options.seed. Outside the region the
  // table continues the values at its border. Calls options.Check().
  SubsurfaceModel(const Surface& surface, const SubsurfaceOptions& options, const Bounds2d& region);

  const SubsurfaceOptions& options() const { return options_; }
  const Bounds2d& region() const { return region_; }

  // Depth of the permafrost table below the smoothed surface [m].
  double ActiveLayerDepth(double x, double y) const;
  // Surface::SmoothHeight smoothed by table_smoothing_m [m].
  double SmoothedSurface(double x, double y) const;
  // Site z of the permafrost table and its gradient.
  double TableHeight(double x, double y) const;
  Eigen::Vector2d TableGradient(double x, double y) const;

  const std::vector<IceWedge>& ice_wedges() const { return wedges_; }
  const std::vector<PointReflector>& point_reflectors() const { return points_; }
  // Hand-placed reflectors, e.g. for tests with closed-form answers. The
  // wedge's top follows the table at the trough's end points.
  void AddIceWedge(const TroughSegment& trough, double height_m);
  void AddPointReflector(const PointReflector& point) { points_.push_back(point); }

  double active_velocity() const { return options_.active_layer_velocity_m_per_ns; }
  double permafrost_velocity() const { return options_.permafrost_velocity_m_per_ns; }
  double ice_velocity() const { return options_.ice_velocity_m_per_ns; }
  // Normal-incidence reflection coefficients, from above / outside.
  double TableReflection() const;     // active layer → permafrost
  double WedgeTopReflection() const;  // active layer → ice
  double WedgeFaceReflection() const; // permafrost → ice

  // The reflectors and media as JSON (the "subsurface" part of the truth).
  nlohmann::json ToJson() const;

 private:
  IceWedge MakeWedge(const TroughSegment& trough, double height_m, int index) const;

  SubsurfaceOptions options_;
  Bounds2d region_;
  // Smoothed surface on a grid: node (i, j) at (x0_ + i step_, y0_ + j step_).
  double x0_ = 0.0, y0_ = 0.0, step_ = 1.0;
  int nx_ = 0, ny_ = 0;
  std::vector<double> smoothed_;
  // Depth variation: sum of plane waves amplitude_k sin(k_k · p + phase_k).
  std::vector<Eigen::Vector2d> wave_vectors_;
  std::vector<double> wave_amplitudes_, wave_phases_;
  double wave_norm_ = 1.0;
  std::vector<IceWedge> wedges_;
  std::vector<PointReflector> points_;
};

struct GprSimOptions {
  // Ricker peak frequency = the antenna's nominal frequency [MHz] (> 0).
  double antenna_frequency_mhz = 250.0;
  // Sampling [ns] (> 0, at most a quarter period of the peak frequency).
  double sample_interval_ns = 0.2;
  // Recorded window [ns]: a whole number of samples (at most 65536),
  // including the time_zero_sample samples before time zero.
  double time_window_ns = 100.0;
  // 0-based sample at which t = 0 (the direct wave's peak); in [0, points).
  // The HD's TIMEZERO AT POINT is this + 1.
  int time_zero_sample = 30;
  // A trace every this many metres of antenna travel (odometer wheel) (> 0).
  double trace_spacing_m = 0.05;
  // The antenna in the rover body frame; its -z axis is the boresight.
  Rigid3d rover_from_antenna;
  // Amplitude attenuation α [Np/m of path] (>= 0), applied over the two-way
  // path: exp(-2 α r). 0.2 Np/m ≈ 1.7 dB/m, dry regolith at 250 MHz.
  double attenuation_np_per_m = 0.2;
  // One-way antenna pattern cos^n θ about the boresight (>= 0; 0: isotropic).
  double directivity_exponent = 1.0;
  // Aperture: elements more than this far off boresight are ignored, with a
  // cos² taper over the outer 30 % [degrees] (in (0, 85]).
  double max_incidence_deg = 60.0;
  // Kirchhoff facet size [m] (> 0); must avoid aliasing: at most
  // v_min / (4 f sin(max_incidence)) (0.14 m at 250 MHz, 0.12 m/ns, 60°).
  double facet_size_m = 0.05;
  // Direct (air/ground) wave amplitude at t = 0 (>= 0). Reflections have
  // amplitudes R / (2 r) in 1/m, so 1.0 here is a unit reflector 0.5 m away.
  double direct_wave_amplitude = 1.0;
  // RMS of the white Gaussian noise, same units (>= 0).
  double noise_rms = 0.001;
  // A/D counts per amplitude unit for int16 output (> 0); samples beyond
  // ±32767 counts saturate, as a receiver's A/D converter does.
  double counts_per_unit = 10000.0;
  // int16 (pulseEKKO's documented format) or float32 (no quantisation,
  // counts_per_unit still applied).
  Dt1SampleFormat sample_format = Dt1SampleFormat::kInt16;
  // The HD's date line.
  std::string date = "2000-01-01";
  uint64_t seed = 0;
  // Threads over traces (<= 0: hardware); results do not depend on it.
  int num_threads = 1;

  int points_per_trace() const;
  // Throws Error("GprSimOptions", field, expectation) for a value out of range.
  void Check() const;
};

// One trace's trigger: where and when the odometer fired.
struct GprTrigger {
  int64_t trace = 1;          // 1, 2, ...: the DT1 trace number
  double t = 0.0;             // seconds since the dataset epoch
  double distance_m = 0.0;    // antenna travel since trace 1
  Eigen::Vector3d antenna_in_site = Eigen::Vector3d::Zero();    // the lever-arm point
  Eigen::Vector3d boresight_in_site = -Eigen::Vector3d::UnitZ();  // antenna -z
};

// Fires trace 1 at the start of the path and then one trace every
// spacing_m of 3D antenna travel (the path of the rover_from_antenna point,
// interpolated as Trajectory does: slerp + linear translation), like an
// odometer wheel: pauses fire nothing, reversing counts forward. The
// distance between triggers is exact where the antenna moves in straight
// lines and within 1e-4 spacing where it turns.
std::vector<GprTrigger> TriggerGprTraces(const Trajectory& site_from_rover, const Rigid3d& rover_from_antenna,
                                         double spacing_m);

// The region a SubsurfaceModel must cover for these triggers: their
// bounding box grown by the aperture at the deepest reflector.
Bounds2d SubsurfaceRegion(const std::vector<GprTrigger>& triggers, const SubsurfaceOptions& subsurface,
                          const GprSimOptions& gpr);

struct GprSimResult {
  GprLine line;                        // for WriteGprLine; positions = distance_m
  std::vector<GprTraceStamp> stamps;   // (trace, t) for gpr/traces.csv
  std::vector<GprTrigger> triggers;
  // {"format": "traverse-gpr-truth", ...}: docs/formats/gpr.md.
  nlohmann::json truth;
};

// Synthesises one trace per trigger (see the model above). Calls
// options.Check() and throws Error if the facet size would alias.
GprSimResult SimulateGpr(const Surface& surface, const SubsurfaceModel& subsurface,
                         const std::vector<GprTrigger>& triggers, const GprSimOptions& options);
// The same, triggering along site_from_rover first.
GprSimResult SimulateGpr(const Surface& surface, const SubsurfaceModel& subsurface,
                         const Trajectory& site_from_rover, const GprSimOptions& options);

// dataset.json's "gpr" block for a simulated line.
GprConfig MakeGprConfig(const GprSimOptions& options, const std::string& line_name);

// Straight-ray one-way travel time [ns] from `antenna` (on the surface) to
// `point` in the model, as the simulator computes it.
double OneWayTimeNs(const SubsurfaceModel& subsurface, const Eigen::Vector3d& antenna, const Eigen::Vector3d& point);

// Ricker wavelet of peak frequency f: (1 - 2π²f²t²) exp(-π²f²t²), t in ns.
double Ricker(double t_ns, double frequency_mhz);

}  // namespace traverse::sim
