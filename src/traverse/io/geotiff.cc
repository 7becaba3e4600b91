#include "traverse/io/geotiff.h"

#include <cpl_conv.h>
#include <cpl_error.h>
#include <cpl_string.h>
#include <gdal.h>
#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <mutex>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "traverse/util/atomic_file.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace traverse {
namespace {

// Rasters beyond this many pixels per band are refused rather than allocated.
constexpr int64_t kMaxPixels = int64_t{1} << 30;
constexpr int kMaxBands = 4;
// Sidecars GDAL's GTiff driver may write beside a file (PAM metadata).
constexpr std::array<std::string_view, 1> kSidecarSuffixes = {".aux.xml"};

void RegisterGdalOnce() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

// Collects GDAL's error messages for the current thread while alive, instead
// of letting GDAL print them to stderr, so they can go into one Error.
class GdalErrorCapture {
 public:
  GdalErrorCapture() { CPLPushErrorHandlerEx(&GdalErrorCapture::Handler, this); }
  ~GdalErrorCapture() { CPLPopErrorHandler(); }
  GdalErrorCapture(const GdalErrorCapture&) = delete;
  GdalErrorCapture& operator=(const GdalErrorCapture&) = delete;

  bool failed() const { return !failures_.empty(); }
  // The failure messages joined, or `fallback` when there are none.
  std::string Message(const std::string& fallback = "no details from GDAL") const {
    if (failures_.empty()) return fallback;
    std::string out;
    for (const std::string& f : failures_) out += (out.empty() ? "" : "; ") + f;
    return out;
  }
  void Clear() { failures_.clear(); }

 private:
  static void CPL_STDCALL Handler(CPLErr level, CPLErrorNum, const char* msg) {
    auto* self = static_cast<GdalErrorCapture*>(CPLGetErrorHandlerUserData());
    const std::string text = msg != nullptr ? msg : "";
    if (level >= CE_Failure) {
      self->failures_.push_back(text);
    } else if (level == CE_Warning) {
      spdlog::debug("GDAL: {}", text);
    }
  }

  std::vector<std::string> failures_;
};

struct GdalDatasetCloser {
  void operator()(GDALDataset* ds) const {
    if (ds != nullptr) GDALClose(GDALDataset::ToHandle(ds));
  }
};
using DatasetPtr = std::unique_ptr<GDALDataset, GdalDatasetCloser>;

std::string ExportWkt2(const OGRSpatialReference& srs) {
  char* wkt = nullptr;
  const char* const options[] = {"FORMAT=WKT2_2019", "MULTILINE=NO", nullptr};
  const OGRErr err = srs.exportToWkt(&wkt, options);
  std::string out = (err == OGRERR_NONE && wkt != nullptr) ? wkt : "";
  CPLFree(wkt);
  return out;
}

// Parses any CRS definition OGR accepts; nullopt when it cannot.
std::optional<OGRSpatialReference> ParseCrs(const std::string& text) {
  if (text.empty()) return std::nullopt;
  GdalErrorCapture quiet;
  OGRSpatialReference srs;
  // A CRS definition, never a file name or URL to fetch.
  const char* const options[] = {"ALLOW_NETWORK_ACCESS=NO", "ALLOW_FILE_ACCESS=NO", nullptr};
  if (srs.SetFromUserInput(text.c_str(), options) != OGRERR_NONE) return std::nullopt;
  srs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  return srs;
}

bool IsSameCrs(const OGRSpatialReference& a, const OGRSpatialReference& b) {
  const char* const options[] = {"IGNORE_DATA_AXIS_TO_SRS_AXIS_MAPPING=YES", "CRITERION=EQUIVALENT", nullptr};
  return a.IsSame(&b, options) != 0;
}

int CvDepthOf(GDALDataType type) {
  switch (type) {
    case GDT_Byte: return CV_8U;
    case GDT_UInt16: return CV_16U;
    case GDT_Float32:
    case GDT_Int16:
    case GDT_Int32:
    case GDT_UInt32:
    case GDT_Float64: return CV_32F;
    default: return -1;
  }
}

GDALDataType GdalTypeOf(int cv_depth) {
  switch (cv_depth) {
    case CV_8U: return GDT_Byte;
    case CV_16U: return GDT_UInt16;
    case CV_32F: return GDT_Float32;
    default: return GDT_Unknown;
  }
}

// The CRS a read file carries: the stored exact WKT when it agrees with the
// GeoKeys, else the GeoKeys' CRS.
std::string ResolveCrs(const std::string& file, const OGRSpatialReference* from_geokeys,
                       const char* stored_wkt) {
  std::optional<OGRSpatialReference> stored;
  if (stored_wkt != nullptr && *stored_wkt != '\0') {
    stored = ParseCrs(stored_wkt);
    if (!stored) spdlog::warn("{}: {} is not a CRS GDAL can parse; using the GeoTIFF keys", file, kCrsWktMetadataItem);
  }
  if (from_geokeys == nullptr) {
    if (stored) {
      spdlog::warn("{}: no CRS in the GeoTIFF keys; using {}", file, kCrsWktMetadataItem);
      return ExportWkt2(*stored);
    }
    return "";
  }
  if (stored) {
    if (IsSameCrs(*stored, *from_geokeys)) return ExportWkt2(*stored);
    spdlog::warn("{}: {} differs from the CRS of the GeoTIFF keys (was the file reprojected?); using the keys",
                 file, kCrsWktMetadataItem);
  }
  return ExportWkt2(*from_geokeys);
}

}  // namespace

