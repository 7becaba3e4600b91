#include "traverse/sim/scenario.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "traverse/util/error.h"

namespace traverse::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// rover_from_camera of a camera at `position` (rover frame) whose optical
// axis has azimuth `yaw` (about rover z, + left) and is tilted `down` below
// the horizontal.
Rigid3d MountedCamera(const Eigen::Vector3d& position, double yaw, double down) {
  const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                            Eigen::AngleAxisd(down, Eigen::Vector3d::UnitY()).toRotationMatrix() *
                            RoverFromForwardCameraRotation();
  return Rigid3d(r, position);
}

// Focal length in pixels for a horizontal field of view.
double FocalForFov(int width, double hfov_deg) { return 0.5 * width / std::tan(0.5 * hfov_deg * kDeg); }

PinholeCamera Centred(int width, int height, double hfov_deg) {
  const double f = FocalForFov(width, hfov_deg);
  return PinholeCamera(f, f, 0.5 * (width - 1), 0.5 * (height - 1), width, height);
}

void ParseResolution(const std::string& text, int* width, int* height) {
  if (text.empty()) return;
  const size_t x = text.find('x');
  try {
    if (x == std::string::npos) throw std::invalid_argument(text);
    *width = std::stoi(text.substr(0, x));
    *height = std::stoi(text.substr(x + 1));
  } catch (const std::exception&) {
    throw OptionError("ScenarioOverrides", "resolution", "WIDTHxHEIGHT, e.g. 640x480 or 1280x960; got '" + text + "'");
  }
  if (*width < 16 || *height < 16 || *width > 8192 || *height > 8192) {
    throw OptionError("ScenarioOverrides", "resolution", "an image size between 16 and 8192 px per side");
  }
}

// Defaults shared by the Mars-analogue scenes.
Scenario AnalogueBase(const std::string& name, const ScenarioOverrides& o) {
  Scenario s;
  s.name = name;
  s.seed = o.seed;
  s.terrain.kind = TerrainKind::kPolygons;
  s.terrain.seed = o.seed;
  s.lighting.sun_direction = Lighting::SunDirection(150.0 * kDeg, 35.0 * kDeg);
  s.render.seed = o.seed;
  s.illumination_change = 0.03;  // small auto-exposure / haze flicker
  s.imu.seed = o.seed + 101;
  s.imu.gravity_mps2 = kEarthGravity;  // an Earth analogue site, like Devon Island
  s.imu.rover_from_imu = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.0, 0.0, 0.5));
  s.wheels.seed = o.seed + 202;
  s.wheels.wheel_radius_m = 0.125;
  s.wheels.track_width_m = 0.6;
  s.motion.speed.cruise_speed_mps = 0.3;
  s.motion.speed.max_accel_mps2 = 0.2;
  s.motion.speed.start_dwell_s = 1.0;
  s.motion.speed.end_dwell_s = 1.0;
  s.motion.slip.base_slip = 0.02;
  s.motion.slip.uphill_slip_per_rad = 0.6;
  // A six-wheel rocker-bogie, 0.8 m wheelbase on the wheel track; its body
  // rides at the ground averaged over its footprint.
  s.motion.suspension.kind = SuspensionKind::kRockerBogie;
  s.motion.suspension.footprint_radius_m = 0.5;
  s.motion.suspension.wheelbase_m = 0.8;
  s.motion.suspension.track_m = s.wheels.track_width_m;
  s.subsurface.seed = o.seed + 303;
  s.gpr.seed = o.seed + 404;
  // The antenna behind the rover, just above the ground, looking down.
  s.gpr.rover_from_antenna = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.6, 0.0, 0.05));
  s.orbital.random_seed = o.seed + 505;
  return s;
}

