// The common feature representation, the factory and options, the OpenCV
// wrappers, bucketing, and descriptor matching (against a brute-force
// reference written here from the definitions in matching.h).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <numbers>
#include <random>
#include <set>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "test_support.h"
#include "traverse/features/feature.h"
#include "traverse/features/matching.h"
#include "traverse/features/opencv_features.h"
#include "traverse/features/surf.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// Random blob texture, roughly like a rock field (8-bit).
cv::Mat Texture(cv::Size size, int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, size.width), uy(0, size.height), us(1.5, 7.0), ua(-70, 70);
  cv::Mat image(size, CV_64F, cv::Scalar(128));
  for (int i = 0; i < count; ++i) {
    const double x0 = ux(rng), y0 = uy(rng), s = us(rng), a = ua(rng);
    const int r = static_cast<int>(5 * s);
    for (int y = std::max(0, static_cast<int>(y0) - r); y <= std::min(size.height - 1, static_cast<int>(y0) + r); ++y) {
      for (int x = std::max(0, static_cast<int>(x0) - r); x <= std::min(size.width - 1, static_cast<int>(x0) + r); ++x) {
        image.at<double>(y, x) += a * std::exp(-((x - x0) * (x - x0) + (y - y0) * (y - y0)) / (2 * s * s));
      }
    }
  }
  cv::Mat out;
  image.convertTo(out, CV_8U);
  return out;
}

// ----------------------------------------------------------------------------
// Factory and options

TEST(FeatureFactory, MakesEveryExtractorByName) {
  struct Expected {
    const char* name;
    DescriptorType type;
    int size;
  };
  for (const Expected& e : {Expected{"surf", DescriptorType::kFloatL2, 64}, Expected{"usurf", DescriptorType::kFloatL2, 64},
                            Expected{"sift", DescriptorType::kFloatL2, 128},
                            Expected{"orb", DescriptorType::kBinaryHamming, 32}}) {
    const std::unique_ptr<FeatureExtractor> x = MakeFeatureExtractor(e.name);
    EXPECT_EQ(x->name(), e.name);
    EXPECT_EQ(x->descriptor_type(), e.type);
    EXPECT_EQ(x->descriptor_size(), e.size);
    const Features f = x->Extract(Texture({200, 160}, 150, 1));
    f.CheckConsistent();
    EXPECT_GT(f.size(), 20) << e.name;
    EXPECT_EQ(f.descriptors.cols, e.size);
    EXPECT_EQ(f.descriptor_type, e.type);
  }
  const std::string message = testing::ErrorMessage([] { MakeFeatureExtractor("akaze"); });
  EXPECT_NE(message.find("MakeFeatureExtractor: name: expected one of"), std::string::npos) << message;
  EXPECT_NE(message.find("akaze"), std::string::npos);
  // "usurf" is SURF with upright forced.
  EXPECT_TRUE(dynamic_cast<const SurfExtractor&>(*MakeFeatureExtractor("usurf")).options().upright);
}

TEST(FeatureOptions, BindToTheCommandLineAndCheck) {
  CLI::App app;
  OptionsBinder binder(&app);
  FeatureOptions options;
  options.Bind(binder);
  const std::vector<std::string> args = {"--orb-max-features", "300", "--surf-upright", "--surf-max-features", "500",
                                         "--surf-hessian-threshold", "0.0004", "--sift-contrast-threshold", "0.03"};
  std::vector<std::string> reversed(args.rbegin(), args.rend());
  app.parse(reversed);
  options.Check();
  EXPECT_TRUE(options.surf.upright);
  EXPECT_EQ(options.surf.max_features, 500);
  EXPECT_DOUBLE_EQ(options.surf.hessian_threshold, 4e-4);
  EXPECT_EQ(options.orb.max_features, 300);
  EXPECT_DOUBLE_EQ(options.sift.contrast_threshold, 0.03);
  const nlohmann::json settings = binder.Settings();
  EXPECT_EQ(settings["surf-max-features"], 500);
  EXPECT_EQ(settings["orb-fast-threshold"], 20);

  // The checks name struct fields; the live binder turns the fields it bound
  // into their flags.
  FeatureOptions bad;
  bad.orb.scale_factor = 1.0;
  EXPECT_EQ(testing::ErrorMessage([&] { bad.Check(); }).rfind("--orb-scale-factor: expected a ratio above 1", 0), 0);
  bad = {};
  bad.sift.edge_threshold = 0.5;
  EXPECT_EQ(testing::ErrorMessage([&] { bad.Check(); }).rfind("--sift-edge-threshold: expected", 0), 0);
  bad = {};
  bad.surf.hessian_threshold = -1.0;
  EXPECT_EQ(testing::ErrorMessage([&] { bad.Check(); }).rfind("--surf-hessian-threshold: expected", 0), 0);
  // MatchOptions is not bound here: the message names the struct and field.
  MatchOptions bad_match;
  bad_match.max_ratio = 1.5f;
  EXPECT_EQ(
      testing::ErrorMessage([&] { bad_match.Check(); }).rfind("MatchOptions: max_ratio: expected a ratio in (0, 1]", 0),
      0);
}

