// The simulator's orbital products: what a HiRISE-class camera and its
// stereo DTM would show of a scene, georeferenced in a Mars map projection
// and deliberately misregistered by a known transform, so that
// ground-to-orbit co-registration (the orbit module) can be scored.
//
//   OrbitalOptions opt;                        // Gale-like site, 0.25 m ORI, 1 m DTM
//   opt.misregistration_shift_east_m = 3.0;
//   OrbitalTruth truth = WriteOrbitalProducts("runs/gale", terrain, opt);
//   // runs/gale/orbital/{ori.tif, dtm.tif, misregistration.json}
//   Eigen::Vector2d px = truth.PixelOfTrueSite(OrbitalProduct::kOri, rock.center);
//
// Frames. The site frame is the Surface's (x east, y north, z up, metres).
// Map coordinates are those of MarsEquirectangularWkt(site lat, site lon)
// (io/geotiff.h): Mars (2015) sphere, standard parallel and central meridian
// at the site. The site frame is identified with the map plane by a
// translation, map = site + site_origin_in_map, where site_origin_in_map is
// the projection of the site's latitude/longitude (easting 0 on the central
// meridian, northing R·lat). Since the projection is true to scale at the
// site, this is the local tangent plane to ~1e-6 relative within a few km.
//
// Misregistration, the ground truth this module exists for. With the scene
// centre c, the rotation R(θ) (counter-clockwise seen from above, east
// towards north), the shift s and u = p − c (metres):
//
//   T(p) = c + R(θ) u + s + [a0 u_x² + a1 u_x u_y + a2 u_y²,
//                            b0 u_x² + b1 u_x u_y + b2 u_y²]
//
// A ground point at TRUE site coordinates p appears in both products at the
// georeferenced (map) position of the MISREGISTERED site coordinates T(p).
// Put the other way: the products' georeferencing is wrong by T, and the
// registration that corrects them maps the position an image feature is
// read at, p' = T(p), back to the truth with T⁻¹. The pixel where a true
// point appears is PixelOfTrueSite().
//
// Rendering. Each product pixel is integrated over its footprint with
// n × n stratified samples (a box filter: the area integral a pushbroom
// detector performs, which low-passes the terrain to the pixel size; no
// optics PSF is modelled). A sample at misregistered site position p' shows
// the surface at T⁻¹(p'). ORI sample radiance is
//   a × (ambient + (1 − ambient) · max(0, n·s) · lit),
// a = Surface::FilteredAlbedo over the sample spacing, n = Surface::Normal,
// lit = 0 where the ray toward the orbital sun s meets the surface
// (Surface::Occluded: a cast shadow; casters outside Surface::bounds() cast
// none); DN = gain × radiance + noise. DTM samples are Surface::Height plus
// the site elevation.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "traverse/io/geotiff.h"
#include "traverse/sim/surface.h"
#include "traverse/util/options.h"

namespace traverse::sim {

struct OrbitalOptions {
  // Planetocentric latitude and east longitude of the site origin (0, 0),
  // degrees; |latitude| < 89. Default: Curiosity's Bradbury Landing in Gale
  // crater. An Arctic analogue: e.g. 68.22, 234.25 (Phoenix).
  double site_latitude_deg = -4.5895;
  double site_longitude_deg = 137.4417;
  // DTM value of the site's z = 0, metres, added to every DTM height (the
  // products carry no vertical CRS). Gale's floor near Bradbury Landing lies
  // about 4500 m below the MOLA areoid.
  double site_elevation_m = -4500.0;

  // Pixel sizes, metres (> 0): HiRISE-like orthoimage, its stereo DTM.
  double ori_pixel_size_m = 0.25;
  double dtm_pixel_size_m = 1.0;
  // Samples per pixel side for the area integral (1-16): jittered in the
  // ORI (residual aliasing becomes noise, not moiré), regular in the DTM
  // (exact for planar ground). The ORI's cost is ori_supersampling² surface
  // evaluations (Height, Albedo, Normal, a shadow ray) per pixel.
  int ori_supersampling = 2;
  int dtm_supersampling = 4;

  // The part of the scene (site metres) the products must show; unset: the
  // surface's bounds. The product grids cover its misregistered image plus
  // `margin_m` on every side (>= 0), snapped outward to whole pixels of the
  // map grid. Pixels whose footprint reaches outside the surface's bounds are
  // nodata.
  std::optional<Bounds2d> extent;
  double margin_m = 10.0;

  // The orbital sun: elevation above the horizon (1-90°) and azimuth of the
  // direction TO the sun, clockwise from north (0-360°). HiRISE images near
  // 15:00 local time: sun in the west-southwest, incidence 40-60°.
  double sun_elevation_deg = 40.0;
  double sun_azimuth_deg = 255.0;
  // Share of the illumination that is diffuse sky light, in [0, 1) (Mars'
  // dusty sky: shadows are dark, not black).
  double ambient = 0.15;
  // Cast shadows (Surface::Occluded toward the sun); attached shadows
  // (n·s <= 0) are always rendered.
  bool cast_shadows = true;

  // ORI digital numbers per unit of radiance factor (I/F) (> 0): albedo 0.35
  // at 40° sun elevation gives about 95 DN; 1-255 are data, 0 is nodata.
  double ori_gain_dn = 400.0;
  // White Gaussian noise, standard deviation in DN / metres (>= 0).
  double ori_noise_dn = 1.5;
  double dtm_noise_m = 0.05;