// ---------------------------------------------------------------------------
// Reading

GeoRaster ReadGeoTiff(const std::filesystem::path& path, const GeoTiffReadOptions& options) {
  RegisterGdalOnce();
  const std::string file = path.string();
  const bool virtual_file = file.rfind("/vsi", 0) == 0;
  std::error_code ec;
  if (!virtual_file && !std::filesystem::is_regular_file(path, ec)) {
    throw Error(file, "", "an existing raster file");
  }
  GdalErrorCapture errors;
  DatasetPtr ds(GDALDataset::Open(file.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY | GDAL_OF_VERBOSE_ERROR));
  if (!ds) throw Error(file, "", "a raster file GDAL can read (" + errors.Message("unrecognised format") + ")");

  const int width = ds->GetRasterXSize(), height = ds->GetRasterYSize(), bands = ds->GetRasterCount();
  if (bands < 1 || bands > kMaxBands) {
    throw Error(file, "band count", fmt::format("1 to {} bands, got {}", kMaxBands, bands));
  }
  if (width < 1 || height < 1 || int64_t{width} * height > kMaxPixels) {
    throw Error(file, "size", fmt::format("1 to {} pixels per band, got {} x {}", kMaxPixels, width, height));
  }
  const GDALDataType file_type = ds->GetRasterBand(1)->GetRasterDataType();
  for (int b = 2; b <= bands; ++b) {
    if (ds->GetRasterBand(b)->GetRasterDataType() != file_type) {
      throw Error(file, fmt::format("band {} data type", b), "the data type of band 1 in every band");
    }
  }
  const int depth = CvDepthOf(file_type);
  if (depth < 0) {
    throw Error(file, "band 1 data type",
                fmt::format("Byte, UInt16, Int16, Int32, UInt32, Float32 or Float64, got {}",
                            GDALGetDataTypeName(file_type)));
  }

  GeoRaster out;
  // Read straight into the interleaved cv::Mat: GDAL converts the type and
  // scatters band k to channel k.
  out.data.create(height, width, CV_MAKETYPE(depth, bands));
  const GDALDataType mem_type = GdalTypeOf(depth);
  const int elem = GDALGetDataTypeSizeBytes(mem_type);
  errors.Clear();
  const CPLErr io = ds->RasterIO(GF_Read, 0, 0, width, height, out.data.data, width, height, mem_type, bands,
                                 nullptr, int64_t{elem} * bands, static_cast<GSpacing>(out.data.step[0]), elem,
                                 nullptr);
  if (io != CE_None) throw Error(file, "pixels", "readable raster data (" + errors.Message() + ")");

  double gt[6];
  if (ds->GetGeoTransform(gt) == CE_None) {
    std::copy(gt, gt + 6, out.geotransform.begin());
  }
  out.crs_wkt = ResolveCrs(file, ds->GetSpatialRef(), ds->GetMetadataItem(kCrsWktMetadataItem));
  if (options.require_georeferencing) {
    if (!out.has_geotransform()) {
      throw Error(file, "geotransform",
                  ds->GetGCPCount() > 0 ? "an affine geotransform (only ground control points found)"
                                        : "georeferencing (an affine geotransform)");
    }
    if (out.crs_wkt.empty()) throw Error(file, "CRS", "a coordinate reference system");
  }

  int has_nodata = 0;
  const double nodata = ds->GetRasterBand(1)->GetNoDataValue(&has_nodata);
  if (has_nodata) out.nodata = nodata;

  if (char** md = ds->GetMetadata(); md != nullptr) {
    for (char** item = md; *item != nullptr; ++item) {
      char* key = nullptr;
      const char* value = CPLParseNameValue(*item, &key);
      if (key != nullptr && value != nullptr && std::string_view(key) != kCrsWktMetadataItem) {
        out.metadata[key] = value;
      }
      CPLFree(key);
    }
  }
  return out;
}

