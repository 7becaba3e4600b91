#include "traverse/sim/simulate.h"

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>

#include "traverse/geometry/rigid3.h"
#include "traverse/io/image_file.h"
#include "traverse/io/json_file.h"
#include "traverse/io/trajectory_io.h"
#include "traverse/util/atomic_file.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/log.h"
#include "traverse/util/progress.h"
#include "traverse/util/random.h"
#include "traverse/util/thread_pool.h"

namespace traverse::sim {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

// Frame times: at every stop when the mast tracks a target (stop-and-go
// imaging), else by distance or by rate.
std::vector<double> FrameTimes(const Scenario& s, const Motion& motion) {
  std::vector<double> times;
  if (s.mast_target_rock) {
    for (const MotionPhase& stop : motion.Stops()) times.push_back(0.5 * (stop.t_begin + stop.t_end));
    if (times.empty() || times.front() > motion.StartTime() + 1e-9) times.insert(times.begin(), motion.StartTime());
  } else if (s.frame_rate_hz > 0) {
    times = motion.TimesAtRate(s.frame_rate_hz);
  } else {
    times = motion.TimesAtDistanceSpacing(s.frame_spacing_m);
  }
  // Strictly increasing (a frame due at a stop is taken once).
  std::vector<double> unique;
  for (double t : times) {
    if (unique.empty() || t > unique.back() + 1e-9) unique.push_back(t);
  }
  if (s.max_frames > 0 && static_cast<int>(unique.size()) > s.max_frames) unique.resize(static_cast<size_t>(s.max_frames));
  return unique;
}

// Seeded per-frame illumination change: gain 1 + a·u, offset 5a·v DN with
// u, v uniform in [-1, 1), independent per frame (the hardest case for
// methods that compare intensities between frames). The same with every
// standard library (util/random.h).
std::pair<double, double> Illumination(const Scenario& s, int64_t frame) {
  if (s.illumination_change <= 0) return {1.0, 0.0};
  Rng rng(s.seed * 1000003ULL + static_cast<uint64_t>(frame) * 7919ULL + 17);
  const double gain = 1.0 + s.illumination_change * rng.Uniform(-1.0, 1.0);
  const double offset = 5.0 * s.illumination_change * rng.Uniform(-1.0, 1.0);
  return {gain, offset};
}

// The camera the target is designated in and measured against: the left
// camera of a mast stereo pair, else the first mast camera.
size_t DesignationCamera(const Scenario& s) {
  size_t first = s.cameras.size();
  for (size_t c = 0; c < s.cameras.size(); ++c) {
    if (!s.cameras[c].on_mast) continue;
    if (s.stereo && s.cameras[c].name == s.stereo->left) return c;
    first = std::min(first, c);
  }
  TRV_CHECK_LT(first, s.cameras.size()) << "a mast camera";
  return first;
}

// Whether nothing of the rendered scene lies in front of a point at z-depth
// `depth_m` that projects to `pixel`: the ground-truth depth at the nearest
// pixel is not nearer by more than 1 % of the depth + 5 mm (sky: nothing).
bool Unoccluded(const cv::Mat& depth, const Eigen::Vector2d& pixel, double depth_m) {
  const int u = std::clamp(static_cast<int>(std::lround(pixel.x())), 0, depth.cols - 1);
  const int v = std::clamp(static_cast<int>(std::lround(pixel.y())), 0, depth.rows - 1);
  const float rendered = depth.at<float>(v, u);
  return !std::isfinite(rendered) || rendered >= depth_m - (0.01 * depth_m + 0.005);
}

DatasetCamera ToDatasetCamera(const CameraSpec& c) {
  DatasetCamera d;
  d.name = c.name;
  d.intrinsics = c.intrinsics;
  d.rover_from_camera = c.rover_from_camera;
  d.on_mast = c.on_mast;
  d.head_from_camera = c.head_from_camera;
  d.rectified = !c.intrinsics.HasDistortion();
  return d;
}

}  // namespace

