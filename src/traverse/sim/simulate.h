// Turns a Scenario into a dataset folder (DESIGN.md "Dataset folder") with
// full ground truth: rendered images, IMU and wheel data, GPR line, orbital
// products, groundtruth.tum, and truth/ files for what a dataset does not
// carry (per-frame illumination, reflectors, misregistration, where a
// designated target really is in every image).
//
//   SimulationSummary s = Simulate(MakeScenario("tiny"), "runs/tiny", {});
//   Dataset ds = ReadDataset("runs/tiny");   // reads back unchanged
#pragma once

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <utility>

#include "traverse/sim/render.h"
#include "traverse/sim/scenario.h"
#include "traverse/util/options.h"

namespace traverse::sim {

struct SimulateOptions {
  // Threads for rendering (<= 0: all cores); output bytes do not depend on it.
  int num_threads = 0;
  // Also write truth/depth/<camera>/NNNNNN.tiff: float32 z-depth per pixel [m], NaN for sky.
  bool write_depth = false;
  // Show a progress bar (terminal) or progress lines (logs).
  bool progress = true;
  // The renderer's geometry (render.h); the baked pyramid by default.
  RenderGeometry geometry = RenderGeometry::kBaked;
  // Memory for the baked pyramid's tiles [MB], >= 64; least recently used
  // tiles are evicted between frames beyond it (output bytes do not depend on it).
  int64_t bake_cache_mb = 3072;