// ---------------------------------------------------------------------------
// Writing

namespace {

// Removes GDAL sidecars of the temporary file unless they were moved to the
// final name (on every failure path, with AtomicFile removing the file).
class SidecarGuard {
 public:
  explicit SidecarGuard(std::filesystem::path temp) : temp_(std::move(temp)) {}
  ~SidecarGuard() {
    std::error_code ec;
    for (std::string_view suffix : kSidecarSuffixes) std::filesystem::remove(temp_.string() + std::string(suffix), ec);
  }
  SidecarGuard(const SidecarGuard&) = delete;
  SidecarGuard& operator=(const SidecarGuard&) = delete;

 private:
  std::filesystem::path temp_;
};

}  // namespace

void GeoTiffWriteOptions::Check() const {
  if (compression != "DEFLATE" && compression != "LZW" && compression != "ZSTD" && compression != "NONE") {
    throw OptionError("GeoTiffWriteOptions", "compression", "DEFLATE, LZW, ZSTD or NONE, got " + compression);
  }
  if (tiled && (tile_size < 16 || tile_size % 16 != 0)) {
    throw OptionError("GeoTiffWriteOptions", "tile_size", fmt::format("a positive multiple of 16, got {}", tile_size));
  }
}

void WriteGeoTiff(const std::filesystem::path& path, const GeoRaster& raster, const GeoTiffWriteOptions& options) {
  RegisterGdalOnce();
  const std::string file = path.string();
  const cv::Mat& data = raster.data;
  TRV_CHECK(!data.empty()) << file << ": empty raster";
  TRV_CHECK(data.dims == 2);
  const GDALDataType type = GdalTypeOf(data.depth());
  TRV_CHECK(type != GDT_Unknown) << file << ": cv::Mat depth " << data.depth() << " is not CV_8U, CV_16U or CV_32F";
  const int bands = data.channels();
  TRV_CHECK(bands >= 1 && bands <= kMaxBands) << file << ": " << bands << " channels";

  options.Check();
  const std::string compression = options.compression;
  std::optional<OGRSpatialReference> srs;
  if (!raster.crs_wkt.empty()) {
    srs = ParseCrs(raster.crs_wkt);
    if (!srs) throw Error(file, "crs_wkt", "a CRS definition GDAL can parse (WKT, PROJ string or authority code)");
  }

  GDALDriver* driver = GetGDALDriverManager()->GetDriverByName("GTiff");
  TRV_CHECK(driver != nullptr) << "GDAL was built without the GTiff driver";

  CPLStringList create_options;
  create_options.SetNameValue("COMPRESS", compression.c_str());
  if (compression != "NONE" && options.predictor) create_options.SetNameValue("PREDICTOR", type == GDT_Float32 ? "3" : "2");
  if (options.tiled) {
    const std::string tile = std::to_string(options.tile_size);
    create_options.SetNameValue("TILED", "YES");
    create_options.SetNameValue("BLOCKXSIZE", tile.c_str());
    create_options.SetNameValue("BLOCKYSIZE", tile.c_str());
  }
  if (bands > 1) create_options.SetNameValue("INTERLEAVE", "PIXEL");
  if ((bands == 3 || bands == 4) && type != GDT_Float32) create_options.SetNameValue("PHOTOMETRIC", "RGB");
  if (bands == 4 && type != GDT_Float32) create_options.SetNameValue("ALPHA", "UNASSOCIATED");
  create_options.SetNameValue("BIGTIFF", "IF_SAFER");

  AtomicFile out(path);
  SidecarGuard sidecars(out.temp_path());
  const std::string temp = out.temp_path().string();
  GdalErrorCapture errors;
  {
    DatasetPtr ds(driver->Create(temp.c_str(), data.cols, data.rows, bands, type, create_options.List()));
    if (!ds) throw Error(file, "", "a writable location (GDAL: " + errors.Message() + ")");
    if (raster.has_geotransform()) {
      double gt[6];
      std::copy(raster.geotransform.begin(), raster.geotransform.end(), gt);
      ds->SetGeoTransform(gt);
    }
    if (srs) {
      ds->SetSpatialRef(&*srs);
      // The exact definition, for readers that know the item (ReadGeoTiff).
      ds->SetMetadataItem(kCrsWktMetadataItem, ExportWkt2(*srs).c_str());
    }
    for (const auto& [key, value] : raster.metadata) {
      if (key == kCrsWktMetadataItem) continue;  // reserved; comes from crs_wkt
      ds->SetMetadataItem(key.c_str(), value.c_str());
    }
    if (raster.nodata) {
      for (int b = 1; b <= bands; ++b) ds->GetRasterBand(b)->SetNoDataValue(*raster.nodata);
    }
    const int elem = GDALGetDataTypeSizeBytes(type);
    const CPLErr io = ds->RasterIO(GF_Write, 0, 0, data.cols, data.rows, const_cast<uchar*>(data.data), data.cols,
                                   data.rows, type, bands, nullptr, int64_t{elem} * bands,
                                   static_cast<GSpacing>(data.step[0]), elem, nullptr);
    if (io != CE_None) throw Error(file, "pixels", "a complete GeoTIFF write (GDAL: " + errors.Message() + ")");
    ds->FlushCache(true);
  }  // GDALClose finishes the file (tile directory, GeoKeys)
  if (errors.failed()) throw Error(file, "", "a complete GeoTIFF write (GDAL: " + errors.Message() + ")");

  out.Commit();
  for (std::string_view suffix : kSidecarSuffixes) {
    const std::filesystem::path temp_sidecar = temp + std::string(suffix);
    const std::filesystem::path final_sidecar = file + std::string(suffix);
    std::error_code ec;
    if (std::filesystem::exists(temp_sidecar, ec)) {
      std::filesystem::rename(temp_sidecar, final_sidecar, ec);
      if (ec) throw Error(final_sidecar.string(), "", "a successful rename of GDAL's sidecar (" + ec.message() + ")");
    } else {
      std::filesystem::remove(final_sidecar, ec);  // stale, from an earlier file
    }
  }
}