RenderOptions FrameRenderOptions(const Scenario& scenario, double exposure_dn, int64_t frame, size_t camera_index,
                                 int num_threads) {
  RenderOptions r = scenario.render;
  r.num_threads = num_threads;
  r.exposure_mode = ExposureMode::kFixed;
  r.exposure_dn = exposure_dn;
  r.frame = frame;
  const auto [gain, offset] = Illumination(scenario, frame);
  r.illumination_gain = gain;
  r.illumination_offset_dn = offset;
  r.seed = scenario.render.seed * 31 + camera_index;  // independent noise per camera
  return r;
}

void SimulateOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "SimulateOptions");
  b.Add("threads", &num_threads, "num_threads", "rendering threads (0: all cores)");
  b.AddFlag("write-depth", &write_depth, "write_depth", "also write ground-truth depth maps (float TIFF)");
  b.AddEnum("renderer", &geometry, "geometry", kRenderGeometryNames,
            "geometry to render: baked (height-field pyramid, fast) or exact (ray cast the model)");
  b.Add("bake-cache-mb", &bake_cache_mb, "bake_cache_mb", "memory for the baked pyramid's tiles [MB]");
}

void SimulateOptions::Check() const {
  if (num_threads < 0 || num_threads > 1024) {
    throw OptionError("SimulateOptions", "num_threads", fmt::format("0 (all cores) to 1024 threads, got {}", num_threads));
  }
  if (bake_cache_mb < 64) {
    throw OptionError("SimulateOptions", "bake_cache_mb", fmt::format("at least 64 MB, got {}", bake_cache_mb));
  }
}

nlohmann::json SimulationSummary::ToJson() const {
  nlohmann::json j = {{"scenario", scenario},
                      {"seed", seed},
                      {"frames", frames},
                      {"images", images},
                      {"distance_m", distance_m},
                      {"duration_s", duration_s},
                      {"imu_samples", imu_samples},
                      {"wheel_samples", wheel_samples},
                      {"gpr_traces", gpr_traces},
                      {"orbital", orbital},
                      {"render_ms_per_image", render_ms_per_image},
                      {"renderer", renderer},
                      {"seconds", seconds},
                      {"attitude",
                       {{"pitch_deg", {attitude.pitch_min_deg, attitude.pitch_max_deg}},
                        {"roll_deg", {attitude.roll_min_deg, attitude.roll_max_deg}},
                        {"max_step_change_deg", attitude.max_step_change_deg},
                        {"max_step_tilt_change_deg", attitude.max_step_tilt_change_deg}}}};
  if (mast_target) {
    j["target"] = {{"max_offset_from_centre_px", target_max_offset_px},
                   {"frames_in_view", target_frames_in_view},
                   {"onboard_final_position_error_m", onboard_final_position_error_m}};
  }
  return j;
}

AttitudeRange MeasureAttitude(const Trajectory& site_from_rover) {
  AttitudeRange out;
  if (site_from_rover.empty()) return out;
  constexpr double kDeg = 180.0 / std::numbers::pi;
  out.pitch_min_deg = out.roll_min_deg = std::numeric_limits<double>::infinity();
  out.pitch_max_deg = out.roll_max_deg = -std::numeric_limits<double>::infinity();
  Eigen::Vector3d previous_z = Eigen::Vector3d::UnitZ();
  for (size_t i = 0; i < site_from_rover.size(); ++i) {
    const Eigen::Matrix3d r = site_from_rover[i].pose.RotationMatrix();
    const double pitch = std::asin(std::clamp(r(2, 0), -1.0, 1.0)) * kDeg;
    const double roll = std::atan2(r(2, 1), r(2, 2)) * kDeg;
    out.pitch_min_deg = std::min(out.pitch_min_deg, pitch);
    out.pitch_max_deg = std::max(out.pitch_max_deg, pitch);
    out.roll_min_deg = std::min(out.roll_min_deg, roll);
    out.roll_max_deg = std::max(out.roll_max_deg, roll);
    if (i > 0) {
      out.max_step_change_deg =
          std::max(out.max_step_change_deg, RotationAngle(site_from_rover[i - 1].pose.rotation.conjugate() *
                                                          site_from_rover[i].pose.rotation) * kDeg);
      const double tilt = std::atan2(previous_z.cross(r.col(2)).norm(), previous_z.dot(r.col(2)));
      out.max_step_tilt_change_deg = std::max(out.max_step_tilt_change_deg, tilt * kDeg);
    }
    previous_z = r.col(2);
  }
  return out;
}