TEST(FeatureOptions, ChecksNameTheFieldWithoutABinder) {
  FeatureOptions bad;
  bad.orb.scale_factor = 1.0;
  EXPECT_EQ(testing::ErrorMessage([&] { bad.Check(); }).rfind("OrbOptions: scale_factor: expected a ratio above 1", 0),
            0);
  bad = {};
  bad.sift.edge_threshold = 0.5;
  EXPECT_EQ(testing::ErrorMessage([&] { bad.Check(); }).rfind("SiftOptions: edge_threshold: expected", 0), 0);
  MatchOptions bad_match;
  bad_match.max_distance = 0.0f;
  EXPECT_EQ(testing::ErrorMessage([&] { bad_match.Check(); }).rfind("MatchOptions: max_distance: expected", 0), 0);
  const BucketingOptions bad_bucketing{.max_per_cell = 0};
  EXPECT_EQ(testing::ErrorMessage([&] { bad_bucketing.Check(); }).rfind("BucketingOptions: max_per_cell: expected", 0),
            0);
  // Each is an OptionError naming its struct and field.
  using testing::OptionErrorField;
  EXPECT_EQ(OptionErrorField([] { SurfOptions{.num_layers = 9}.Check(); }), "SurfOptions.num_layers");
  EXPECT_EQ(OptionErrorField([] { SiftOptions{.sigma = 0.0}.Check(); }), "SiftOptions.sigma");
  EXPECT_EQ(OptionErrorField([] { OrbOptions{.patch_size = 1}.Check(); }), "OrbOptions.patch_size");
  EXPECT_EQ(OptionErrorField([] { MatchOptions{.max_ratio = 0.0f}.Check(); }), "MatchOptions.max_ratio");
  EXPECT_EQ(OptionErrorField([] { BucketingOptions{.cell_height = 0}.Check(); }), "BucketingOptions.cell_height");
  FeatureOptions nested;
  nested.sift.num_octave_layers = 0;
  EXPECT_EQ(OptionErrorField([&] { nested.Check(); }), "SiftOptions.num_octave_layers");
}

TEST(MatchOptions, BindNamesTheFieldsFlags) {
  CLI::App app;
  OptionsBinder binder(&app);
  MatchOptions options;
  options.Bind(binder);
  EXPECT_EQ(binder.FlagFor("MatchOptions", "max_ratio"), "--match-ratio");
  EXPECT_EQ(binder.FlagFor("MatchOptions", "max_distance"), "--match-max-distance");
  options.max_distance = -1.0f;
  EXPECT_EQ(testing::ErrorMessage([&] { options.Check(); }).rfind("--match-max-distance: expected", 0), 0);
}

// ----------------------------------------------------------------------------
// OpenCV wrappers

TEST(OpenCvFeatures, SiftKeypointsConvertToTheCommonRepresentation) {
  const cv::Mat image = Texture({256, 200}, 250, 2);
  std::vector<cv::KeyPoint> cv_kps;
  cv::Mat cv_desc;
  cv::SIFT::create(300)->detectAndCompute(image, cv::noArray(), cv_kps, cv_desc);
  const Features f = SiftExtractor({.max_features = 300}).Extract(image);
  ASSERT_EQ(f.size(), static_cast<int>(cv_kps.size()));
  ASSERT_LE(f.size(), 300 + 5);  // OpenCV keeps ties at the cut
  std::multiset<std::tuple<float, float, float>> expected;
  for (const cv::KeyPoint& k : cv_kps) expected.insert({k.pt.x, k.pt.y, k.size / 2});
  for (int i = 0; i < f.size(); ++i) {
    const Keypoint& kp = f.keypoints[static_cast<size_t>(i)];
    EXPECT_GE(expected.count({kp.pt.x, kp.pt.y, kp.scale}), 1u);  // SIFT repeats a point per orientation
    EXPECT_GE(kp.angle, 0.0f);
    EXPECT_LT(kp.angle, 2 * std::numbers::pi);
    EXPECT_GE(kp.octave, -1);
    EXPECT_LE(kp.octave, 8);
    EXPECT_EQ(kp.laplacian_sign, 0);
    if (i > 0) {
      EXPECT_GE(f.keypoints[static_cast<size_t>(i) - 1].response, kp.response);
    }
  }
  EXPECT_EQ(f.descriptors.type(), CV_32F);
}

