// Georeferenced rasters through GDAL, and the Mars map projections Traverse
// writes its orbital-style products in.
//
//   GeoRaster dem = ReadGeoTiff("orbital/dtm.tif");          // any GDAL raster
//   Eigen::Vector2d en = PixelToMap(dem.geotransform, 10.5, 20.5);  // centre of pixel (10, 20)
//   MapProjection proj(dem.crs_wkt);
//   LatLon ll = proj.LatLonFromMap(en.x(), en.y());
//
//   GeoRaster ori;
//   ori.data = image;                                        // CV_8UC1
//   ori.crs_wkt = MarsEquirectangularWkt(-4.59, 137.44);     // IAU_2015:49900 sphere
//   ori.geotransform = {e0, 0.25, 0, n0, 0, -0.25};          // north up, 0.25 m pixels
//   ori.nodata = 0;
//   WriteGeoTiff("ws/ori.tif", ori);                         // atomic, DEFLATE, tiled
//
// Georeferencing convention (GDAL's, and GeoTIFF's PixelIsArea): continuous
// pixel coordinates (col, row) have (0, 0) at the upper-left CORNER of the
// upper-left pixel, so the centre of pixel (i, j) is (i + 0.5, j + 0.5), and
//   easting  = gt[0] + col * gt[1] + row * gt[2]
//   northing = gt[3] + col * gt[4] + row * gt[5].
// OpenCV and most image code use pixel-centre coordinates: subtract 0.5.
// GDAL shifts PixelIsPoint files to this convention when reading them.
//
// Mars CRSs. PROJ (>= 8.2) carries the IAU 2015 planetary CRSs
// (doi:10.1007/s10569-017-9805-5); for Mars the codes are IAU_2015:499xx:
// 49900 the Mars (2015) sphere (R = 3396190 m, planetocentric), 49910 its
// equirectangular projection with central meridian 0 and standard parallel 0.
// At a rover site the standard parallel 0 makes metres east wrong by a factor
// 1 / cos(latitude), so MarsEquirectangularWkt() builds the same projection
// on the same base CRS with the standard parallel at the site latitude and
// the central meridian at the site longitude, latitude of origin 0 (how GDAL
// reads the CENTER_LATITUDE / CENTER_LONGITUDE of equirectangular PDS
// products such as HiRISE DTMs): distances east and north are true at the
// site.
//
// GeoTIFF stores no IAU authority ids: GDAL writes the CRS as user-defined
// GeoKeys (ellipsoid semi-major axis 3396190 m, inverse flattening 0,
// CT_Equirectangular with its parameters and the CRS names as citations),
// which QGIS, ArcGIS and every GDAL tool read without any sidecar file.
// WriteGeoTiff also keeps the exact WKT2 (with the IAU ids) in the GDAL
// metadata item TRAVERSE_CRS_WKT inside the TIFF; ReadGeoTiff prefers it
// whenever it describes the same CRS as the GeoKeys (a tool that reprojects
// the file but copies metadata would otherwise leave a stale item behind).
// docs/formats/geotiff.md describes the files.
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

namespace traverse {

// The GDAL metadata item that holds the exact CRS as WKT2 (WKT2_2019).
inline constexpr const char* kCrsWktMetadataItem = "TRAVERSE_CRS_WKT";

// GDAL's geotransform of a raster without georeferencing: map = pixel.
inline constexpr std::array<double, 6> kNoGeotransform = {0.0, 1.0, 0.0, 0.0, 0.0, 1.0};

// Radius of the Mars (2015) reference sphere, IAU_2015:49900 [m]; the same
// value as the Mars 2000 sphere of older products.
inline constexpr double kMarsSphereRadiusM = 3396190.0;

struct GeoRaster {
  // CV_8U, CV_16U or CV_32F with 1 to 4 channels; channel k is band k + 1 of
  // the file, so colour is RGB(A), not OpenCV's BGR.
  cv::Mat data;
  // GDAL convention (see the top of this file); kNoGeotransform when the
  // raster has none.
  std::array<double, 6> geotransform = kNoGeotransform;
  // WKT2_2019 of the CRS, empty when the raster has none.
  std::string crs_wkt;
  // The value of pixels without data (one value for every band).
  std::optional<double> nodata;
  // GDAL metadata items of the dataset's default domain (AREA_OR_POINT, and
  // TIFFTAG_* items that map to TIFF tags). kCrsWktMetadataItem is reserved:
  // it never appears here; it travels as crs_wkt.
  std::map<std::string, std::string> metadata;