SimulatedWorld::~SimulatedWorld() = default;

SimulatedWorld::SimulatedWorld(const Scenario& scenario) : scenario_(scenario) {
  scenario_.Check();
  terrain_ = std::make_unique<Terrain>(scenario_.terrain);
  surface_ = std::make_unique<SurfaceWithPlacedRocks>(*terrain_, scenario_.placed_rocks);
  motion_ = std::make_unique<Motion>(*surface_, scenario_.path, scenario_.motion);
  ScenarioGeometry& g = geometry_;
  g.frame_times = FrameTimes(scenario_, *motion_);
  if (g.frame_times.size() < 2) throw Error("scenario " + scenario_.name, "frames", "at least two frames");
  g.site_from_rover = motion_->SampleTrajectory(g.frame_times);
  g.site_from_world = g.site_from_rover.front().pose;
  // The target is designated at the first frame and the head aimed at it
  // from where the rover believes it is (Scenario::Check: a mast exists).
  if (scenario_.mast_target_rock) {
    // The rock's upper face, a quarter of its height below the top: inside
    // the rock's image, not on its silhouette.
    const PlacedRock& rock = surface_->placed_rocks()[*scenario_.mast_target_rock];
    g.target_in_site = surface_->RockTop(*scenario_.mast_target_rock) - Eigen::Vector3d(0, 0, 0.25 * rock.height_m);
    g.onboard_site_from_rover = OnboardEstimate(*motion_, g.site_from_rover, scenario_.onboard);
  }
  for (size_t i = 0; i < g.site_from_rover.size(); ++i) {
    double az = 0.0, el = 0.0;
    if (g.target_in_site) {
      std::tie(az, el) = PointMast(g.onboard_site_from_rover[i].pose, *g.target_in_site);
      const auto [true_az, true_el] = PointMast(g.site_from_rover[i].pose, *g.target_in_site);
      g.true_mast_azimuth_rad.push_back(true_az);
      g.true_mast_elevation_rad.push_back(true_el);
    }
    g.mast_azimuth_rad.push_back(az);
    g.mast_elevation_rad.push_back(el);
  }
}

Trajectory OnboardEstimate(const Motion& motion, const Trajectory& site_from_rover,
                           const OnboardEstimateOptions& options) {
  options.Check();
  Trajectory out;
  if (site_from_rover.empty()) return out;
  Rng heading_noise(StreamSeed(options.seed, 0));
  double heading_error = 0.0;
  Eigen::Vector3d position = site_from_rover.front().pose.translation;
  out.Add(site_from_rover.front().t, site_from_rover.front().pose);
  for (size_t i = 1; i < site_from_rover.size(); ++i) {
    const StampedPose& a = site_from_rover[i - 1];
    const StampedPose& b = site_from_rover[i];
    // The wheels' over-estimate of this step's travel: the wheel travel
    // wheels.csv integrates over the ground travel.
    const double travel = motion.DistanceTravelled(b.t) - motion.DistanceTravelled(a.t);
    const double scale =
        travel > 1e-12 ? motion.WheelTravelBetween(a.t, b.t, /*with_slip=*/true).forward_m / travel : 1.0;
    // A heading error for every step the rover moved in (drawn for every
    // step, so the sequence depends only on the seed).
    const double n = heading_noise.Normal();
    const bool moved = travel > 1e-9 || RotationAngle(a.pose.rotation.conjugate() * b.pose.rotation) > 1e-9;
    if (moved) heading_error += options.heading_noise_rad_per_step * n;
    const Eigen::Quaterniond yaw(Eigen::AngleAxisd(heading_error, Eigen::Vector3d::UnitZ()));
    position += yaw * (scale * (b.pose.translation - a.pose.translation));
    out.Add(b.t, Rigid3d((yaw * b.pose.rotation).normalized(), position));
  }
  return out;
}