TEST(OpenCvFeatures, OrbHonoursItsOptionsAndMask) {
  const cv::Mat image = Texture({320, 240}, 300, 3);
  cv::Mat mask(image.size(), CV_8U, cv::Scalar(0));
  mask(cv::Rect(160, 0, 160, 240)).setTo(255);
  const Features f = OrbExtractor({.max_features = 200}).Extract(image, mask);
  ASSERT_GT(f.size(), 20);
  EXPECT_LE(f.size(), 200);
  EXPECT_EQ(f.descriptors.type(), CV_8U);
  for (const Keypoint& kp : f.keypoints) {
    EXPECT_GE(kp.pt.x, 159.0f);
    EXPECT_GE(kp.octave, 0);
    EXPECT_LT(kp.octave, 8);
  }
}

TEST(OpenCvFeatures, FromCvFeaturesUnpacksOctavesAndAngles) {
  std::vector<cv::KeyPoint> kps = {cv::KeyPoint(10.f, 20.f, 8.f, 90.f, 0.5f, (2 << 8) | 0xFF),
                                   cv::KeyPoint(30.f, 40.f, 4.f, -1.f, 0.9f, (1 << 8) | 1)};
  cv::Mat desc = (cv::Mat_<float>(2, 2) << 1, 2, 3, 4);
  const Features f = FromCvFeatures(kps, desc, DescriptorType::kFloatL2, /*sift_octaves=*/true);
  ASSERT_EQ(f.size(), 2);
  EXPECT_EQ(f.keypoints[0].pt, cv::Point2f(30, 40));  // stronger first
  EXPECT_EQ(f.keypoints[0].octave, 1);
  EXPECT_EQ(f.keypoints[0].angle, 0.0f);  // -1: no orientation
  EXPECT_EQ(f.keypoints[1].octave, -1);   // upsampled base octave
  EXPECT_NEAR(f.keypoints[1].angle, std::numbers::pi / 2, 1e-6);
  EXPECT_EQ(f.keypoints[0].layer, 1);
  EXPECT_EQ(f.keypoints[1].layer, 2);
  EXPECT_EQ(f.keypoints[1].scale, 4.0f);
  EXPECT_EQ(f.descriptors.at<float>(0, 0), 3.0f);  // rows follow the keypoints
  const cv::KeyPoint back = ToCvKeyPoint(f.keypoints[1]);
  EXPECT_FLOAT_EQ(back.size, 8.0f);
  EXPECT_NEAR(back.angle, 90.0f, 1e-4);
}

// ----------------------------------------------------------------------------
// Detect and Describe as separate steps

// Rows of `b` that differ from the same rows of `a` (bitwise).
int DifferingRows(const cv::Mat& a, const cv::Mat& b) {
  EXPECT_EQ(a.size(), b.size());
  EXPECT_EQ(a.type(), b.type());
  int n = 0;
  for (int r = 0; r < std::min(a.rows, b.rows); ++r) {
    const cv::Mat ra = a.row(r), rb = b.row(r);
    n += std::memcmp(ra.data, rb.data, ra.cols * ra.elemSize()) != 0 ? 1 : 0;
  }
  return n;
}

void ExpectSameKeypoints(const std::vector<Keypoint>& a, const std::vector<Keypoint>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].pt, b[i].pt) << i;
    EXPECT_EQ(a[i].scale, b[i].scale) << i;
    EXPECT_EQ(a[i].angle, b[i].angle) << i;
    EXPECT_EQ(a[i].response, b[i].response) << i;
    EXPECT_EQ(a[i].octave, b[i].octave) << i;
    EXPECT_EQ(a[i].layer, b[i].layer) << i;
  }
}

// Detect then Describe gives Extract's features, for every extractor; the
// descriptors bit for bit (opencv_features.h: the angle's round trip
// through radians could change a SIFT or ORB descriptor, and on this image
// changes none).
TEST(DetectDescribe, TwoStepsAreExtract) {
  const cv::Mat image = Texture({320, 240}, 300, 5);
  for (const char* name : {"surf", "usurf", "sift", "orb"}) {
    SCOPED_TRACE(name);
    const std::unique_ptr<FeatureExtractor> x = MakeFeatureExtractor(name);
    const Features whole = x->Extract(image);
    const Features steps = x->Describe(image, x->Detect(image));
    ASSERT_GT(whole.size(), 50);
    ExpectSameKeypoints(whole.keypoints, steps.keypoints);
    EXPECT_EQ(DifferingRows(whole.descriptors, steps.descriptors), 0);
  }
}