  void Bind(OptionsBinder& b);
  // Throws OptionError("SimulateOptions", field, expectation).
  void Check() const;
};

inline const EnumNames<RenderGeometry> kRenderGeometryNames = {{"baked", RenderGeometry::kBaked},
                                                                {"exact", RenderGeometry::kExact}};

// The rover body's attitude over a trajectory (site frame, z up): pitch of
// the forward axis above the horizontal (nose up positive) and roll about it
// (left side up positive) [deg], and the largest attitude change between
// consecutive poses [deg]: the whole rotation, and the tilt alone (the angle
// between the two body z axes, which a turn about the vertical leaves
// unchanged). Zero for an empty trajectory.
struct AttitudeRange {
  double pitch_min_deg = 0.0, pitch_max_deg = 0.0;
  double roll_min_deg = 0.0, roll_max_deg = 0.0;
  double max_step_change_deg = 0.0;
  double max_step_tilt_change_deg = 0.0;
};
AttitudeRange MeasureAttitude(const Trajectory& site_from_rover);

struct SimulationSummary {
  std::string scenario;
  uint64_t seed = 0;
  int frames = 0;
  int images = 0;
  double distance_m = 0.0;
  double duration_s = 0.0;
  int imu_samples = 0;
  int wheel_samples = 0;
  int gpr_traces = 0;
  bool orbital = false;
  double render_ms_per_image = 0.0;
  std::string renderer;  // "baked" or "exact"
  AttitudeRange attitude;  // over the frames
  // Mast-target scenarios: how far the designated point's true projection
  // strays from the first mast camera's image centre over the frames
  // (frames with the point in front of the camera) [px], in how many
  // frames it projects inside that image, and the onboard estimate's
  // position error at the last frame [m].
  bool mast_target = false;
  double target_max_offset_px = 0.0;
  int target_frames_in_view = 0;
  double onboard_final_position_error_m = 0.0;
  double seconds = 0.0;
  nlohmann::json ToJson() const;
};

// The poses (site_from_rover), frame times and pointing a scenario implies,
// without rendering anything: for tests and for the online rover simulator.
struct ScenarioGeometry {
  std::vector<double> frame_times;
  Trajectory site_from_rover;           // at frame_times
  // The commanded mast angles per frame (frames.csv; 0 without a mast). A
  // mast-target scenario aims the head at target_in_site from
  // onboard_site_from_rover, not from the truth.
  std::vector<double> mast_azimuth_rad;
  std::vector<double> mast_elevation_rad;
  Rigid3d site_from_world;              // the rover at the first frame: F0
  // Mast-target scenarios only (else empty / nullopt): the aimed point
  // (on the target rock's upper face, a quarter of its height below the top,
  // known in the rover frame at frame 0; Simulate designates the surface
  // point the first left image shows at its nearest pixel), the
  // rover's onboard estimate of its pose at frame_times (OnboardEstimate),
  // and the angles that would have centred the point on the head's
  // boresight from the true pose.
  std::optional<Eigen::Vector3d> target_in_site;
  Trajectory onboard_site_from_rover;
  std::vector<double> true_mast_azimuth_rad;
  std::vector<double> true_mast_elevation_rad;
};

// The rover's onboard estimate of its pose at the frames of `site_from_rover`
// (the truth at motion's times), as OnboardEstimateOptions describes: with
// p_i, R_i the true position and attitude at frame i, k_i the wheels'
// over-estimate of step i (Motion::WheelTravelBetween forward travel with
// slip over that without, 1 / (1 − s) for a constant slip s; 1 for a step
// without travel) and n_i ~ N(0, σ²) drawn in frame order from the seed
// (n_i = 0 for a step in which the rover did not move, e.g. two frames in
// one dwell),
//   ψ_0 = 0,  ψ_i = ψ_{i−1} + n_i,
//   p̂_0 = p_0,  p̂_i = p̂_{i−1} + Rz(ψ_i) k_i (p_i − p_{i−1}),
//   R̂_i = Rz(ψ_i) R_i,
// Rz a rotation about the site vertical (so pitch and roll are the truth's).
Trajectory OnboardEstimate(const Motion& motion, const Trajectory& site_from_rover,
                           const OnboardEstimateOptions& options);

// The scene a scenario describes, built once: terrain (with placed rocks),
// the rover's motion, the frame times and camera poses. Simulate() renders
// it; tests and the online rover query it.
class SimulatedWorld {
 public:
  explicit SimulatedWorld(const Scenario& scenario);
  ~SimulatedWorld();
  const Scenario& scenario() const { return scenario_; }
  const Terrain& terrain() const { return *terrain_; }
  const Surface& surface() const { return *surface_; }
  const SurfaceWithPlacedRocks& placed_rock_surface() const { return *surface_; }
  const Motion& motion() const { return *motion_; }
  const ScenarioGeometry& geometry() const { return geometry_; }
  // Mast angles that point the head at a site point from a rover pose.
  std::pair<double, double> PointMast(const Rigid3d& site_from_rover, const Eigen::Vector3d& target_in_site) const;
  // The camera in the site frame for a rover pose and mast angles.
  Rigid3d SiteFromCamera(const CameraSpec& camera, const Rigid3d& site_from_rover, double azimuth_rad,
                         double elevation_rad) const;
  // The designated point in `camera`'s frame at frame `frame`: the true pose
  // and the commanded mast angles (mast-target scenarios; checked).
  Eigen::Vector3d TargetInCamera(const CameraSpec& camera, size_t frame) const;
  // The designation an operator would make in an image of the mast-target
  // rock (`depth`: its ground-truth depth, `camera` at `site_from_camera`):
  // the pixel deepest inside the rock's image (the middle of its visible
  // face, away from the silhouette, where a surface seen edge-on would make
  // "the designated point" ill-defined), and the surface point that pixel
  // shows (its depth back-projected; the height the exact surface's, which
  // the renderer's level of detail approximates to a millimetre or so).
  // Nothing when the rock is not in the image (or no mast target).
  struct Designation {
    Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
    Eigen::Vector3d point_in_site = Eigen::Vector3d::Zero();
  };
  std::optional<Designation> DesignateTarget(const PinholeCamera& camera, const Rigid3d& site_from_camera,
                                             const cv::Mat& depth) const;

 private:
  Scenario scenario_;
  std::unique_ptr<Terrain> terrain_;
  std::unique_ptr<SurfaceWithPlacedRocks> surface_;
  std::unique_ptr<Motion> motion_;
  ScenarioGeometry geometry_;
};

// The render settings of camera `camera_index` at frame `frame`: the
// scenario's, with the exposure fixed for the traverse (metadata
// "exposure_dn" of a simulated dataset), the frame's illumination change and
// per-camera sensor noise. Simulate() renders every image with these.
RenderOptions FrameRenderOptions(const Scenario& scenario, double exposure_dn, int64_t frame, size_t camera_index,
                                 int num_threads = 1);

// Throws Error for an invalid scenario or an unwritable folder. The folder
// is created; dataset.json is written last.
SimulationSummary Simulate(const Scenario& scenario, const std::filesystem::path& out_dir,
                           const SimulateOptions& options);

}  // namespace traverse::sim