std::pair<double, double> SimulatedWorld::PointMast(const Rigid3d& site_from_rover,
                                                    const Eigen::Vector3d& target_in_site) const {
  TRV_CHECK(scenario_.mast.has_value());
  return scenario_.mast->AnglesToward(site_from_rover.Inverse() * target_in_site);
}

Eigen::Vector3d SimulatedWorld::TargetInCamera(const CameraSpec& camera, size_t frame) const {
  TRV_CHECK(geometry_.target_in_site.has_value());
  TRV_CHECK_LT(frame, geometry_.site_from_rover.size());
  const Rigid3d site_from_camera =
      SiteFromCamera(camera, geometry_.site_from_rover[frame].pose, geometry_.mast_azimuth_rad[frame],
                     geometry_.mast_elevation_rad[frame]);
  return site_from_camera.Inverse() * *geometry_.target_in_site;
}

std::optional<SimulatedWorld::Designation> SimulatedWorld::DesignateTarget(const PinholeCamera& camera,
                                                                           const Rigid3d& site_from_camera,
                                                                           const cv::Mat& depth) const {
  if (!scenario_.mast_target_rock) return std::nullopt;
  const PlacedRock& rock = scenario_.placed_rocks[*scenario_.mast_target_rock];
  const double c = std::cos(rock.yaw_rad), sn = std::sin(rock.yaw_rad);
  // The rock's outline on the ground: the ellipsoid's section at the
  // ground, embed_fraction of its height above the centre.
  const double section = std::sqrt(1.0 - rock.embed_fraction * rock.embed_fraction);
  const int w = camera.width(), h = camera.height();
  const auto site_point = [&](int u, int v) -> std::optional<Eigen::Vector3d> {
    const double z = depth.at<float>(v, u);
    if (!std::isfinite(z)) return std::nullopt;
    const Eigen::Vector3d ray = camera.Unproject(Eigen::Vector2d(u, v));
    return site_from_camera * (ray / ray.z() * z);
  };
  cv::Mat on_rock(h + 2, w + 2, CV_8UC1, cv::Scalar(0));  // one pixel of border: off the rock
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const std::optional<Eigen::Vector3d> q = site_point(u, v);
      if (!q) continue;
      const Eigen::Vector2d d = q->head<2>() - rock.center;
      const double x = (c * d.x() + sn * d.y()) / rock.semi_axis_a_m;
      const double y = (-sn * d.x() + c * d.y()) / rock.semi_axis_b_m;
      if (x * x + y * y < section * section) on_rock.at<uint8_t>(v + 1, u + 1) = 255;
    }
  }
  cv::Mat inside;
  cv::distanceTransform(on_rock, inside, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  double deepest = 0.0;
  cv::Point at;
  cv::minMaxLoc(inside, nullptr, &deepest, nullptr, &at);
  if (!(deepest > 0.0)) return std::nullopt;
  Designation out;
  out.pixel = Eigen::Vector2d(at.x - 1, at.y - 1);
  const Eigen::Vector3d q = *site_point(at.x - 1, at.y - 1);
  out.point_in_site = Eigen::Vector3d(q.x(), q.y(), surface_->Height(q.x(), q.y()));
  return out;
}

Rigid3d SimulatedWorld::SiteFromCamera(const CameraSpec& camera, const Rigid3d& site_from_rover, double azimuth_rad,
                                       double elevation_rad) const {
  if (!camera.on_mast) return site_from_rover * camera.rover_from_camera;
  TRV_CHECK(scenario_.mast.has_value());
  return site_from_rover * scenario_.mast->RoverFromHead(azimuth_rad, elevation_rad) * camera.head_from_camera;
}