// What the VO does: bucket the detections, describe only the kept ones.
// Each kept keypoint gets the descriptor it has among all of them; for SIFT
// also when no kept keypoint is from the upsampled base octave, where
// OpenCV's compute would otherwise start its scale space an octave higher.
TEST(DetectDescribe, ASubsetIsDescribedAsInTheWhole) {
  const cv::Mat image = Texture({320, 240}, 300, 6);
  for (const char* name : {"surf", "usurf", "sift", "orb"}) {
    SCOPED_TRACE(name);
    const std::unique_ptr<FeatureExtractor> x = MakeFeatureExtractor(name);
    const Features whole = x->Extract(image);
    std::vector<int> kept = BucketFeatures(whole.keypoints, image.size(), {.cell_width = 48, .cell_height = 48,
                                                                            .max_per_cell = 2});
    const Features subset = x->Describe(image, SelectKeypoints(x->Detect(image), kept));
    const Features expected = SelectFeatures(whole, kept);
    ExpectSameKeypoints(expected.keypoints, subset.keypoints);
    EXPECT_EQ(DifferingRows(expected.descriptors, subset.descriptors), 0);

    std::vector<int> coarse;  // SIFT: none from octave -1
    for (int i = 0; i < whole.size(); ++i) {
      if (whole.keypoints[static_cast<size_t>(i)].octave >= 1) coarse.push_back(i);
    }
    ASSERT_FALSE(coarse.empty());
    const Features coarse_only = x->Describe(image, SelectKeypoints(whole.keypoints, coarse));
    EXPECT_EQ(DifferingRows(SelectFeatures(whole, coarse).descriptors, coarse_only.descriptors), 0);
  }
}

TEST(DetectDescribe, NothingToDescribe) {
  const cv::Mat image = Texture({160, 120}, 80, 7);
  for (const char* name : {"surf", "sift", "orb"}) {
    const std::unique_ptr<FeatureExtractor> x = MakeFeatureExtractor(name);
    const Features f = x->Describe(image, {});
    EXPECT_TRUE(f.empty()) << name;
    EXPECT_EQ(f.descriptors.cols, x->descriptor_size()) << name;
    f.CheckConsistent();
  }
}

TEST(DetectDescribe, OrbDropsKeypointsAtTheBorderAndKeepsTheOrder) {
  const cv::Mat image = Texture({320, 240}, 300, 8);
  const OrbExtractor orb;
  std::vector<Keypoint> k = orb.Detect(image);
  ASSERT_GT(k.size(), 10u);
  k.resize(10);
  Keypoint border = k[3];
  border.pt = {3.0f, 100.0f};  // inside edge_threshold (31 px)
  k.insert(k.begin() + 4, border);
  const Features f = orb.Describe(image, k);
  ASSERT_EQ(f.size(), 10);
  for (size_t i = 0; i < 10; ++i) EXPECT_EQ(f.keypoints[i].pt, k[i < 4 ? i : i + 1].pt) << i;
  f.CheckConsistent();
}

TEST(DetectDescribe, SelectKeypoints) {
  std::vector<Keypoint> k(4);
  for (int i = 0; i < 4; ++i) k[static_cast<size_t>(i)].response = static_cast<float>(i);
  const std::vector<Keypoint> s = SelectKeypoints(k, {3, 1});
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].response, 3.0f);
  EXPECT_EQ(s[1].response, 1.0f);
}

// ----------------------------------------------------------------------------
// Bucketing

TEST(Bucketing, KeepsTheStrongestPerCell) {
  // 4 × 3 cells of 50 px over a 200 × 150 image, 10 keypoints per cell with
  // responses 0..9 (shuffled order).
  std::vector<Keypoint> kps;
  std::mt19937 rng(4);
  for (int cy = 0; cy < 3; ++cy) {
    for (int cx = 0; cx < 4; ++cx) {
      for (int k = 0; k < 10; ++k) {
        Keypoint kp;
        kp.pt = cv::Point2f(cx * 50 + 5 + 4 * k, cy * 50 + 10 + 3 * k);
        kp.response = static_cast<float>(k);
        kps.push_back(kp);
      }
    }
  }
  std::shuffle(kps.begin(), kps.end(), rng);
  const std::vector<int> kept = BucketFeatures(kps, {200, 150}, {.cell_width = 50, .cell_height = 50, .max_per_cell = 3});
  ASSERT_EQ(kept.size(), 12u * 3u);
  EXPECT_TRUE(std::is_sorted(kept.begin(), kept.end()));
  std::map<std::pair<int, int>, int> per_cell;
  for (int i : kept) {
    const Keypoint& kp = kps[static_cast<size_t>(i)];
    EXPECT_GE(kp.response, 7.0f);  // the top three of 0..9
    ++per_cell[{static_cast<int>(kp.pt.x) / 50, static_cast<int>(kp.pt.y) / 50}];
  }
  EXPECT_EQ(per_cell.size(), 12u);
  for (const auto& [cell, count] : per_cell) EXPECT_EQ(count, 3);

  // Ties keep the lower index; points outside go to the border cells.
  const std::vector<cv::Point2f> points = {{-10, -10}, {1, 1}, {500, 500}, {199, 149}};
  const std::vector<int> tie = BucketFeatures(points, {1.0f, 1.0f, 1.0f, 1.0f}, {200, 150},
                                              {.cell_width = 100, .cell_height = 75, .max_per_cell = 1});
  EXPECT_EQ(tie, (std::vector<int>{0, 2}));
  EXPECT_NE(testing::ErrorMessage([&] { BucketFeatures(points, {1, 1, 1, 1}, {200, 150}, {.max_per_cell = 0}); })
                .find("max_per_cell"),
            std::string::npos);
}