// ---------------------------------------------------------------------------
// Pixel ↔ map

Eigen::Vector2d PixelToMap(const std::array<double, 6>& gt, double col, double row) {
  return {gt[0] + col * gt[1] + row * gt[2], gt[3] + col * gt[4] + row * gt[5]};
}

Eigen::Vector2d MapToPixel(const std::array<double, 6>& gt, double easting, double northing) {
  const double det = gt[1] * gt[5] - gt[2] * gt[4];
  TRV_CHECK(std::isfinite(det) && det != 0.0) << "singular geotransform";
  const double dx = easting - gt[0], dy = northing - gt[3];
  return {(gt[5] * dx - gt[2] * dy) / det, (gt[1] * dy - gt[4] * dx) / det};
}

// ---------------------------------------------------------------------------
// Mars CRSs and projections

std::string MarsEquirectangularWkt(double center_lat_deg, double center_lon_deg) {
  if (!std::isfinite(center_lat_deg) || std::abs(center_lat_deg) >= 90.0) {
    throw Error("", "center_lat_deg", fmt::format("a latitude strictly between -90 and 90 degrees, got {}", center_lat_deg));
  }
  if (!std::isfinite(center_lon_deg) || center_lon_deg < -180.0 || center_lon_deg > 360.0) {
    throw Error("", "center_lon_deg", fmt::format("an east longitude in [-180, 360] degrees, got {}", center_lon_deg));
  }
  GdalErrorCapture errors;
  OGRSpatialReference base;
  if (base.SetFromUserInput("IAU_2015:49900") != OGRERR_NONE) {
    throw Error("", "PROJ database", "the IAU_2015 authority (PROJ >= 8.2): " + errors.Message());
  }
  OGRSpatialReference srs;
  srs.CopyGeogCSFrom(&base);
  // Named like the IAU_2015 projected CRSs ("..., clon = 0").
  srs.SetProjCS(fmt::format("Mars (2015) - Sphere / Ocentric / Equirectangular, lat_ts = {}, clon = {}",
                            center_lat_deg, center_lon_deg)
                    .c_str());
  srs.SetEquirectangular2(/*dfCenterLat=*/0.0, center_lon_deg, /*dfPseudoStdParallel1=*/center_lat_deg,
                          /*dfFalseEasting=*/0.0, /*dfFalseNorthing=*/0.0);
  srs.SetLinearUnits(SRS_UL_METER, 1.0);
  const std::string wkt = ExportWkt2(srs);
  TRV_CHECK(!wkt.empty()) << "cannot export the Mars equirectangular CRS: " << errors.Message();
  return wkt;
}