SimulationSummary Simulate(const Scenario& scenario, const std::filesystem::path& out_dir,
                           const SimulateOptions& options) {
  options.Check();
  const auto t_start = Clock::now();
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) throw Error(out_dir.string(), "--out", "a folder that can be created (" + ec.message() + ")");

  const SimulatedWorld world(scenario);
  const Scenario& s = world.scenario();
  const ScenarioGeometry& geo = world.geometry();
  const Motion& motion = world.motion();
  const size_t n_frames = geo.frame_times.size();
  spdlog::info("simulating '{}' (seed {}): {} frames over {:.1f} m, {:.0f} s", s.name, s.seed, n_frames,
               motion.TotalDistance(), motion.Duration());

  Dataset ds;
  ds.root = out_dir;
  ds.name = s.name;
  for (const CameraSpec& c : s.cameras) ds.cameras.push_back(ToDatasetCamera(c));
  ds.stereo = s.stereo;
  ds.mast = s.mast;

  // Exposure fixed for the whole scenario from the first frame's view, as a
  // rover locks exposure for a traverse; illumination changes then show.
  std::unique_ptr<BakedSurface> baked;
  if (options.geometry == RenderGeometry::kBaked) baked = std::make_unique<BakedSurface>(world.surface());
  const auto render = [&](const PinholeCamera& camera, const Rigid3d& site_from_camera, const RenderOptions& ro) {
    return baked ? Render(*baked, camera, site_from_camera, s.lighting, ro)
                 : Render(world.surface(), camera, site_from_camera, s.lighting, ro);
  };
  double exposure_dn = 0.0;
  std::optional<Eigen::Vector3d> designated = geo.target_in_site;
  std::optional<Eigen::Vector2d> designation_pixel;
  {
    RenderOptions probe = s.render;
    probe.num_threads = options.num_threads;
    probe.exposure_mode = ExposureMode::kAuto;
    probe.samples_per_pixel = 1;
    const CameraSpec& first = s.cameras.front();
    const Rigid3d site_from_camera =
        world.SiteFromCamera(first, geo.site_from_rover[0].pose, geo.mast_azimuth_rad[0], geo.mast_elevation_rad[0]);
    const RenderedImage first_view = render(first.intrinsics, site_from_camera, probe);
    exposure_dn = first_view.exposure_dn;
    // The designation, in the first left mast image.
    if (geo.target_in_site && DesignationCamera(s) == 0) {
      if (const std::optional<SimulatedWorld::Designation> d =
              world.DesignateTarget(first.intrinsics, site_from_camera, first_view.depth)) {
        designated = d->point_in_site;
        designation_pixel = d->pixel;
      }
    }
  }

  for (const CameraSpec& c : s.cameras) std::filesystem::create_directories(out_dir / c.name);
  if (options.write_depth) {
    for (const CameraSpec& c : s.cameras) std::filesystem::create_directories(out_dir / "truth" / "depth" / c.name);
  }
  std::filesystem::create_directories(out_dir / "truth");

  const int threads = ResolveThreadCount(options.num_threads);
  Progress progress("rendering " + s.name, static_cast<int64_t>(n_frames),
                    options.progress ? Progress::Mode::kAuto : Progress::Mode::kSilent);
  double render_seconds = 0.0;
  int images = 0;
  std::string truth_frames = "index,t,distance_m,slip,illumination_gain,illumination_offset_dn\n";
  // Where the designated point really is in every mast image.
  const bool mast_target = geo.target_in_site.has_value();
  const size_t designation_camera = mast_target ? DesignationCamera(s) : 0;
  std::string truth_target = "index,camera,u,v,depth_m,in_view,visible,true_azimuth_rad,true_elevation_rad\n";
  SimulationSummary summary;
  for (size_t i = 0; i < n_frames; ++i) {
    if (baked) {
      baked->Trim(options.bake_cache_mb << 20);
      baked->BeginFrame();
    }
    Frame frame;
    frame.index = static_cast<int64_t>(i);
    frame.t = geo.frame_times[i];
    frame.mast_azimuth_rad = geo.mast_azimuth_rad[i];
    frame.mast_elevation_rad = geo.mast_elevation_rad[i];
    const auto [gain, offset] = Illumination(s, frame.index);
    const std::string file = fmt::format("{:06d}.png", i);
    // The frame's cameras render concurrently, the threads shared among
    // them (they see much the same ground, so the pyramid's tiles are shared
    // too); each image is a function of its own options only.
    // (Only when every camera gets its own share: three mast cameras on two
    // threads render one after the other on both.)
    const int cameras = static_cast<int>(s.cameras.size());
    const int workers = cameras <= threads ? cameras : 1;
    const int per_image = threads / workers;
    std::vector<RenderedImage> rendered(s.cameras.size());
    const auto t0 = Clock::now();
    ParallelFor(0, cameras, workers, [&](int64_t c) {
      const CameraSpec& cam = s.cameras[static_cast<size_t>(c)];
      const Rigid3d site_from_camera =
          world.SiteFromCamera(cam, geo.site_from_rover[i].pose, frame.mast_azimuth_rad, frame.mast_elevation_rad);
      rendered[static_cast<size_t>(c)] =
          render(cam.intrinsics, site_from_camera,
                 FrameRenderOptions(s, exposure_dn, frame.index, static_cast<size_t>(c), per_image));
    });
    render_seconds += Seconds(t0, Clock::now());
    for (size_t c = 0; c < s.cameras.size(); ++c) {
      const CameraSpec& cam = s.cameras[c];
      const RenderedImage& img = rendered[c];
      ++images;
      WriteImageFile(out_dir / cam.name / file, img.image);
      if (options.write_depth) {
        WriteImageFile(out_dir / "truth" / "depth" / cam.name / fmt::format("{:06d}.tiff", i), img.depth);
      }
      if (mast_target && cam.on_mast) {
        const Eigen::Vector3d p =
            world.SiteFromCamera(cam, geo.site_from_rover[i].pose, frame.mast_azimuth_rad, frame.mast_elevation_rad)
                .Inverse() *
            *designated;
        const std::optional<Eigen::Vector2d> px = cam.intrinsics.Project(p);
        const bool in_view = px && cam.intrinsics.InImage(*px);
        const bool visible = in_view && Unoccluded(img.depth, *px, p.z());
        const Eigen::Vector2d uv = px.value_or(Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN()));
        truth_target +=
            fmt::format("{},{},{:.6f},{:.6f},{:.6f},{:d},{:d},{:.17g},{:.17g}\n", i, cam.name, uv.x(), uv.y(), p.z(),
                        in_view, visible, geo.true_mast_azimuth_rad[i], geo.true_mast_elevation_rad[i]);
        if (c == designation_camera) {
          if (px) {
            const Eigen::Vector2d centre(0.5 * (cam.intrinsics.width() - 1), 0.5 * (cam.intrinsics.height() - 1));
            summary.target_max_offset_px = std::max(summary.target_max_offset_px, (*px - centre).norm());
          }
          summary.target_frames_in_view += in_view ? 1 : 0;
          // Designated where the first image shows it.
          if (i == 0 && in_view) ds.target = TargetDesignation{cam.name, frame.index, designation_pixel.value_or(*px)};
        }
      }
      const std::string rel = cam.name + "/" + file;
      if (s.stereo && cam.name == s.stereo->right) {
        frame.right = rel;
      } else if (frame.left.empty()) {
        frame.left = rel;
      }
    }
    truth_frames += fmt::format("{},{:.9f},{:.6f},{:.6f},{:.6f},{:.6f}\n", i, frame.t,
                                motion.DistanceTravelled(frame.t), motion.Slip(frame.t), gain, offset);
    ds.frames.push_back(frame);
    progress.Advance();
  }
  progress.Finish();
  WriteFileAtomic(out_dir / "truth" / "frames.csv", truth_frames);
  if (mast_target) WriteFileAtomic(out_dir / "truth" / "target.csv", truth_target);

  // Ground truth in F0 at the frame times and on a 10 Hz grid in between
  // (poses at any other time: Motion, or interpolation of this file).
  {
    std::vector<double> times = geo.frame_times;
    for (double t = motion.StartTime(); t <= motion.EndTime(); t += 0.1) times.push_back(t);
    std::sort(times.begin(), times.end());
    std::vector<double> unique;
    for (double t : times) {
      if (unique.empty() || t > unique.back() + 1e-6) unique.push_back(t);
    }
    // Keep the exact frame times where a grid time came within 1 µs of one.
    const Trajectory site = motion.SampleTrajectory(unique);
    Trajectory gt;
    const Rigid3d world_from_site = geo.site_from_world.Inverse();
    for (const StampedPose& p : site) gt.Add(p.t, world_from_site * p.pose);
    ds.groundtruth = std::move(gt);
  }

  const ImuSimulation imu = SimulateImu(motion, s.imu);
  ds.imu = imu.config;
  ds.imu_samples = imu.samples;
  const WheelSimulation wheels = SimulateWheels(motion, s.wheels);
  ds.wheels = wheels.config;
  ds.wheel_samples = wheels.samples;

  if (s.with_gpr) {
    // Trigger along a dense sampling of the motion (100 Hz).
    const Trajectory dense = motion.SampleTrajectory(motion.TimesAtRate(100.0));
    const std::vector<GprTrigger> triggers = TriggerGprTraces(dense, s.gpr.rover_from_antenna, s.gpr.trace_spacing_m);
    const SubsurfaceModel subsurface(world.surface(), s.subsurface, SubsurfaceRegion(triggers, s.subsurface, s.gpr));
    GprSimOptions gpr = s.gpr;
    gpr.num_threads = options.num_threads;
    const GprSimResult result = SimulateGpr(world.surface(), subsurface, triggers, gpr);
    std::filesystem::create_directories(out_dir / "gpr");
    WriteGprLine(out_dir / "gpr" / "LINE00", result.line);
    ds.gpr = MakeGprConfig(gpr, "LINE00");
    ds.gpr_traces = result.stamps;
    WriteJsonFile(out_dir / "truth" / "gpr_truth.json", result.truth);
    summary.gpr_traces = static_cast<int>(result.stamps.size());
  }
  if (s.with_orbital) {
    OrbitalOptions orbital = s.orbital;
    orbital.num_threads = options.num_threads;
    WriteOrbitalProducts(out_dir, world.surface(), orbital);
    ds.orbital = {"orbital/ori.tif", "orbital/dtm.tif"};
    summary.orbital = true;
  }

  ds.metadata = {{"generator", "traverse simulate"},
                 {"scenario", s.name},
                 {"description", s.description},
                 {"seed", s.seed},
                 {"site_from_world", PoseToJson(geo.site_from_world)},
                 {"gravity_mps2", s.imu.gravity_mps2},
                 {"exposure_dn", exposure_dn},
                 {"truth", {{"frames", "truth/frames.csv"}}}};
  if (s.with_gpr) ds.metadata["truth"]["gpr"] = "truth/gpr_truth.json";
  if (s.with_orbital) ds.metadata["truth"]["orbital"] = "orbital/misregistration.json";
  if (options.write_depth) ds.metadata["truth"]["depth"] = "truth/depth/<camera>/NNNNNN.tiff";
  if (mast_target) {
    const Eigen::Vector3d& top = *designated;
    const Eigen::Vector3d in_world = geo.site_from_world.Inverse() * top;
    ds.metadata["target"] = {{"site", {top.x(), top.y(), top.z()}}, {"world", {in_world.x(), in_world.y(), in_world.z()}}};
    ds.metadata["truth"]["target"] = "truth/target.csv";
    summary.mast_target = true;
    summary.onboard_final_position_error_m =
        (geo.onboard_site_from_rover.back().pose.translation - geo.site_from_rover.back().pose.translation).norm();
  }
  summary.scenario = s.name;
  summary.seed = s.seed;
  summary.frames = static_cast<int>(n_frames);
  summary.images = images;
  summary.distance_m = motion.DistanceTravelled(geo.frame_times.back()) - motion.DistanceTravelled(geo.frame_times.front());
  summary.duration_s = geo.frame_times.back() - geo.frame_times.front();
  summary.imu_samples = static_cast<int>(ds.imu_samples.size());
  summary.wheel_samples = static_cast<int>(ds.wheel_samples.size());
  summary.render_ms_per_image = images > 0 ? 1000.0 * render_seconds / images : 0.0;
  summary.attitude = MeasureAttitude(geo.site_from_rover);
  summary.renderer = EnumName(options.geometry, kRenderGeometryNames);
  summary.seconds = Seconds(t_start, Clock::now());
  WriteJsonFile(out_dir / "truth" / "simulation.json", summary.ToJson());
  WriteDataset(ds, out_dir);  // dataset.json last: the folder is complete
  return summary;
}

}  // namespace traverse::sim