TEST(Bucketing, SelectAndStrongestKeepDescriptorsAligned) {
  Features f;
  f.descriptors = cv::Mat(5, 3, CV_32F);
  for (int i = 0; i < 5; ++i) {
    Keypoint kp;
    kp.response = static_cast<float>((i * 3) % 5);  // 0 3 1 4 2
    f.keypoints.push_back(kp);
    f.descriptors.row(i).setTo(static_cast<float>(i));
  }
  const std::vector<int> strongest = StrongestFeatures(f.keypoints, 3);
  EXPECT_EQ(strongest, (std::vector<int>{3, 1, 4}));
  EXPECT_EQ(StrongestFeatures(f.keypoints, 0).size(), 5u);
  const Features s = SelectFeatures(f, strongest);
  ASSERT_EQ(s.size(), 3);
  EXPECT_EQ(s.descriptors.at<float>(0, 2), 3.0f);
  EXPECT_EQ(s.descriptors.at<float>(2, 0), 4.0f);
  EXPECT_EQ(s.keypoints[1].response, 3.0f);
}

// ----------------------------------------------------------------------------
// Matching

// Features with the given positions and random unit (float) or random binary
// descriptors.
Features RandomFeatures(int n, DescriptorType type, int dims, uint32_t seed, cv::Size area = {640, 480}) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> ux(0, area.width), uy(0, area.height);
  Features f;
  f.descriptor_type = type;
  for (int i = 0; i < n; ++i) {
    Keypoint kp;
    kp.pt = {ux(rng), uy(rng)};
    kp.laplacian_sign = (rng() & 1) ? 1 : -1;
    f.keypoints.push_back(kp);
  }
  if (type == DescriptorType::kFloatL2) {
    f.descriptors.create(n, dims, CV_32F);
    cv::RNG(seed).fill(f.descriptors, cv::RNG::NORMAL, 0, 1);
    for (int i = 0; i < n; ++i) cv::normalize(f.descriptors.row(i), f.descriptors.row(i));
  } else {
    f.descriptors.create(n, dims, CV_8U);
    cv::RNG(seed).fill(f.descriptors, cv::RNG::UNIFORM, 0, 256);
  }
  return f;
}

// `b` = a copy of `a` with noise on the descriptors and moved keypoints.
Features Perturbed(const Features& a, float descriptor_noise, cv::Point2f shift, uint32_t seed) {
  Features b = a;
  b.descriptors = a.descriptors.clone();
  std::mt19937 rng(seed);
  for (Keypoint& kp : b.keypoints) kp.pt += shift;
  if (a.descriptor_type == DescriptorType::kFloatL2) {
    cv::Mat noise(a.descriptors.size(), CV_32F);
    cv::RNG(seed).fill(noise, cv::RNG::NORMAL, 0, descriptor_noise);
    b.descriptors += noise;
  } else {
    // Flip a few bits per row.
    for (int i = 0; i < b.size(); ++i) {
      for (int k = 0; k < static_cast<int>(descriptor_noise); ++k) {
        const int bit = static_cast<int>(rng() % (8 * b.descriptors.cols));
        b.descriptors.at<uint8_t>(i, bit / 8) ^= static_cast<uint8_t>(1u << (bit % 8));
      }
    }
  }
  return b;
}

