#include "traverse/io/geotiff.h"

#include <gdal_priv.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "test_support.h"

namespace traverse {
namespace {

using ::testing::HasSubstr;
using ::traverse::testing::ErrorMessage;
using ::traverse::testing::TempDir;

constexpr double kGaleLat = -4.5895, kGaleLon = 137.4417;

OGRSpatialReference Srs(const std::string& text) {
  OGRSpatialReference srs;
  EXPECT_EQ(srs.SetFromUserInput(text.c_str()), OGRERR_NONE) << text;
  return srs;
}

std::vector<std::string> FilesIn(const std::filesystem::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Runs a shell command and returns its standard output and error.
using testing::RunCommand;

bool HaveProgram(const std::string& name) {
  return std::system(("command -v " + name + " >/dev/null 2>&1").c_str()) == 0;
}

// A Float32 DEM-like raster in the Gale site projection, 0.5 m pixels.
GeoRaster MakeDem(int width = 70, int height = 45) {
  GeoRaster r;
  r.data.create(height, width, CV_32F);
  for (int j = 0; j < height; ++j) {
    for (int i = 0; i < width; ++i) r.data.at<float>(j, i) = -4500.0f + 0.25f * i - 0.125f * j + 1e-3f * i * j;
  }
  r.data.at<float>(3, 4) = -32767.0f;
  r.nodata = -32767.0;
  r.crs_wkt = MarsEquirectangularWkt(kGaleLat, kGaleLon);
  r.geotransform = {-17.5, 0.5, 0.0, -272055.0, 0.0, -0.5};
  r.metadata["TRAVERSE_PRODUCT"] = "test DEM";
  r.metadata["TIFFTAG_SOFTWARE"] = "traverse geotiff_test";
  return r;
}

double MaxAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat da, db;
  a.convertTo(da, CV_64F);
  b.convertTo(db, CV_64F);
  return cv::norm(da.reshape(1), db.reshape(1), cv::NORM_INF);
}

// ---------------------------------------------------------------------------

TEST(GeoTiffTest, Float32RoundTripKeepsPixelsGeoreferencingAndMetadata) {
  TempDir dir;
  const GeoRaster in = MakeDem();
  WriteGeoTiff(dir / "dem.tif", in);
  const GeoRaster out = ReadGeoTiff(dir / "dem.tif");

  ASSERT_EQ(out.data.type(), CV_32FC1);
  ASSERT_EQ(out.data.size(), in.data.size());
  EXPECT_EQ(MaxAbsDiff(out.data, in.data), 0.0);
  EXPECT_EQ(out.geotransform, in.geotransform);
  ASSERT_TRUE(out.nodata.has_value());
  EXPECT_EQ(*out.nodata, -32767.0);
  EXPECT_EQ(out.metadata.at("TRAVERSE_PRODUCT"), "test DEM");
  EXPECT_EQ(out.metadata.at("TIFFTAG_SOFTWARE"), "traverse geotiff_test");
  EXPECT_EQ(out.metadata.at("AREA_OR_POINT"), "Area");
  EXPECT_EQ(out.metadata.count(kCrsWktMetadataItem), 0u) << "the reserved item travels as crs_wkt";

  const OGRSpatialReference a = Srs(in.crs_wkt), b = Srs(out.crs_wkt);
  EXPECT_TRUE(a.IsSame(&b));
  // The stored exact WKT2 wins over the GeoKeys: the IAU ids survive, which
  // GeoTIFF keys cannot carry.
  EXPECT_THAT(out.crs_wkt, HasSubstr("ID[\"IAU\",49900,2015]"));
  EXPECT_THAT(out.crs_wkt, HasSubstr("ANCHOR[\"Viking 1 lander"));
}

TEST(GeoTiffTest, ByteRgbAndUInt16RoundTrip) {
  TempDir dir;
  GeoRaster rgb;
  rgb.data.create(33, 40, CV_8UC3);
  cv::randu(rgb.data, 0, 256);
  rgb.geotransform = {100.0, 2.0, 0.0, 500.0, 0.0, -2.0};
  rgb.crs_wkt = MarsEquirectangularWkt(68.2, 234.3);  // an Arctic (Phoenix-like) site
  WriteGeoTiff(dir / "rgb.tif", rgb, {.compression = "LZW", .tiled = false});
  const GeoRaster rgb_back = ReadGeoTiff(dir / "rgb.tif");
  ASSERT_EQ(rgb_back.data.type(), CV_8UC3);
  EXPECT_EQ(MaxAbsDiff(rgb_back.data, rgb.data), 0.0);
  EXPECT_FALSE(rgb_back.nodata.has_value());
  EXPECT_TRUE(SameCrs(rgb_back.crs_wkt, rgb.crs_wkt));

  // RGBA and 3-band Float32 (e.g. a normal map) too.
  for (const int type : {CV_8UC4, CV_32FC3}) {
    GeoRaster multi;
    multi.data.create(17, 23, type);
    cv::randu(multi.data, 0, 255);
    multi.geotransform = {5.0, 0.5, 0.0, 9.0, 0.0, -0.5};
    multi.crs_wkt = rgb.crs_wkt;
    WriteGeoTiff(dir / "multi.tif", multi);
    const GeoRaster back = ReadGeoTiff(dir / "multi.tif");
    ASSERT_EQ(back.data.type(), type);
    EXPECT_EQ(MaxAbsDiff(back.data, multi.data), 0.0);
  }

  GeoRaster u16;
  u16.data.create(20, 300, CV_16UC1);
  cv::randu(u16.data, 0, 65536);
  u16.nodata = 0;
  u16.geotransform = {0.0, 1.0, 0.0, 20.0, 0.0, -1.0};
  u16.crs_wkt = "IAU_2015:49910";
  WriteGeoTiff(dir / "u16.tif", u16, {.compression = "NONE"});
  const GeoRaster u16_back = ReadGeoTiff(dir / "u16.tif");
  ASSERT_EQ(u16_back.data.type(), CV_16UC1);
  EXPECT_EQ(MaxAbsDiff(u16_back.data, u16.data), 0.0);
  EXPECT_EQ(u16_back.nodata, 0.0);
  EXPECT_TRUE(SameCrs(u16_back.crs_wkt, "IAU_2015:49910"));
}

TEST(GeoTiffTest, ConvertsInt16BandsToFloat) {
  // MOLA-style Int16 DEM written with GDAL directly.
  TempDir dir;
  const std::string path = (dir / "int16.tif").string();
  GDALAllRegister();
  {
    GDALDataset* ds = GetGDALDriverManager()->GetDriverByName("GTiff")->Create(path.c_str(), 5, 4, 1, GDT_Int16, nullptr);
    ASSERT_NE(ds, nullptr);
    std::vector<int16_t> v(20);
    for (int k = 0; k < 20; ++k) v[k] = static_cast<int16_t>(-8000 + 1000 * k);
    ASSERT_EQ(ds->GetRasterBand(1)->RasterIO(GF_Write, 0, 0, 5, 4, v.data(), 5, 4, GDT_Int16, 0, 0, nullptr), CE_None);
    GDALClose(ds);
  }
  const GeoRaster r = ReadGeoTiff(path, {.require_georeferencing = false});
  ASSERT_EQ(r.data.type(), CV_32FC1);
  EXPECT_EQ(r.data.at<float>(0, 0), -8000.0f);
  EXPECT_EQ(r.data.at<float>(3, 4), 11000.0f);
  EXPECT_FALSE(r.has_geotransform());
  EXPECT_TRUE(r.crs_wkt.empty());
}

TEST(GeoTiffTest, AtomicWriteLeavesOnlyTheProduct) {
  TempDir dir;
  GeoRaster r = MakeDem();
  WriteGeoTiff(dir / "dem.tif", r);
  EXPECT_EQ(FilesIn(dir.path()), std::vector<std::string>{"dem.tif"});
  // Overwriting replaces the file, still without strays.
  r.data.setTo(1.0f);
  WriteGeoTiff(dir / "dem.tif", r);
  EXPECT_EQ(FilesIn(dir.path()), std::vector<std::string>{"dem.tif"});
  EXPECT_EQ(ReadGeoTiff(dir / "dem.tif").data.at<float>(0, 0), 1.0f);
  // A failed write (unparsable CRS) leaves nothing behind either.
  r.crs_wkt = "not a CRS";
  EXPECT_THAT(ErrorMessage([&] { WriteGeoTiff(dir / "bad.tif", r); }), HasSubstr("bad.tif: crs_wkt: expected"));
  EXPECT_EQ(FilesIn(dir.path()), std::vector<std::string>{"dem.tif"});
}

TEST(GeoTiffTest, WriteRemovesAStaleSidecar) {
  // GDAL lets an .aux.xml override the georeferencing inside the TIFF, so a
  // stale one from an earlier file must not survive a new write.
  TempDir dir;
  ::traverse::testing::WriteText(
      dir / "dem.tif.aux.xml",
      "<PAMDataset><GeoTransform>9, 9, 0, 9, 0, -9</GeoTransform></PAMDataset>\n");
  const GeoRaster r = MakeDem();
  WriteGeoTiff(dir / "dem.tif", r);
  EXPECT_EQ(FilesIn(dir.path()), std::vector<std::string>{"dem.tif"});
  EXPECT_EQ(ReadGeoTiff(dir / "dem.tif").geotransform, r.geotransform);
}

TEST(GeoTiffTest, StaleStoredWktLosesAgainstTheGeoKeys) {
  // A tool that reprojects a file but copies its metadata leaves our item
  // behind; the GeoKeys then describe the file, not the item.
  TempDir dir;
  const std::string path = (dir / "dem.tif").string();
  WriteGeoTiff(path, MakeDem());
  const std::string other = MarsEquirectangularWkt(10.0, 20.0);
  {
    GDALDataset* ds = GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_UPDATE);
    ASSERT_NE(ds, nullptr);
    const OGRSpatialReference srs = Srs(other);
    ASSERT_EQ(ds->SetSpatialRef(&srs), CE_None);
    GDALClose(ds);
  }
  const GeoRaster r = ReadGeoTiff(path);
  EXPECT_TRUE(SameCrs(r.crs_wkt, other));
  EXPECT_FALSE(SameCrs(r.crs_wkt, MarsEquirectangularWkt(kGaleLat, kGaleLon)));
}

TEST(GeoTiffTest, ReadsTheRealMissionDem) {
  TRV_REQUIRE_DATA("orbital_gale");
  const std::filesystem::path path = ::traverse::testing::DataDir() / "orbital_gale/missionDEM.tif";
  const GeoRaster dem = ReadGeoTiff(path);
  EXPECT_EQ(dem.data.cols, 348);
  EXPECT_EQ(dem.data.rows, 337);
  EXPECT_EQ(dem.data.type(), CV_32FC1);
  EXPECT_EQ(dem.geotransform[1], 1.0);
  EXPECT_EQ(dem.geotransform[5], -1.0);
  EXPECT_EQ(dem.geotransform[2], 0.0);
  EXPECT_EQ(dem.geotransform[4], 0.0);
  ASSERT_TRUE(dem.nodata.has_value());
  EXPECT_EQ(*dem.nodata, -32767.0);

  // Mars 2000 sphere, equidistant cylindrical (its CRS, as the file states it).
  const OGRSpatialReference srs = Srs(dem.crs_wkt);
  EXPECT_TRUE(srs.IsProjected());
  EXPECT_EQ(srs.GetSemiMajor(), kMarsSphereRadiusM);
  EXPECT_EQ(srs.GetInvFlattening(), 0.0);
  // The projection and figure of IAU_2015:49910 (sphere, clon = 0, standard
  // parallel 0), on the older Mars 2000 datum (so not the same CRS by name).
  const OGRSpatialReference iau = Srs("IAU_2015:49910");
  char* dem_proj = nullptr;
  char* iau_proj = nullptr;
  ASSERT_EQ(srs.exportToProj4(&dem_proj), OGRERR_NONE);
  ASSERT_EQ(iau.exportToProj4(&iau_proj), OGRERR_NONE);
  EXPECT_STREQ(dem_proj, iau_proj);
  EXPECT_STREQ(dem_proj, "+proj=eqc +lat_ts=0 +lat_0=0 +lon_0=0 +x_0=0 +y_0=0 +R=3396190 +units=m +no_defs");
  CPLFree(dem_proj);
  CPLFree(iau_proj);
  EXPECT_THAT(dem.crs_wkt, HasSubstr("Mars_2000"));

  // Gale crater floor elevations (Curiosity's area: about -4.5 km).
  double lo = 0.0, hi = 0.0;
  cv::minMaxLoc(dem.data, &lo, &hi, nullptr, nullptr, dem.data != -32767.0f);
  EXPECT_GT(lo, -5000.0);
  EXPECT_LT(hi, -4000.0);

  // The centre of the raster is where gdalinfo places it: 137°22'12.90"E,
  // 4°40'0.50"S (printed to 0.01", i.e. 3e-6°).
  const MapProjection proj(dem.crs_wkt);
  const Eigen::Vector2d centre = PixelToMap(dem.geotransform, 348 / 2.0, 337 / 2.0);
  const LatLon ll = proj.LatLonFromMap(centre.x(), centre.y());
  EXPECT_NEAR(ll.lon_deg, 137.0 + 22.0 / 60 + 12.90 / 3600, 5e-6);
  EXPECT_NEAR(ll.lat_deg, -(4.0 + 40.0 / 60 + 0.50 / 3600), 5e-6);
}

TEST(GeoTiffTest, WrittenMarsCrsOpensInGdalinfo) {
  if (!HaveProgram("gdalinfo") || !HaveProgram("gdalsrsinfo")) GTEST_SKIP() << "gdalinfo/gdalsrsinfo not on PATH";
  TempDir dir;
  WriteGeoTiff(dir / "dem.tif", MakeDem());
  // -nomd: the CRS comes from the GeoKeys alone, not from our metadata item.
  const std::string info = RunCommand("gdalinfo -nomd '" + (dir / "dem.tif").string() + "'");
  EXPECT_THAT(info, HasSubstr("Driver: GTiff/GeoTIFF"));
  EXPECT_THAT(info, HasSubstr("Size is 70, 45"));
  EXPECT_THAT(info, HasSubstr("3396190,0"));  // the sphere: radius, inverse flattening 0
  EXPECT_THAT(info, HasSubstr("METHOD[\"Equidistant Cylindrical\""));
  EXPECT_THAT(info, HasSubstr("PARAMETER[\"Latitude of 1st standard parallel\",-4.5895"));
  EXPECT_THAT(info, HasSubstr("PARAMETER[\"Longitude of natural origin\",137.4417"));
  EXPECT_THAT(info, HasSubstr("Pixel Size = (0.500000000000000,-0.500000000000000)"));
  EXPECT_THAT(info, HasSubstr("NoData Value=-32767"));
  EXPECT_THAT(info, ::testing::Not(HasSubstr(kCrsWktMetadataItem)));
  const std::string proj = RunCommand("gdalsrsinfo -o proj4 '" + (dir / "dem.tif").string() + "'");
  EXPECT_THAT(proj, HasSubstr("+proj=eqc +lat_ts=-4.5895 +lat_0=0 +lon_0=137.4417 +x_0=0 +y_0=0 +R=3396190 +units=m"));
}

TEST(GeoTiffTest, BadInputsNameTheFileAndField) {
  TempDir dir;
  EXPECT_THAT(ErrorMessage([&] { ReadGeoTiff(dir / "missing.tif"); }),
              HasSubstr("missing.tif: expected an existing raster file"));
  ::traverse::testing::WriteText(dir / "notes.tif", "this is not a raster\n");
  EXPECT_THAT(ErrorMessage([&] { ReadGeoTiff(dir / "notes.tif"); }),
              HasSubstr("notes.tif: expected a raster file GDAL can read"));
  EXPECT_THAT(ErrorMessage([&] { ReadGeoTiff(dir.path()); }), HasSubstr("expected an existing raster file"));

  // A plain PNG: fine unless georeferencing is required.
  cv::Mat png(8, 8, CV_8UC1, cv::Scalar(7));
  ASSERT_TRUE(cv::imwrite((dir / "plain.png").string(), png));
  EXPECT_THAT(ErrorMessage([&] { ReadGeoTiff(dir / "plain.png"); }),
              HasSubstr("plain.png: geotransform: expected georeferencing"));
  EXPECT_EQ(ReadGeoTiff(dir / "plain.png", {.require_georeferencing = false}).data.at<uint8_t>(2, 3), 7);

  // A geotransform without a CRS.
  GeoRaster no_crs = MakeDem();
  no_crs.crs_wkt.clear();
  WriteGeoTiff(dir / "no_crs.tif", no_crs);
  EXPECT_THAT(ErrorMessage([&] { ReadGeoTiff(dir / "no_crs.tif"); }),
              HasSubstr("no_crs.tif: CRS: expected a coordinate reference system"));

  // Complex samples and too many bands.
  GDALAllRegister();
  GDALDriver* gtiff = GetGDALDriverManager()->GetDriverByName("GTiff");
  GDALClose(gtiff->Create((dir / "complex.tif").string().c_str(), 4, 4, 1, GDT_CFloat32, nullptr));
  EXPECT_THAT(ErrorMessage([&] { ReadGeoTiff(dir / "complex.tif", {.require_georeferencing = false}); }),
              HasSubstr("complex.tif: band 1 data type: expected Byte, UInt16"));
  GDALClose(gtiff->Create((dir / "five.tif").string().c_str(), 4, 4, 5, GDT_Byte, nullptr));
  EXPECT_THAT(ErrorMessage([&] { ReadGeoTiff(dir / "five.tif", {.require_georeferencing = false}); }),
              HasSubstr("five.tif: band count: expected 1 to 4 bands, got 5"));

  // Writing into a folder that does not exist.
  EXPECT_THAT(ErrorMessage([&] { WriteGeoTiff(dir / "no/such/dir/x.tif", MakeDem()); }),
              HasSubstr("x.tif: expected a writable location"));
  EXPECT_THAT(ErrorMessage([&] { WriteGeoTiff(dir / "x.tif", MakeDem(), {.compression = "JPEG2000"}); }),
              HasSubstr("GeoTiffWriteOptions: compression: expected DEFLATE, LZW, ZSTD or NONE, got JPEG2000"));
  EXPECT_THAT(ErrorMessage([&] { WriteGeoTiff(dir / "x.tif", MakeDem(), {.tile_size = 100}); }),
              HasSubstr("GeoTiffWriteOptions: tile_size: expected a positive multiple of 16, got 100"));
  EXPECT_FALSE(std::filesystem::exists(dir / "x.tif"));
}

TEST(GeoTiffTest, PixelMapHelpersUseTheCornerConvention) {
  const std::array<double, 6> north_up = {1000.0, 0.25, 0.0, 2000.0, 0.0, -0.25};
  EXPECT_EQ(PixelToMap(north_up, 0.0, 0.0), Eigen::Vector2d(1000.0, 2000.0));  // corner of pixel (0, 0)
  EXPECT_EQ(PixelToMap(north_up, 0.5, 0.5), Eigen::Vector2d(1000.125, 1999.875));  // its centre
  EXPECT_EQ(MapToPixel(north_up, 1000.125, 1999.875), Eigen::Vector2d(0.5, 0.5));

  // A rotated, sheared transform round-trips too.
  const std::array<double, 6> rotated = {-50.0, 0.8, 0.3, 75.0, 0.2, -0.9};
  for (double col : {-3.0, 0.0, 12.25, 400.5}) {
    for (double row : {-1.0, 0.0, 7.75, 333.0}) {
      const Eigen::Vector2d map = PixelToMap(rotated, col, row);
      const Eigen::Vector2d back = MapToPixel(rotated, map.x(), map.y());
      EXPECT_NEAR(back.x(), col, 1e-10);
      EXPECT_NEAR(back.y(), row, 1e-10);
    }
  }
}

// ---------------------------------------------------------------------------

TEST(MarsCrsTest, EquirectangularAtTheSiteLatitude) {
  const std::string wkt = MarsEquirectangularWkt(kGaleLat, kGaleLon);
  const OGRSpatialReference srs = Srs(wkt);
  ASSERT_TRUE(srs.IsProjected());
  EXPECT_EQ(srs.GetSemiMajor(), 3396190.0);
  EXPECT_EQ(srs.GetInvFlattening(), 0.0);
  EXPECT_EQ(srs.GetProjParm(SRS_PP_STANDARD_PARALLEL_1), kGaleLat);
  EXPECT_EQ(srs.GetProjParm(SRS_PP_CENTRAL_MERIDIAN), kGaleLon);
  EXPECT_EQ(srs.GetProjParm(SRS_PP_LATITUDE_OF_ORIGIN), 0.0);
  EXPECT_THAT(wkt, HasSubstr("ID[\"IAU\",49900,2015]"));  // the base CRS, by id

  // Same base CRS as IAU_2015:49900, and at (0, 0) the very CRS of IAU_2015:49910.
  const OGRSpatialReference mars_sphere = Srs("IAU_2015:49900");
  EXPECT_TRUE(srs.IsSameGeogCS(&mars_sphere));
  EXPECT_TRUE(SameCrs(MarsEquirectangularWkt(0.0, 0.0), "IAU_2015:49910"));
  EXPECT_FALSE(SameCrs(wkt, "IAU_2015:49910"));

  char* proj4 = nullptr;
  ASSERT_EQ(srs.exportToProj4(&proj4), OGRERR_NONE);
  EXPECT_STREQ(proj4, "+proj=eqc +lat_ts=-4.5895 +lat_0=0 +lon_0=137.4417 +x_0=0 +y_0=0 +R=3396190 +units=m +no_defs");
  CPLFree(proj4);
}

TEST(MarsCrsTest, ProjectionMatchesTheClosedForm) {
  // Snyder (1987), eq. 12-1: x = R (λ - λ0) cos φ1, y = R φ.
  const MapProjection proj(MarsEquirectangularWkt(kGaleLat, kGaleLon));
  EXPECT_EQ(proj.semi_major_m(), kMarsSphereRadiusM);
  const double d2r = std::numbers::pi / 180.0;
  for (const auto& [lat, lon] : std::vector<std::pair<double, double>>{
           {kGaleLat, kGaleLon}, {-4.6, 137.45}, {-4.0, 137.0}, {10.0, 150.0}, {-60.0, 100.0}}) {
    const Eigen::Vector2d en = proj.MapFromLatLon(lat, lon);
    EXPECT_NEAR(en.x(), kMarsSphereRadiusM * (lon - kGaleLon) * d2r * std::cos(kGaleLat * d2r), 1e-6);
    EXPECT_NEAR(en.y(), kMarsSphereRadiusM * lat * d2r, 1e-6);
  }
  // The site is on the central meridian.
  EXPECT_NEAR(proj.MapFromLatLon(kGaleLat, kGaleLon).x(), 0.0, 1e-9);
}

TEST(MarsCrsTest, LatLonMapRoundTripBelowNanodegree) {
  for (const auto& [lat0, lon0] : std::vector<std::pair<double, double>>{{kGaleLat, kGaleLon}, {68.2, -125.7}}) {
    const MapProjection proj(MarsEquirectangularWkt(lat0, lon0));
    for (double dlat : {-0.01, -0.001, 0.0, 0.0007, 0.02}) {
      for (double dlon : {-0.02, 0.0, 0.0013, 0.01}) {
        const Eigen::Vector2d en = proj.MapFromLatLon(lat0 + dlat, lon0 + dlon);
        const LatLon back = proj.LatLonFromMap(en.x(), en.y());
        EXPECT_NEAR(back.lat_deg, lat0 + dlat, 1e-9);
        EXPECT_NEAR(back.lon_deg, lon0 + dlon, 1e-9);
      }
    }
  }
}

TEST(MarsCrsTest, MetresAreTrueAtTheSite) {
  // One map metre east or north of the site is one metre on the sphere.
  for (double lat0 : {kGaleLat, 68.2, -45.0}) {
    const MapProjection proj(MarsEquirectangularWkt(lat0, kGaleLon));
    const Eigen::Vector2d site = proj.MapFromLatLon(lat0, kGaleLon);
    const double d2r = std::numbers::pi / 180.0;
    auto arc_m = [&](const LatLon& a, const LatLon& b) {  // haversine
      const double s = std::pow(std::sin((b.lat_deg - a.lat_deg) * d2r / 2), 2) +
                       std::cos(a.lat_deg * d2r) * std::cos(b.lat_deg * d2r) *
                           std::pow(std::sin((b.lon_deg - a.lon_deg) * d2r / 2), 2);
      return 2 * kMarsSphereRadiusM * std::asin(std::sqrt(s));
    };
    const LatLon o = proj.LatLonFromMap(site.x(), site.y());
    EXPECT_NEAR(arc_m(o, proj.LatLonFromMap(site.x() + 1.0, site.y())), 1.0, 1e-6);
    EXPECT_NEAR(arc_m(o, proj.LatLonFromMap(site.x(), site.y() + 1.0)), 1.0, 1e-6);
    EXPECT_NEAR(arc_m(o, proj.LatLonFromMap(site.x() + 100.0, site.y())), 100.0, 1e-4);
  }
}

TEST(MarsCrsTest, RejectsBadArguments) {
  EXPECT_THAT(ErrorMessage([] { MarsEquirectangularWkt(90.0, 0.0); }), HasSubstr("center_lat_deg: expected a latitude"));
  EXPECT_THAT(ErrorMessage([] { MarsEquirectangularWkt(NAN, 0.0); }), HasSubstr("center_lat_deg"));
  EXPECT_THAT(ErrorMessage([] { MarsEquirectangularWkt(0.0, 400.0); }), HasSubstr("center_lon_deg"));
  EXPECT_THAT(ErrorMessage([] { MapProjection p("IAU_2015:49900"); }), HasSubstr("CRS: expected a projected CRS"));
  EXPECT_THAT(ErrorMessage([] { MapProjection p("no such crs"); }), HasSubstr("CRS: expected a CRS definition"));
}

}  // namespace
}  // namespace traverse