Path MockRoverPath() {
  // Straights, arcs with transitions and a waypoint leg, all inside the
  // default terrain (x in [-20, 400], y in [-40, 40]); 357 m in total.
  Path path(Eigen::Vector2d(0.0, 0.0), 0.0);
  path.Straight(60.0)
      .ArcWithTransitions(20.0, 40.0 * kDeg, 3.0)
      .Straight(25.0)
      .ArcWithTransitions(18.0, -80.0 * kDeg, 3.0)
      .Straight(30.0)
      .ArcWithTransitions(20.0, 40.0 * kDeg, 3.0);
  const Pose2d end = path.end();
  const Eigen::Vector2d p = end.position;
  path.Waypoints({p + Eigen::Vector2d(30.0, 8.0), p + Eigen::Vector2d(60.0, -6.0), p + Eigen::Vector2d(90.0, 4.0)},
                 WaypointOptions{8.0, 2.0});
  path.Straight(357.0 - path.Length());
  return path;
}

}  // namespace

std::vector<CameraSpec> DevonStereoRig(int width, int height) {
  CameraSpec left, right;
  left.name = "left";
  right.name = "right";
  left.intrinsics = right.intrinsics = Centred(width, height, 70.0);
  left.rover_from_camera = MountedCamera(Eigen::Vector3d(0.3, 0.12, 1.0), 0.0, 20.0 * kDeg);
  right.rover_from_camera = left.rover_from_camera * Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.24, 0, 0));
  return {left, right};
}

CameraSpec SideLookingCamera() {
  CameraSpec cam;
  cam.name = "side";
  cam.intrinsics = Centred(640, 480, 43.0);
  cam.rover_from_camera = MountedCamera(Eigen::Vector3d(0.0, -0.2, 0.77), -90.0 * kDeg, 37.0 * kDeg);
  return cam;
}

void ScenarioOverrides::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "ScenarioOverrides");
  b.Add("seed", &seed, "seed", "random seed (terrain, noise, GPR, ...)");
  b.Add("frames", &max_frames, "max_frames", "at most this many frames (0: all)");
  // The rest default to the preset's value: the help shows no number.
  b.Add("resolution", &resolution, "resolution", "stereo image size, e.g. 640x480 or 1280x960")->default_str("");
  b.Add("arc-deg", &arc_deg, "arc_deg", "flat-arc: turn angle [deg], 45..280")->default_str("");
  b.Add("arc-radius", &arc_radius_m, "arc_radius_m", "flat-arc: radius [m]")->default_str("");
  b.Add("speed", &speed_mps, "speed_mps", "flat-*: rover speed [m/s]")->default_str("");
  b.Add("fps", &frame_rate_hz, "frame_rate_hz", "flat-*: frames per second instead of a frame every 1.5 cm")
      ->default_str("");
  b.Add("illumination-change", &illumination_change, "illumination_change",
        "per-frame global illumination change, relative amplitude (0.3: +/-30 %)")
      ->default_str("");
  b.Add("relief", &relief, "relief", "polygon terrain relief: gentle (shallow troughs) or rough (stress case)")
      ->default_str("");
  b.Add("rocks", &rocks, "rocks", "polygon terrain rocks: pebbles or boulders (large, sharp, up to 1.2 m)")
      ->default_str("");
}

void ScenarioOverrides::Check() const {
  const auto given = [](double v) { return !std::isnan(v); };
  if (given(arc_deg) && !(arc_deg >= 45.0 && arc_deg <= 280.0)) {
    throw OptionError("ScenarioOverrides", "arc_deg", "a turn between 45 and 280 degrees");
  }
  if (given(arc_radius_m) && !(arc_radius_m >= 0.5 && arc_radius_m <= 8.0)) {
    throw OptionError("ScenarioOverrides", "arc_radius_m", "a radius between 0.5 and 8 m");
  }
  if (given(speed_mps) && !(speed_mps > 0.0 && speed_mps <= 5.0)) {
    throw OptionError("ScenarioOverrides", "speed_mps", "a rover speed in (0, 5] m/s");
  }
  if (given(frame_rate_hz) && !(frame_rate_hz > 0.0 && frame_rate_hz <= 1000.0)) {
    throw OptionError("ScenarioOverrides", "frame_rate_hz", "a camera rate in (0, 1000] Hz");
  }
  if (!relief.empty()) ParseEnum(relief, kTerrainReliefNames, "ScenarioOverrides", "relief");
  if (!rocks.empty()) ParseEnum(rocks, kRockFieldNames, "ScenarioOverrides", "rocks");
  if (max_frames < 0) throw OptionError("ScenarioOverrides", "max_frames", "a non-negative frame limit");
  if (given(illumination_change) && !(illumination_change >= 0.0 && illumination_change < 0.9)) {
    throw OptionError("ScenarioOverrides", "illumination_change", "a relative amplitude in [0, 0.9)");
  }
  int width = 0, height = 0;
  ParseResolution(resolution, &width, &height);
}