// Brute-force reference of the definition in matching.h, over the candidate
// pairs `allowed(q, t)`, with exact distances in double.
std::vector<Match> Reference(const Features& q, const Features& t, const MatchOptions& o,
                             const std::function<bool(int, int)>& allowed) {
  const auto distance = [&](int i, int j) {
    if (q.descriptor_type == DescriptorType::kFloatL2) return cv::norm(q.descriptors.row(i), t.descriptors.row(j), cv::NORM_L2);
    return cv::norm(q.descriptors.row(i), t.descriptors.row(j), cv::NORM_HAMMING);
  };
  const auto ok = [&](int i, int j) {
    const int a = q.keypoints[static_cast<size_t>(i)].laplacian_sign, b = t.keypoints[static_cast<size_t>(j)].laplacian_sign;
    if (o.use_laplacian_sign && a != 0 && b != 0 && a != b) return false;
    return allowed(i, j);
  };
  std::vector<int> best_query(static_cast<size_t>(t.size()), -1);
  std::vector<double> best_query_d(static_cast<size_t>(t.size()), kInf);
  for (int i = 0; i < q.size(); ++i) {
    for (int j = 0; j < t.size(); ++j) {
      if (!ok(i, j)) continue;
      const double d = distance(i, j);
      if (d < best_query_d[static_cast<size_t>(j)]) {
        best_query_d[static_cast<size_t>(j)] = d;
        best_query[static_cast<size_t>(j)] = i;
      }
    }
  }
  std::vector<Match> out;
  for (int i = 0; i < q.size(); ++i) {
    double d1 = kInf, d2 = kInf;
    int t1 = -1;
    for (int j = 0; j < t.size(); ++j) {
      if (!ok(i, j)) continue;
      const double d = distance(i, j);
      if (d < d1) {
        d2 = d1;
        d1 = d;
        t1 = j;
      } else if (d < d2) {
        d2 = d;
      }
    }
    if (t1 < 0) continue;
    if (o.mutual && best_query[static_cast<size_t>(t1)] != i) continue;
    if (o.max_ratio < 1.0f && !(d1 < o.max_ratio * d2)) continue;
    if (!(d1 <= o.max_distance)) continue;
    out.push_back({i, t1, static_cast<float>(d1), static_cast<float>(d2)});
  }
  return out;
}

void ExpectSameMatches(const std::vector<Match>& got, const std::vector<Match>& expected) {
  ASSERT_EQ(got.size(), expected.size());
  for (size_t k = 0; k < got.size(); ++k) {
    EXPECT_EQ(got[k].query, expected[k].query);
    EXPECT_EQ(got[k].train, expected[k].train);
    EXPECT_NEAR(got[k].distance, expected[k].distance, 1e-4 * std::max(1.0f, expected[k].distance));
    if (std::isinf(expected[k].second_distance)) {
      EXPECT_TRUE(std::isinf(got[k].second_distance));
    } else {
      EXPECT_NEAR(got[k].second_distance, expected[k].second_distance, 1e-3 * std::max(1.0f, expected[k].second_distance));
    }
  }
}

TEST(Matching, FloatMatchesEqualTheBruteForceReference) {
  const Features a = RandomFeatures(700, DescriptorType::kFloatL2, 64, 5);
  const Features b = Perturbed(a, 0.03f, {0, 0}, 6);
  Features b_mixed = b;  // plus unrelated features
  const Features extra = RandomFeatures(300, DescriptorType::kFloatL2, 64, 7);
  cv::vconcat(b.descriptors, extra.descriptors, b_mixed.descriptors);
  b_mixed.keypoints.insert(b_mixed.keypoints.end(), extra.keypoints.begin(), extra.keypoints.end());
  for (const MatchOptions& o : {MatchOptions{}, MatchOptions{.max_ratio = 1.0f, .mutual = false},
                                MatchOptions{.max_ratio = 0.6f, .mutual = true, .max_distance = 0.3f},
                                MatchOptions{.use_laplacian_sign = false, .num_threads = 3}}) {
    const std::vector<Match> got = MatchDescriptors(a, b_mixed, o);
    ExpectSameMatches(got, Reference(a, b_mixed, o, [](int, int) { return true; }));
  }
  // With small noise every feature finds its copy.
  const std::vector<Match> m = MatchDescriptors(a, b_mixed, {});
  EXPECT_GT(m.size(), 690u);
  for (const Match& x : m) EXPECT_EQ(x.query, x.train);
}

TEST(Matching, SiftSizedAndOddDescriptorsToo) {
  for (int dims : {128, 37}) {
    const Features a = RandomFeatures(200, DescriptorType::kFloatL2, dims, 8);
    const Features b = Perturbed(a, 0.05f, {0, 0}, 9);
    ExpectSameMatches(MatchDescriptors(a, b, {}), Reference(a, b, {}, [](int, int) { return true; }));
  }
}