  // The misregistration T (top of this file): shift (metres), rotation about
  // the scene centre (degrees, counter-clockwise from above) and the
  // quadratic terms [a0, a1, a2] / [b0, b1, b2] of u_x², u_x u_y, u_y² in
  // 1/m (1e-5 moves a point 200 m from the centre by 0.4 m). T must stay
  // invertible over the products (|θ| <= 45°, quadratic terms small).
  double misregistration_shift_east_m = 3.0;
  double misregistration_shift_north_m = -2.0;
  double misregistration_rotation_deg = 0.3;
  std::array<double, 3> misregistration_quadratic_east_per_m = {0.0, 0.0, 0.0};
  std::array<double, 3> misregistration_quadratic_north_per_m = {0.0, 0.0, 0.0};

  uint64_t random_seed = 0;
  // Threads for rendering (<= 0: all cores); results do not depend on it.
  int num_threads = 0;

  // Binds --orbital-* options (site, resolutions, sun, noise, misregistration).
  void Bind(OptionsBinder& b);
  // Throws OptionError("OrbitalOptions", field, expectation) for a value out of range.
  void Check() const;
};

// The misregistration T and its inverse (formula at the top of this file).
struct Misregistration {
  Eigen::Vector2d center_m = Eigen::Vector2d::Zero();  // c, site metres
  Eigen::Vector2d shift_m = Eigen::Vector2d::Zero();   // s
  double rotation_deg = 0.0;                           // θ
  std::array<double, 3> quadratic_east_per_m = {0.0, 0.0, 0.0};
  std::array<double, 3> quadratic_north_per_m = {0.0, 0.0, 0.0};

  // T(p): true site position → misregistered (where the products show it).
  Eigen::Vector2d MisregisteredFromTrue(const Eigen::Vector2d& p_true) const;
  // T⁻¹ by Newton's method (exact in closed form without quadratic terms);
  // nullopt where it does not converge to 1e-9 m (T not invertible there).
  std::optional<Eigen::Vector2d> TrueFromMisregistered(const Eigen::Vector2d& p_misregistered) const;
  bool IsIdentity() const;
};

enum class OrbitalProduct { kOri, kDtm };

// One product's pixel grid: north-up, square pixels.
struct OrbitalGrid {
  std::array<double, 6> geotransform = kNoGeotransform;  // GDAL convention, map metres
  int width = 0;
  int height = 0;
  double pixel_size_m = 0.0;
};

// Everything needed to relate the products to the scene: written as
// orbital/misregistration.json (schema in docs/formats/geotiff.md).
struct OrbitalTruth {
  double site_latitude_deg = 0.0;
  double site_longitude_deg = 0.0;
  double site_elevation_m = 0.0;
  std::string crs_wkt;                                           // both products
  Eigen::Vector2d site_origin_in_map = Eigen::Vector2d::Zero();  // map (E, N) of site (0, 0)
  Misregistration misregistration;
  double sun_elevation_deg = 0.0;
  double sun_azimuth_deg = 0.0;
  OrbitalGrid ori;
  OrbitalGrid dtm;

  Eigen::Vector2d MapFromSite(const Eigen::Vector2d& p_site) const { return p_site + site_origin_in_map; }
  Eigen::Vector2d SiteFromMap(const Eigen::Vector2d& p_map) const { return p_map - site_origin_in_map; }
  const OrbitalGrid& grid(OrbitalProduct product) const { return product == OrbitalProduct::kOri ? ori : dtm; }

  // The continuous pixel (col, row), GDAL corner convention (the centre of
  // pixel (i, j) is (i + 0.5, j + 0.5)), at which the ground point at TRUE
  // site coordinates p appears in `product`: MapToPixel(MapFromSite(T(p))).
  Eigen::Vector2d PixelOfTrueSite(OrbitalProduct product, const Eigen::Vector2d& p_true) const;
  // The true site position shown at continuous pixel (col, row); nullopt
  // where T cannot be inverted.
  std::optional<Eigen::Vector2d> TrueSiteOfPixel(OrbitalProduct product, double col, double row) const;
  // Site ↔ planetocentric latitude / east longitude through PROJ. Each call
  // sets up the projection (tens of ms); for many points use one
  // MapProjection(crs_wkt) with MapFromSite / SiteFromMap.
  LatLon LatLonFromSite(const Eigen::Vector2d& p_site) const;
  Eigen::Vector2d SiteFromLatLon(const LatLon& lat_lon) const;
};

// The CRS, grids and misregistration for a scene with these bounds; what the
// renderers below use, without rendering anything. Calls options.Check().
OrbitalTruth MakeOrbitalTruth(const Bounds2d& surface_bounds, const OrbitalOptions& options);

// Nadir orthographic image, CV_8UC1, nodata 0, in truth.crs_wkt with
// truth.ori's grid (MakeOrbitalTruth(surface.bounds(), options)).
GeoRaster RenderOrthoimage(const Surface& surface, const OrbitalOptions& options);
// Area-averaged heights + site elevation, CV_32FC1 metres, nodata kDtmNoData.
GeoRaster RenderDtm(const Surface& surface, const OrbitalOptions& options);

inline constexpr float kDtmNoData = -32767.0f;

// Renders both products and writes out_dir/orbital/{ori.tif, dtm.tif,
// misregistration.json} (each atomically); returns the truth written.
OrbitalTruth WriteOrbitalProducts(const std::filesystem::path& out_dir, const Surface& surface,
                                  const OrbitalOptions& options);

nlohmann::json OrbitalTruthToJson(const OrbitalTruth& truth);
// Reads misregistration.json; Error naming the file and field when malformed.
OrbitalTruth ReadOrbitalTruth(const std::filesystem::path& path);

}  // namespace traverse::sim