void OnboardEstimateOptions::Check() const {
  if (!(std::isfinite(heading_noise_rad_per_step) && heading_noise_rad_per_step >= 0.0 &&
        heading_noise_rad_per_step <= 0.1)) {
    throw OptionError("OnboardEstimateOptions", "heading_noise_rad_per_step",
                      "a heading error in [0, 0.1] rad per step");
  }
}

void Scenario::Check() const {
  if (cameras.empty()) throw Error("scenario " + name, "cameras", "at least one camera");
  if (!(frame_spacing_m > 0) && !(frame_rate_hz > 0) && !mast_target_rock) {
    throw Error("scenario " + name, "frame_spacing_m", "a positive frame spacing or rate");
  }
  if (!(illumination_change >= 0 && illumination_change < 0.9)) {
    throw OptionError("Scenario", "illumination_change", "a relative amplitude in [0, 0.9)");
  }
  if (max_frames < 0) throw OptionError("Scenario", "max_frames", "a non-negative frame limit");
  terrain.Check();
  motion.Check();
  lighting.Check();
  render.Check();
  imu.Check();
  wheels.Check();
  if (with_gpr) {
    subsurface.Check();
    gpr.Check();
  }
  if (with_orbital) orbital.Check();
  if (mast_target_rock) {
    if (!mast) throw Error("scenario " + name, "mast", "a mast to aim at the target rock");
    if (*mast_target_rock >= placed_rocks.size()) {
      throw Error("scenario " + name, "mast_target_rock", "the index of a placed rock");
    }
    onboard.Check();
  }
}

std::vector<std::string> ScenarioNames() {
  return {"tiny",          "lake-orbiter-transect", "lake-orbiter-rough", "lake-orbiter-boulders",
          "mock-rover",    "flat-straight",         "flat-arc",           "target-approach"};
}