TEST(Matching, BinaryHammingDistancesAreExactBitCounts) {
  const Features a = RandomFeatures(400, DescriptorType::kBinaryHamming, 32, 10);
  const Features b = Perturbed(a, 6.0f, {0, 0}, 11);
  const std::vector<Match> m = MatchDescriptors(a, b, {});
  ExpectSameMatches(m, Reference(a, b, {}, [](int, int) { return true; }));
  EXPECT_GT(m.size(), 395u);
  for (const Match& x : m) {
    EXPECT_EQ(x.query, x.train);
    EXPECT_EQ(x.distance, static_cast<float>(cv::norm(a.descriptors.row(x.query), b.descriptors.row(x.train), cv::NORM_HAMMING)));
    EXPECT_LE(x.distance, 6.0f);
  }
  const Features odd_a = RandomFeatures(100, DescriptorType::kBinaryHamming, 13, 12);
  const Features odd_b = Perturbed(odd_a, 3.0f, {0, 0}, 13);
  ExpectSameMatches(MatchDescriptors(odd_a, odd_b, {}), Reference(odd_a, odd_b, {}, [](int, int) { return true; }));
}

// Hand-made cases: ambiguity, the mutual check, Laplacian signs.
Features Points1D(const std::vector<float>& values, const std::vector<int>& signs = {}) {
  Features f;
  f.descriptors.create(static_cast<int>(values.size()), 1, CV_32F);
  for (size_t i = 0; i < values.size(); ++i) {
    f.descriptors.at<float>(static_cast<int>(i), 0) = values[i];
    Keypoint kp;
    kp.laplacian_sign = signs.empty() ? 0 : signs[i];
    f.keypoints.push_back(kp);
  }
  return f;
}

TEST(Matching, RatioTestRejectsAmbiguousMatches) {
  const Features q = Points1D({0.0f, 10.0f});
  const Features t = Points1D({1.0f, -1.05f, 10.5f, 20.0f});  // q0 is ambiguous (1.0 vs 1.05)
  const std::vector<Match> m = MatchDescriptors(q, t, {.max_ratio = 0.8f, .mutual = false});
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].query, 1);
  EXPECT_EQ(m[0].train, 2);
  EXPECT_NEAR(m[0].distance, 0.5f, 1e-6);
  EXPECT_NEAR(m[0].second_distance, 9.0f, 1e-5);  // t0 at 1.0
  const std::vector<Match> off = MatchDescriptors(q, t, {.max_ratio = 1.0f, .mutual = false});
  ASSERT_EQ(off.size(), 2u);
  EXPECT_EQ(off[0].train, 0);
  // Exact ties never pass a ratio test below 1.
  EXPECT_TRUE(MatchDescriptors(Points1D({0.0f}), Points1D({1.0f, -1.0f}), {.mutual = false}).empty());
}

TEST(Matching, MutualCheckKeepsOnlyTheClosestClaimant) {
  const Features q = Points1D({0.0f, 0.3f, 5.0f});
  const Features t = Points1D({0.25f, 5.1f, 100.0f});  // q0 and q1 both prefer t0; t0 prefers q1
  const std::vector<Match> mutual = MatchDescriptors(q, t, {.max_ratio = 1.0f, .mutual = true});
  ASSERT_EQ(mutual.size(), 2u);
  EXPECT_EQ(mutual[0].query, 1);
  EXPECT_EQ(mutual[0].train, 0);
  EXPECT_EQ(mutual[1].query, 2);
  EXPECT_EQ(MatchDescriptors(q, t, {.max_ratio = 1.0f, .mutual = false}).size(), 3u);
}

TEST(Matching, OppositeLaplacianSignsNeverPair) {
  const Features q = Points1D({0.0f, 3.0f}, {1, -1});
  const Features t = Points1D({0.1f, 1.0f, 3.0f}, {-1, 1, -1});
  const std::vector<Match> gated = MatchDescriptors(q, t, {.max_ratio = 1.0f});
  ASSERT_EQ(gated.size(), 2u);
  EXPECT_EQ(gated[0].train, 1);  // t0 is closer but dark-vs-bright
  EXPECT_EQ(gated[1].train, 2);
  const std::vector<Match> ungated = MatchDescriptors(q, t, {.max_ratio = 1.0f, .use_laplacian_sign = false});
  EXPECT_EQ(ungated[0].train, 0);
}

TEST(Matching, EmptyInputsGiveNoMatches) {
  const Features a = RandomFeatures(10, DescriptorType::kFloatL2, 64, 14);
  Features empty;
  empty.descriptors.create(0, 64, CV_32F);
  EXPECT_TRUE(MatchDescriptors(a, empty, {}).empty());
  EXPECT_TRUE(MatchDescriptors(empty, a, {}).empty());
  EXPECT_TRUE(MatchStereo(empty, a, {}, {}).empty());
}

