// Named simulator presets (`traverse simulate --scenario NAME`): the terrain,
// the rover's path and speed, its cameras, sensors and illumination, and the
// optional GPR and orbital products — everything a simulated traverse is
// made of, in one value that simulate.h turns into a dataset folder.
//
//   Scenario s = MakeScenario("lake-orbiter-transect", {.seed = 3});
//   SimulationSummary summary = Simulate(s, "runs/lake", {});
//
// Presets (docs/simulate.md):
//   tiny                   a few metres over polygon terrain, small images: for tests
//   lake-orbiter-transect  60 m straight over polygon terrain, a stereo pair every 0.18 m
//   lake-orbiter-rough     the same transect on TerrainRelief::kRough: a stress case
//   lake-orbiter-boulders  the same transect among large sharp rocks (RockField::kBoulders)
//   mock-rover             357 m mixed path (straights, arcs, waypoints), a pair every 0.25 m
//   flat-straight          4 m straight on flat paved ground, side camera, a frame every 1.5 cm
//   flat-arc               a 90° arc of 2.5 m radius on flat ground, side camera, every 1.5 cm
//   target-approach        a rock designated 10 m ahead, rough terrain, 25 cm steps,
//                          heading changes up to 10°, mast cameras aimed at the target
//                          from the rover's dead-reckoned estimate
#pragma once

#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "traverse/io/dataset.h"
#include "traverse/sim/gpr_sim.h"
#include "traverse/sim/motion.h"
#include "traverse/sim/orbital.h"
#include "traverse/sim/placed_rocks.h"
#include "traverse/sim/render.h"
#include "traverse/sim/sensors.h"
#include "traverse/sim/terrain.h"
#include "traverse/util/options.h"

namespace traverse::sim {

// A camera of the simulated rover (dataset.json's cameras entry).
struct CameraSpec {
  std::string name;
  PinholeCamera intrinsics{1.0, 1.0, 0.0, 0.0, 1, 1};
  Rigid3d rover_from_camera;  // body cameras
  bool on_mast = false;       // mast cameras: head_from_camera instead
  Rigid3d head_from_camera;
};

// Settings a user may override on the command line for any preset.
struct ScenarioOverrides {
  uint64_t seed = 1;
  // Image size "640x480" or "1280x960" (the stereo rig); empty: the preset's.
  std::string resolution;
  // Limit the number of frames (0: all), e.g. for quick looks.
  int max_frames = 0;
  // NaN below: not given, the preset's value. A value given is checked
  // (never silently replaced), and given for a scenario it does not apply
  // to is an error.
  // flat-arc: turn angle [deg] (45..280) and radius [m] (0.5..8); flat-*:
  // rover speed [m/s] (0..5] and camera rate [Hz] (0..1000] instead of a
  // frame every 1.5 cm.
  double arc_deg = std::numeric_limits<double>::quiet_NaN();
  double arc_radius_m = std::numeric_limits<double>::quiet_NaN();
  double speed_mps = std::numeric_limits<double>::quiet_NaN();
  double frame_rate_hz = std::numeric_limits<double>::quiet_NaN();
  // Relative amplitude of the per-frame global illumination change (clouds
  // passing), e.g. 0.3 for ±30 %, in [0, 0.9).
  double illumination_change = std::numeric_limits<double>::quiet_NaN();
  // Polygon terrain presets (terrain.h) instead of the scenario's own:
  // relief "gentle" or "rough", rocks "pebbles" or "boulders"; empty keeps
  // the preset's.
  std::string relief;
  std::string rocks;

  // Binds --seed, --frames, --resolution, --arc-deg, --arc-radius, --speed,
  // --fps, --illumination-change, --relief and --rocks.
  void Bind(OptionsBinder& b);
  // Throws OptionError("ScenarioOverrides", field, expectation) for a value
  // out of range (MakeScenario calls it; the preset-specific checks there
  // throw the same).
  void Check() const;
};

inline const EnumNames<TerrainRelief> kTerrainReliefNames = {{"gentle", TerrainRelief::kGentle},
                                                              {"rough", TerrainRelief::kRough}};
inline const EnumNames<RockField> kRockFieldNames = {{"pebbles", RockField::kPebbles},
                                                     {"boulders", RockField::kBoulders}};

// The rover's onboard estimate of its own pose, from which a mast-target
// scenario aims the mast head at the designated point (simulate.h,
// OnboardEstimate): the truth at the first frame (designation), then dead
// reckoning from frame to frame. Each step is the true relative motion with
// its translation scaled by the over-estimate the wheels make of it under
// slip (commanded wheel travel / actual ground travel over the step, the
// quantity wheels.csv integrates), and with a seeded heading error turning
// the estimate about the site vertical, as a gyro's would. Pitch and roll
// stay the truth (the IMU sees gravity).
struct OnboardEstimateOptions {
  // Standard deviation of the heading error added at each step [rad], >= 0
  // (independent per step, so the heading error is a random walk). 0.1° a
  // step: the gyro's angle random walk over a ~12 s step (0.03°) plus what
  // is left of its bias after it is re-estimated at every stop and a 0.5 %
  // scale-factor error on turns of up to 10°.
  double heading_noise_rad_per_step = 0.1 * std::numbers::pi / 180.0;
  uint64_t seed = 0;
  // Throws OptionError("OnboardEstimateOptions", field, expectation).
  void Check() const;
};

struct Scenario {
  std::string name;
  std::string description;
  uint64_t seed = 1;

  TerrainOptions terrain;
  std::vector<PlacedRock> placed_rocks;  // e.g. the designated target
  Path path;
  MotionOptions motion;

  std::vector<CameraSpec> cameras;
  std::optional<StereoPairing> stereo;
  std::optional<MastConfig> mast;
  // The top of placed_rocks[i] is designated in the first frame and the mast
  // head is aimed at it in every frame from the rover's onboard estimate of
  // its pose (target-approach; the target drifts off the image centre as
  // that estimate drifts), and frames are taken at every stop of the rover.
  std::optional<size_t> mast_target_rock;
  OnboardEstimateOptions onboard;
  // Frames every `frame_spacing_m` of travel, or at `frame_rate_hz` when > 0.
  double frame_spacing_m = 0.18;
  double frame_rate_hz = 0.0;
  int max_frames = 0;

  Lighting lighting;
  RenderOptions render;  // noise, supersampling; exposure is fixed per scenario
  // Per-frame illumination gain 1 + a·n(t), n a smooth seeded signal in
  // [-1, 1] (passing clouds), and a matching offset of up to 5a DN.
  double illumination_change = 0.0;

  ImuOptions imu;
  WheelOptions wheels;
  bool with_gpr = false;
  SubsurfaceOptions subsurface;
  GprSimOptions gpr;
  bool with_orbital = false;
  OrbitalOptions orbital;

  // Throws Error naming the field for an inconsistent scenario.
  void Check() const;
};

std::vector<std::string> ScenarioNames();
// Throws Error("--scenario", "", "one of ...") for an unknown name.
Scenario MakeScenario(const std::string& name, const ScenarioOverrides& overrides = {});

// The stereo rig of the Devon Island field data (Bumblebee XB3-like): 24 cm
// baseline, 70° horizontal field of view, ~1 m above the ground, 20° down.
std::vector<CameraSpec> DevonStereoRig(int width, int height);
// The side-looking monocular camera of the flat-ground experiments: 0.77 m
// above the ground, looking to the rover's right and 37° down, 43° field of
// view, 640×480.
CameraSpec SideLookingCamera();

}  // namespace traverse::sim