  bool has_geotransform() const { return geotransform != kNoGeotransform; }
};

struct GeoTiffReadOptions {
  // Throw Error unless the raster has both a geotransform and a CRS.
  bool require_georeferencing = true;
};

// Reads any raster GDAL can open (GeoTIFF, PNG, PDS3/PDS4, ISIS cubes, ...).
// Byte, UInt16 and Float32 bands keep their type; Int16, Int32, UInt32 and
// Float64 bands are converted to CV_32F (exact for Int16, e.g. MOLA MEGDRs;
// rounded to float precision beyond 2^24 or for Float64). Throws Error naming
// the file and field for a missing file, a file that is not a raster GDAL
// reads, complex or unsupported band types, more than 4 bands, and, when
// required, missing georeferencing.
GeoRaster ReadGeoTiff(const std::filesystem::path& path, const GeoTiffReadOptions& options = {});

struct GeoTiffWriteOptions {
  // TIFF compression: "DEFLATE", "LZW", "ZSTD" or "NONE".
  std::string compression = "DEFLATE";
  // Horizontal differencing before compression (TIFF predictor 2 for
  // integers, 3 for floats): typically 30-50 % smaller DEMs.
  bool predictor = true;
  // Tiled layout (fast windowed reads by QGIS and the tile server) with
  // square tiles of this many pixels (a multiple of 16); else strips.
  bool tiled = true;
  int tile_size = 256;
  // Throws OptionError("GeoTiffWriteOptions", field, ...) for an unknown
  // compression or a tile size that is not a positive multiple of 16.
  void Check() const;
};

// Writes `raster` as a GeoTIFF, atomically: GDAL writes to a temporary name
// in the same folder, which is renamed over `path` only when complete. A
// sidecar GDAL may have produced beside the temporary name (.aux.xml) is
// renamed with it, and a stale sidecar of an earlier file at `path` is
// removed (GDAL would otherwise apply its georeferencing to the new file).
// The raster's type and channels must be as GeoRaster documents (checked).
// Calls options.Check(). Throws Error naming the file for an unparsable
// crs_wkt, an unwritable location or a failed write.
void WriteGeoTiff(const std::filesystem::path& path, const GeoRaster& raster,
                  const GeoTiffWriteOptions& options = {});

// Continuous pixel (col, row) → map (easting, northing), GDAL convention.
Eigen::Vector2d PixelToMap(const std::array<double, 6>& geotransform, double col, double row);
// Map (easting, northing) → continuous pixel (col, row), GDAL convention.
// The geotransform must be invertible (checked).
Eigen::Vector2d MapToPixel(const std::array<double, 6>& geotransform, double easting, double northing);

// WKT2_2019 of the equirectangular projection of the Mars (2015) sphere
// (base CRS IAU_2015:49900, method EPSG:1028 "Equidistant Cylindrical", the
// method of IAU_2015:49910) with the standard parallel (latitude of true
// scale) at `center_lat_deg` and the central meridian at `center_lon_deg`,
// latitude of origin 0 and no false easting/northing:
//   +proj=eqc +lat_ts=<lat> +lat_0=0 +lon_0=<lon> +R=3396190 +units=m
// Planetocentric latitude, east-positive longitude, degrees. Throws Error
// for |lat| >= 90° or a non-finite value, and when the PROJ database lacks
// the IAU_2015 authority (PROJ < 8.2).
std::string MarsEquirectangularWkt(double center_lat_deg, double center_lon_deg);

struct LatLon {
  double lat_deg = 0.0;  // north-positive
  double lon_deg = 0.0;  // east-positive, in [-180, 180]
};

// Geographic ↔ map coordinates of one projected CRS, through PROJ
// (OGRCoordinateTransformation). Latitudes and longitudes are those of the
// CRS's own base geographic CRS (planetocentric for IAU_2015:49900; on a
// sphere ocentric and ographic latitudes coincide). Safe to use from several
// threads (calls are serialised).
class MapProjection {
 public:
  // `crs`: WKT1/WKT2, a PROJ string or an authority code ("IAU_2015:49910").
  // Throws Error("", "CRS", ...) unless it is a projected CRS PROJ can invert.
  explicit MapProjection(const std::string& crs);
  ~MapProjection();
  MapProjection(const MapProjection&) = delete;
  MapProjection& operator=(const MapProjection&) = delete;

  // (easting, northing) in metres. Returns NaNs for points PROJ cannot
  // project.
  Eigen::Vector2d MapFromLatLon(double lat_deg, double lon_deg) const;
  LatLon LatLonFromMap(double easting, double northing) const;
  // Semi-major axis of the CRS's ellipsoid [m].
  double semi_major_m() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// True when the two CRSs (any form MapProjection accepts) describe the same
// coordinate system (OGRSpatialReference::IsSame, criterion EQUIVALENT): same
// datum, ellipsoid, method and parameters; CRS names and ids are ignored, but
// PROJ compares datum names, so "Mars 2000 (Sphere)" is not "Mars (2015) -
// Sphere" even with the same radius.
bool SameCrs(const std::string& a, const std::string& b);

}  // namespace traverse