TEST(ConstrainedMatching, StereoBandEqualsBruteForceRestrictedToTheBand) {
  // Left features, and right features at disparities 5..60 px with small row
  // errors, plus distractors (some inside the band).
  const Features left = RandomFeatures(800, DescriptorType::kFloatL2, 64, 15);
  Features right = Perturbed(left, 0.05f, {0, 0}, 16);
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> disparity(5.0f, 60.0f), row(-0.8f, 0.8f);
  for (Keypoint& kp : right.keypoints) kp.pt += cv::Point2f(-disparity(rng), row(rng));
  const Features extra = RandomFeatures(400, DescriptorType::kFloatL2, 64, 18);
  cv::vconcat(right.descriptors, extra.descriptors, right.descriptors);
  right.keypoints.insert(right.keypoints.end(), extra.keypoints.begin(), extra.keypoints.end());

  const StereoMatchConstraint band{.max_row_difference = 1.0f, .min_disparity = 2.0f, .max_disparity = 64.0f};
  const auto in_band = [&](int q, int t) {
    const cv::Point2f& l = left.keypoints[static_cast<size_t>(q)].pt;
    const cv::Point2f& r = right.keypoints[static_cast<size_t>(t)].pt;
    return std::fabs(l.y - r.y) <= band.max_row_difference && l.x - r.x >= band.min_disparity &&
           l.x - r.x <= band.max_disparity;
  };
  for (const MatchOptions& o : {MatchOptions{}, MatchOptions{.max_ratio = 1.0f, .mutual = false, .num_threads = 2}}) {
    const std::vector<Match> got = MatchStereo(left, right, band, o);
    ExpectSameMatches(got, Reference(left, right, o, in_band));
    for (const Match& m : got) EXPECT_TRUE(in_band(m.query, m.train));
  }
  // The band admits every true partner; the unconstrained matcher, facing
  // every distractor, cannot do better.
  const std::vector<Match> got = MatchStereo(left, right, band, {});
  int correct = 0;
  for (const Match& m : got) correct += m.query == m.train;
  EXPECT_GT(correct, 780);
  EXPECT_GE(correct, static_cast<int>(MatchDescriptors(left, right, {}).size()) - 5);
}

TEST(ConstrainedMatching, MotionPriorEqualsBruteForceRestrictedToTheRadius) {
  const Features prev = RandomFeatures(900, DescriptorType::kBinaryHamming, 32, 19);
  const Features cur = Perturbed(prev, 20.0f, {3.0f, -2.0f}, 20);
  std::vector<cv::Point2f> predicted;
  std::mt19937 rng(21);
  std::normal_distribution<float> err(0.0f, 4.0f);
  for (const Keypoint& kp : prev.keypoints) predicted.push_back(kp.pt + cv::Point2f(3.0f + err(rng), -2.0f + err(rng)));
  predicted[5] = {std::nanf(""), 0.0f};  // no prediction: no candidates
  const float radius = 12.0f;
  const auto within = [&](int q, int t) {
    if (!std::isfinite(predicted[static_cast<size_t>(q)].x)) return false;
    const cv::Point2f d = cur.keypoints[static_cast<size_t>(t)].pt - predicted[static_cast<size_t>(q)];
    return d.x * d.x + d.y * d.y <= radius * radius;
  };
  for (const MatchOptions& o : {MatchOptions{}, MatchOptions{.max_ratio = 0.9f, .mutual = false}}) {
    const std::vector<Match> got = MatchWithPrior(prev, cur, predicted, radius, o);
    ExpectSameMatches(got, Reference(prev, cur, o, within));
    for (const Match& m : got) EXPECT_TRUE(within(m.query, m.train));
    for (const Match& m : got) EXPECT_NE(m.query, 5);
  }
}

TEST(ConstrainedMatching, RegionsWithAPredicate) {
  const Features a = RandomFeatures(300, DescriptorType::kFloatL2, 64, 22, {200, 200});
  const Features b = Perturbed(a, 0.2f, {1.0f, 1.0f}, 23);
  std::vector<cv::Rect2f> regions;
  for (const Keypoint& kp : a.keypoints) regions.emplace_back(kp.pt.x - 10.0f, kp.pt.y - 4.0f, 20.0f, 8.0f);
  regions[0] = cv::Rect2f(0, 0, -1, 5);  // invalid: no candidates
  const auto accept = [](int q, int t) { return (q + t) % 3 != 1; };
  const auto allowed = [&](int q, int t) {
    if (q == 0) return false;
    const cv::Rect2f& r = regions[static_cast<size_t>(q)];
    const cv::Point2f& p = b.keypoints[static_cast<size_t>(t)].pt;
    return p.x >= r.x && p.x <= r.x + r.width && p.y >= r.y && p.y <= r.y + r.height && accept(q, t);
  };
  const std::vector<Match> got = MatchInRegions(a, b, regions, {}, accept);
  ExpectSameMatches(got, Reference(a, b, {}, allowed));
  EXPECT_GT(got.size(), 100u);
}

}  // namespace
}  // namespace traverse