struct MapProjection::Impl {
  OGRSpatialReference projected;
  OGRSpatialReference geographic;
  std::unique_ptr<OGRCoordinateTransformation> map_from_geo;
  std::unique_ptr<OGRCoordinateTransformation> geo_from_map;
  std::mutex mutex;  // OGRCoordinateTransformation::Transform is not reentrant
};

MapProjection::MapProjection(const std::string& crs) : impl_(std::make_unique<Impl>()) {
  std::optional<OGRSpatialReference> srs = ParseCrs(crs);
  if (!srs) throw Error("", "CRS", "a CRS definition GDAL can parse");
  if (!srs->IsProjected()) throw Error("", "CRS", "a projected CRS, got a " + std::string(srs->IsGeographic() ? "geographic" : "non-projected") + " one");
  impl_->projected = *srs;
  std::unique_ptr<OGRSpatialReference> geog(impl_->projected.CloneGeogCS());
  TRV_CHECK(geog != nullptr);
  impl_->geographic = *geog;
  // x = longitude, y = latitude, whatever the authority's axis order.
  impl_->geographic.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  GdalErrorCapture errors;
  impl_->map_from_geo.reset(OGRCreateCoordinateTransformation(&impl_->geographic, &impl_->projected));
  impl_->geo_from_map.reset(OGRCreateCoordinateTransformation(&impl_->projected, &impl_->geographic));
  if (!impl_->map_from_geo || !impl_->geo_from_map) {
    throw Error("", "CRS", "a projection PROJ can apply in both directions (" + errors.Message() + ")");
  }
}

MapProjection::~MapProjection() = default;

Eigen::Vector2d MapProjection::MapFromLatLon(double lat_deg, double lon_deg) const {
  double x = lon_deg, y = lat_deg;
  std::lock_guard<std::mutex> lock(impl_->mutex);
  GdalErrorCapture quiet;
  if (!impl_->map_from_geo->Transform(1, &x, &y)) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  return {x, y};
}

LatLon MapProjection::LatLonFromMap(double easting, double northing) const {
  double x = easting, y = northing;
  std::lock_guard<std::mutex> lock(impl_->mutex);
  GdalErrorCapture quiet;
  if (!impl_->geo_from_map->Transform(1, &x, &y)) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return {nan, nan};
  }
  return {y, x};
}

double MapProjection::semi_major_m() const { return impl_->projected.GetSemiMajor(); }

bool SameCrs(const std::string& a, const std::string& b) {
  const std::optional<OGRSpatialReference> sa = ParseCrs(a), sb = ParseCrs(b);
  return sa && sb && IsSameCrs(*sa, *sb);
}

}  // namespace traverse