Scenario MakeScenario(const std::string& name, const ScenarioOverrides& o) {
  o.Check();
  // Overrides only some presets take.
  const bool flat = name == "flat-straight" || name == "flat-arc";
  const auto only_for = [&](double v, bool applies, const char* field, const char* which) {
    if (!std::isnan(v) && !applies) {
      throw OptionError("ScenarioOverrides", field,
                        std::string(which) + " scenario; " + name + " sets its own");
    }
  };
  const std::vector<std::string> names = ScenarioNames();
  if (std::find(names.begin(), names.end(), name) != names.end()) {  // else the name's own error below
    only_for(o.speed_mps, flat, "speed_mps", "a flat-straight or flat-arc");
    only_for(o.frame_rate_hz, flat, "frame_rate_hz", "a flat-straight or flat-arc");
    only_for(o.arc_deg, name == "flat-arc", "arc_deg", "the flat-arc");
    only_for(o.arc_radius_m, name == "flat-arc", "arc_radius_m", "the flat-arc");
  }
  Scenario s;
  int width = 640, height = 480;
  if (name == "tiny") {
    s = AnalogueBase(name, o);
    s.description = "3 m over polygon terrain with a 320x240 stereo pair every 0.25 m, GPR and orbital products";
    width = 320;
    height = 240;
    ParseResolution(o.resolution, &width, &height);
    s.cameras = DevonStereoRig(width, height);
    s.stereo = StereoPairing{"left", "right"};
    s.path = StraightTransect(Eigen::Vector2d(0.0, 0.0), 0.0, 3.0);
    s.frame_spacing_m = 0.25;
    s.with_gpr = true;
    s.gpr.time_window_ns = 60.0;
    s.with_orbital = true;
    s.orbital.extent = Bounds2d{-10.0, 15.0, -10.0, 10.0};
    s.orbital.margin_m = 2.0;
  } else if (name == "lake-orbiter-transect" || name == "lake-orbiter-rough" || name == "lake-orbiter-boulders") {
    s = AnalogueBase(name, o);
    if (name == "lake-orbiter-rough") {
      ApplyRelief(TerrainRelief::kRough, &s.terrain);
      s.description = "the 60 m lake transect on rough relief (narrow troughs with walls up to 60 deg): a stress case";
    } else if (name == "lake-orbiter-boulders") {
      ApplyRockField(RockField::kBoulders, &s.terrain);
      s.description = "the 60 m lake transect among large, sharp-shouldered rocks up to 1.2 m with cast shadows";
    } else {
      s.description = "60 m straight transect over polygon terrain, a stereo pair every 0.18 m (as in the field data)";
    }
    ParseResolution(o.resolution, &width, &height);
    s.cameras = DevonStereoRig(width, height);
    s.stereo = StereoPairing{"left", "right"};
    s.path = StraightTransect(Eigen::Vector2d(0.0, 0.0), 0.0, 60.0);
    s.frame_spacing_m = 0.18;
    s.with_gpr = true;
    s.with_orbital = true;
    s.orbital.extent = Bounds2d{-15.0, 75.0, -25.0, 25.0};
  } else if (name == "mock-rover") {
    s = AnalogueBase(name, o);
    s.description = "357 m mixed path (straights, arcs, waypoints) over polygon terrain, a stereo pair every 0.25 m";
    ParseResolution(o.resolution, &width, &height);
    s.cameras = DevonStereoRig(width, height);
    s.stereo = StereoPairing{"left", "right"};
    s.path = MockRoverPath();
    s.frame_spacing_m = 0.25;
    s.with_gpr = true;
    s.with_orbital = true;
  } else if (name == "flat-straight" || name == "flat-arc") {
    if (!o.resolution.empty()) {
      throw OptionError("ScenarioOverrides", "resolution", "no resolution for the fixed 640x480 side camera");
    }
    s.name = name;
    s.seed = o.seed;
    s.terrain.kind = TerrainKind::kFlat;
    s.terrain.seed = o.seed;
    s.terrain.bounds = Bounds2d{-10.0, 10.0, -10.0, 10.0};
    s.terrain.margin_m = 20.0;
    s.lighting.sun_direction = Lighting::SunDirection(120.0 * kDeg, 50.0 * kDeg);
    s.render.seed = o.seed;
    s.imu.seed = o.seed + 101;
    s.imu.gravity_mps2 = kEarthGravity;
    s.wheels.seed = o.seed + 202;
    s.wheels.wheel_radius_m = 0.1;
    s.wheels.track_width_m = 0.5;
    // On flat paving the attitude is the ground's under the averaged footprint.
    s.motion.suspension.footprint_radius_m = 0.5;
    s.cameras = {SideLookingCamera()};
    s.motion.speed.cruise_speed_mps = std::isnan(o.speed_mps) ? 0.03 : o.speed_mps;
    s.motion.speed.max_accel_mps2 = 0.02;
    s.frame_spacing_m = 0.015;
    if (!std::isnan(o.frame_rate_hz)) s.frame_rate_hz = o.frame_rate_hz;
    if (name == "flat-straight") {
      s.description = "4 m straight on flat paved ground, side-looking camera, a frame every 1.5 cm";
      s.path = StraightTransect(Eigen::Vector2d(-2.0, 0.0), 0.0, 4.0);
    } else {
      const double arc_deg = std::isnan(o.arc_deg) ? 90.0 : o.arc_deg;
      const double radius = std::isnan(o.arc_radius_m) ? 2.5 : o.arc_radius_m;
      s.description = "a " + std::to_string(static_cast<int>(arc_deg)) + " deg arc on flat paved ground, side camera";
      // Centre the circle on the terrain: start south of the origin heading east, turning left.
      s.path = CircularArc(Eigen::Vector2d(0.0, -radius), 0.0, radius, arc_deg * kDeg);
    }
  } else if (name == "target-approach") {
    s = AnalogueBase(name, o);
    s.description =
        "a rock designated 10 m ahead on rough terrain; 25 cm steps, heading changes up to 10 deg; the mast aimed "
        "from the rover's dead-reckoned pose";
    s.terrain.rock_cover_fraction = 0.10;
    s.terrain.hummock_amplitude_m = 0.05;
    const Eigen::Vector2d target(10.0, 0.8);
    s.placed_rocks = {PlacedRock{target, 0.16, 0.12, 0.14, 0.3, 0.35, 0.2}};
    TargetApproachOptions approach;
    approach.step_length_m = 0.25;
    approach.max_heading_change_rad = 10.0 * kDeg;
    approach.standoff_m = 1.0;
    approach.heading_noise_rad = 3.0 * kDeg;
    approach.seed = o.seed + 606;
    // Start facing 15° off the target so the first steps must turn.
    s.path = TargetApproachPath(Pose2d{Eigen::Vector2d(0.0, 0.0), -15.0 * kDeg}, target, approach);
    s.motion.speed.cruise_speed_mps = 0.1;
    s.motion.speed.max_accel_mps2 = 0.1;
    s.motion.speed.pause_s = 2.0;
    s.mast = MastConfig{Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.3, 0.0, 1.4))};
    int nav_w = 640, nav_h = 480;
    ParseResolution(o.resolution, &nav_w, &nav_h);
    CameraSpec nav_left, nav_right, narrow;
    nav_left.name = "mast_left";
    nav_right.name = "mast_right";
    narrow.name = "mast_narrow";
    nav_left.intrinsics = nav_right.intrinsics = Centred(nav_w, nav_h, 45.0);
    narrow.intrinsics = Centred(nav_w, nav_h, 17.0);
    for (CameraSpec* c : {&nav_left, &nav_right, &narrow}) c->on_mast = true;
    // Cameras look along the head's x axis: camera axes (x right, y down, z forward).
    nav_left.head_from_camera = Rigid3d(RoverFromForwardCameraRotation(), Eigen::Vector3d(0.0, 0.1, 0.0));
    nav_right.head_from_camera = Rigid3d(RoverFromForwardCameraRotation(), Eigen::Vector3d(0.0, -0.1, 0.0));
    // On the head's boresight line, ahead of the rotation centre: pointing the
    // head at the target centres it in the narrow camera exactly.
    narrow.head_from_camera = Rigid3d(RoverFromForwardCameraRotation(), Eigen::Vector3d(0.06, 0.0, 0.0));
    s.cameras = {nav_left, nav_right, narrow};
    s.stereo = StereoPairing{"mast_left", "mast_right"};
    s.frame_spacing_m = 0.0;  // a frame at every stop
    s.mast_target_rock = 0;
    s.onboard.seed = o.seed + 707;
    s.with_gpr = false;
    s.with_orbital = false;
  } else {
    std::string names;
    for (const std::string& n : ScenarioNames()) names += (names.empty() ? "" : ", ") + n;
    throw Error("--scenario", "", "one of " + names + "; got '" + name + "'");
  }
  if (!o.relief.empty() || !o.rocks.empty()) {
    if (s.terrain.kind != TerrainKind::kPolygons) {
      throw OptionError("ScenarioOverrides", o.relief.empty() ? "rocks" : "relief",
                        "a scenario on polygon terrain; " + name + " is on flat ground");
    }
    if (!o.relief.empty()) ApplyRelief(ParseEnum(o.relief, kTerrainReliefNames, "ScenarioOverrides", "relief"), &s.terrain);
    if (!o.rocks.empty()) ApplyRockField(ParseEnum(o.rocks, kRockFieldNames, "ScenarioOverrides", "rocks"), &s.terrain);
  }
  if (!std::isnan(o.illumination_change)) s.illumination_change = o.illumination_change;
  s.max_frames = o.max_frames;
  // A quick look at the start of a long traverse: drive only as far as the
  // frames reach (half a spacing more), so IMU, wheels, GPR and ground truth
  // end with the images instead of covering the whole path.
  if (o.max_frames > 0 && s.frame_spacing_m > 0 && !(s.frame_rate_hz > 0) && !s.mast_target_rock) {
    s.path = s.path.Truncated((o.max_frames - 0.5) * s.frame_spacing_m);
  }
  s.Check();
  return s;
}

}  // namespace traverse::sim
