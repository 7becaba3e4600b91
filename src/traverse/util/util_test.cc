#include <gtest/gtest.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <cmath>
#include <numbers>
#include <numeric>
#include <random>
#include <vector>

#include "test_support.h"
#include "traverse/util/atomic_file.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"
#include "traverse/util/progress.h"
#include "traverse/util/random.h"
#include "traverse/util/text.h"
#include "traverse/util/thread_pool.h"

namespace traverse {
namespace {

TEST(Error, MessageNamesFileLineFieldAndExpectation) {
  const Error e("calib.txt", 3, "P1", "12 numbers, got 11");
  EXPECT_STREQ(e.what(), "calib.txt:3: P1: expected 12 numbers, got 11");
  EXPECT_EQ(e.file(), "calib.txt");
  EXPECT_EQ(e.line(), 3);
  EXPECT_EQ(e.field(), "P1");
  const Error no_line("dataset.json", "cameras[0].fx", "a positive number");
  EXPECT_STREQ(no_line.what(), "dataset.json: cameras[0].fx: expected a positive number");
}

TEST(CheckDeathTest, AbortsWithFileAndLine) {
  const int width = -1;
  EXPECT_DEATH({ TRV_CHECK_GT(width, 0) << "image width"; }, "util_test.cc:[0-9]+: check failed: .*image width");
}

TEST(Text, ParseDoubleAcceptsNumbersAndRejectsJunk) {
  EXPECT_DOUBLE_EQ(ParseDouble(" 1.5e-3 ", "f", 1, "x"), 1.5e-3);
  EXPECT_DOUBLE_EQ(ParseDouble("+2", "f", 1, "x"), 2.0);
  EXPECT_THROW(ParseDouble("1.5x", "f", 1, "x"), Error);
  EXPECT_THROW(ParseDouble("", "f", 1, "x"), Error);
  EXPECT_THROW(ParseDouble("nan", "f", 1, "x"), Error);
  EXPECT_THROW(ParseDouble("inf", "f", 1, "x"), Error);
  try {
    ParseDouble("abc", "poses.tum", 7, "tx");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "poses.tum:7: tx: expected a number, got 'abc'");
  }
  EXPECT_EQ(ParseInt("42", "f", 1, "i"), 42);
  EXPECT_THROW(ParseInt("4.2", "f", 1, "i"), Error);
}

TEST(Text, SplitAndLines) {
  const auto w = SplitWhitespace("  a\tbb   c ");
  ASSERT_EQ(w.size(), 3u);
  EXPECT_EQ(w[1], "bb");
  const auto c = SplitOn("1, ,3", ',');
  ASSERT_EQ(c.size(), 3u);
  EXPECT_EQ(c[1], "");
  LineReader reader("a\r\nb\n\nc");
  std::string_view line;
  std::vector<std::string> lines;
  while (reader.Next(&line)) lines.emplace_back(line);
  EXPECT_EQ(lines, (std::vector<std::string>{"a", "b", "", "c"}));
  EXPECT_EQ(reader.line_number(), 4);
}

TEST(AtomicFile, CommitRenamesAndKeepsExtension) {
  testing::TempDir dir;
  const auto path = dir / "radargram.png";
  AtomicFile file(path);
  EXPECT_EQ(file.temp_path().extension(), ".png");
  EXPECT_EQ(file.temp_path().parent_path(), dir.path());
  file.stream() << "data";
  EXPECT_FALSE(std::filesystem::exists(path));
  file.Commit();
  EXPECT_TRUE(std::filesystem::exists(path));
  EXPECT_EQ(ReadFileBytes(path), "data");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), {}), 1);
}

TEST(AtomicFile, UncommittedWriteLeavesNothingAndKeepsOldFile) {
  testing::TempDir dir;
  const auto path = dir / "trajectory.tum";
  WriteFileAtomic(path, "old");
  {
    AtomicFile file(path);
    file.stream() << "half-written";
    // An exception or early return: never committed.
  }
  EXPECT_EQ(ReadFileBytes(path), "old");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), {}), 1);
}

TEST(AtomicFile, UnwritableLocationThrows) {
  EXPECT_THROW(WriteFileAtomic("/nonexistent-dir/x.txt", "x"), Error);
}

TEST(ThreadPool, RunsTasksAndReturnsResults) {
  ThreadPool pool(3);
  std::vector<std::future<int>> results;
  for (int i = 0; i < 50; ++i) results.push_back(pool.Submit([i] { return i * i; }));
  int sum = 0;
  for (auto& r : results) sum += r.get();
  EXPECT_EQ(sum, 40425);  // sum of i^2 for i < 50
}

TEST(ThreadPool, ParallelForIsIndependentOfThreadCount) {
  std::vector<double> a(1000), b(1000);
  ParallelFor(0, 1000, 1, [&](int64_t i) { a[static_cast<size_t>(i)] = std::sin(0.01 * static_cast<double>(i)); });
  ParallelFor(0, 1000, 4, [&](int64_t i) { b[static_cast<size_t>(i)] = std::sin(0.01 * static_cast<double>(i)); });
  EXPECT_EQ(a, b);
  EXPECT_THROW(ParallelFor(0, 10, 2, [](int64_t i) { if (i == 7) throw std::runtime_error("x"); }),
               std::runtime_error);
}

TEST(Progress, PlainLinesAtEveryTenPercent) {
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  {
    Progress p("render", 20, Progress::Mode::kLines, out);
    for (int i = 0; i < 20; ++i) p.Advance();
    p.Finish();
  }
  {  // Work that failed half-way: no "done" line.
    Progress p("failed", 20, Progress::Mode::kLines, out);
    for (int i = 0; i < 10; ++i) p.Advance();
  }
  std::rewind(out);
  char buf[4096];
  const size_t n = std::fread(buf, 1, sizeof(buf), out);
  std::fclose(out);
  const std::string text(buf, n);
  EXPECT_NE(text.find("render: 2/20 (10%)"), std::string::npos) << text;
  EXPECT_NE(text.find("render: 20/20 (100%) done"), std::string::npos) << text;
  // The first step (5 %), each of 10 %..90 %, and the final line; then
  // the failed run's 5 % .. 50 %, without a final line.
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 11 + 6);
  EXPECT_EQ(text.find("failed: 10/20 (50%) done"), std::string::npos) << text;
  EXPECT_NE(text.find("render: 1/20 (5%)"), std::string::npos) << text;
}

TEST(OptionsBinder, HelpDefaultsAndSettingsComeFromOneBinding) {
  struct Options {
    double threshold = 0.02;
    int iterations = 500;
    bool verbose = false;
    std::vector<double> lengths{5, 10};
    void Bind(OptionsBinder& b) {
      b.Add("threshold", &threshold, "inlier threshold [m]");
      b.Add("iterations", &iterations, "maximum iterations");
      b.AddFlag("verbose", &verbose, "talk more");
      b.Add("lengths", &lengths, "segment lengths [m]")->delimiter(',');
    }
  } options;
  CLI::App app;
  OptionsBinder binder(&app);
  options.Bind(binder);
  const std::string help = app.help();
  EXPECT_NE(help.find("--threshold"), std::string::npos);
  EXPECT_NE(help.find("0.02"), std::string::npos);
  const char* argv[] = {"prog", "--iterations", "7", "--verbose", "--lengths", "1,2,3"};
  app.parse(6, argv);
  const nlohmann::json s = binder.Settings();
  EXPECT_EQ(s["iterations"], 7);
  EXPECT_EQ(s["threshold"], 0.02);
  EXPECT_EQ(s["verbose"], true);
  EXPECT_EQ(s["lengths"], nlohmann::json({1.0, 2.0, 3.0}));
}


// The sequences are part of the results (a simulated dataset is a function of
// its seed): these literals pin them, so any change of an algorithm fails here.
TEST(Random, SplitMix64MatchesTheReferenceSequence) {
  // Vigna's splitmix64.c started at state 0 returns 0xE220A8397B1DCDAF first.
  EXPECT_EQ(SplitMix64(0), 0xE220A8397B1DCDAFULL);
  EXPECT_EQ(SplitMix64(0), Mix64(kGoldenGamma));
  EXPECT_EQ(Mix64(0), 0u);  // the finaliser alone maps 0 to 0
  EXPECT_EQ(Mix64(1), 0x5692161D100B05E5ULL);
  EXPECT_EQ(Mix64(42), 0xA759EA27D4727622ULL);
  EXPECT_EQ(SplitMix64(42), 0xBDD732262FEB6E95ULL);
  // StreamSeed(seed, k) is the (k+1)-th output of a splitmix64 generator at `seed`.
  EXPECT_EQ(StreamSeed(42, 0), 0xBDD732262FEB6E95ULL);
  EXPECT_EQ(StreamSeed(42, 7), 0xCCF635EE9E9E2FA4ULL);
  uint64_t state = 42;
  for (uint64_t k = 0; k < 8; ++k) {
    EXPECT_EQ(StreamSeed(42, k), Mix64(state += kGoldenGamma)) << k;
  }
}

TEST(Random, UniformsFromBitsAreExactAndInRange) {
  EXPECT_EQ(UniformFromBits(0), 0.0);
  EXPECT_EQ(UniformFromBits(~uint64_t{0}), 1.0 - 0x1.0p-53);
  EXPECT_EQ(UniformFromBits(uint64_t{1} << 63), 0.5);
  EXPECT_EQ(UniformNonzeroFromBits(0), 0x1.0p-53);
  EXPECT_EQ(UniformNonzeroFromBits(~uint64_t{0}), 1.0);
  EXPECT_EQ(UniformFromBits(0x7FF), 0.0);  // the low 11 bits are not used
}

TEST(Random, RngPinsItsFirstValues) {
  // The engine is std::mt19937_64, whose output the standard fixes.
  std::mt19937_64 standard;
  standard.discard(9999);
  EXPECT_EQ(standard(), 9981545732273789042ULL);
  Rng bits(42);
  EXPECT_EQ(bits.Bits(), 0xC151DF7D6EE5E2D6ULL);
  EXPECT_EQ(bits.Bits(), 0xA3978FB9B92502A8ULL);
  EXPECT_EQ(bits.Bits(), 0xC08C967F0E5E7B0AULL);

  Rng uniform(42);
  EXPECT_EQ(uniform.Uniform(), 0.75515553295453897);
  EXPECT_EQ(uniform.Uniform(), 0.63903139385469743);
  EXPECT_EQ(uniform.Uniform(), 0.7521452007480266);

  Rng index(42);
  for (const uint64_t expected : {7, 6, 7, 1, 9}) EXPECT_EQ(index.UniformIndex(10), expected);
  std::mt19937_64 engine(42);
  Rng same(42);
  for (int k = 0; k < 100; ++k) EXPECT_EQ(UniformIndex(engine, 1000 + k), same.UniformIndex(1000 + k)) << k;

  // Normals go through std::log, std::cos, std::sin: equal to a few ulps.
  Rng normal(42);
  EXPECT_DOUBLE_EQ(normal.Normal(), -0.48121769980184492);
  EXPECT_DOUBLE_EQ(normal.Normal(), -0.57453687389830566);  // the spare of the first transform
  EXPECT_DOUBLE_EQ(normal.Normal(), 0.49458385623521345);
  EXPECT_DOUBLE_EQ(normal.Normal(), 0.57012155220737393);
}

TEST(Random, NormalIsBoxMullerOfTwoDrawsWithTheSpareKept) {
  std::mt19937_64 engine(7);
  const double u1 = UniformNonzeroFromBits(engine());
  const double u2 = UniformFromBits(engine());
  const double u3 = UniformFromBits(engine());
  const auto [first, second] = BoxMuller(u1, u2);
  Rng rng(7);
  EXPECT_EQ(rng.Normal(), first);
  EXPECT_EQ(rng.Uniform(), u3);  // a uniform between the two leaves the spare in place
  EXPECT_EQ(rng.Normal(), second);
  EXPECT_DOUBLE_EQ(BoxMuller(0.25, 0.125).first, std::sqrt(-2.0 * std::log(0.25)) * std::cos(0.25 * std::numbers::pi));
  EXPECT_EQ(BoxMuller(1.0, 0.3).first, 0.0);  // u1 = 1: radius 0
}

TEST(Random, CounterNormalsPinTheirValues) {
  EXPECT_DOUBLE_EQ(NormalFromHash(SplitMix64(42)), -0.42776734689081897);
  EXPECT_DOUBLE_EQ(NormalFromHash(0), 6.3691836217723976);  // u1 = 2⁻⁵³, u2 = SplitMix64(0)·2⁻⁶⁴
  EXPECT_EQ(NormalFromHash(SplitMix64(42)),
            BoxMuller(UniformNonzeroFromBits(SplitMix64(42)), UniformFromBits(SplitMix64(SplitMix64(42)))).first);
  EXPECT_DOUBLE_EQ(NormalFromHash32(SplitMix64(42)), 0.2973354444015211);
  EXPECT_DOUBLE_EQ(NormalFromHash32(0), std::sqrt(-2.0 * std::log(0x1.0p-32)));  // u1 = 2⁻³², u2 = 0
  EXPECT_DOUBLE_EQ(NormalFromHash32(0), 6.6604368892615815);
}

// Sample mean and variance within 4 standard errors of 0 and 1
// (σ_mean = 1/√n, σ_var = √(2/n) for normal data).
void ExpectStandardNormal(const std::vector<double>& x, const char* what) {
  const double n = static_cast<double>(x.size());
  double mean = 0.0;
  for (double v : x) mean += v;
  mean /= n;
  double var = 0.0;
  for (double v : x) var += (v - mean) * (v - mean);
  var /= n - 1.0;
  EXPECT_LT(std::abs(mean), 4.0 / std::sqrt(n)) << what;
  EXPECT_LT(std::abs(var - 1.0), 4.0 * std::sqrt(2.0 / n)) << what;
}

TEST(Random, NormalsHaveUnitVarianceAndZeroMean) {
  constexpr int kN = 100000;
  std::vector<double> engine(kN), hash(kN), hash32(kN);
  Rng rng(StreamSeed(2024, 3));
  for (int i = 0; i < kN; ++i) {
    engine[static_cast<size_t>(i)] = rng.Normal();
    hash[static_cast<size_t>(i)] = NormalFromHash(SplitMix64(99 ^ SplitMix64(static_cast<uint64_t>(i))));
    hash32[static_cast<size_t>(i)] = NormalFromHash32(SplitMix64(99 ^ SplitMix64(static_cast<uint64_t>(i))));
  }
  ExpectStandardNormal(engine, "Rng::Normal");
  ExpectStandardNormal(hash, "NormalFromHash");
  ExpectStandardNormal(hash32, "NormalFromHash32");
  // Uniform(lo, hi): in range, mean within 4 standard errors ((hi − lo)/√(12 n)).
  double sum = 0.0;
  for (int i = 0; i < kN; ++i) {
    const double u = rng.Uniform(-2.0, 3.0);
    ASSERT_GE(u, -2.0);
    ASSERT_LT(u, 3.0);
    sum += u;
  }
  EXPECT_NEAR(sum / kN, 0.5, 4.0 * 5.0 / std::sqrt(12.0 * kN));
}

// Pearson's chi-square of the counts against equal expectations.
double ChiSquare(const std::vector<int64_t>& counts, double total) {
  const double expected = total / static_cast<double>(counts.size());
  double chi2 = 0.0;
  for (int64_t c : counts) chi2 += (static_cast<double>(c) - expected) * (static_cast<double>(c) - expected) / expected;
  return chi2;
}

TEST(Random, UniformIndexCoversTheRangeUniformly) {
  constexpr int kDraws = 100000;
  // n = 10: 9 degrees of freedom, P(χ² > 27.9) = 0.001.
  Rng rng(5);
  std::vector<int64_t> counts(10, 0);
  for (int i = 0; i < kDraws; ++i) {
    const uint64_t k = rng.UniformIndex(10);
    ASSERT_LT(k, 10u);
    ++counts[k];
  }
  EXPECT_LT(ChiSquare(counts, kDraws), 27.9);
  for (int64_t c : counts) EXPECT_GT(c, 0);
  // n = 3·2⁶², where a quarter of the words is rejected: residues mod 3,
  // 2 degrees of freedom, P(χ² > 13.8) = 0.001. Without the rejection,
  // k = ⌊3x/4⌋ of the word x, residue 0 would get half of the draws.
  constexpr uint64_t kLarge = 3ULL << 62;
  std::vector<int64_t> residues(3, 0);
  for (int i = 0; i < kDraws; ++i) {
    const uint64_t k = rng.UniformIndex(kLarge);
    ASSERT_LT(k, kLarge);
    ++residues[k % 3];
  }
  EXPECT_LT(ChiSquare(residues, kDraws), 13.8);
  EXPECT_EQ(rng.UniformIndex(1), 0u);
}

}  // namespace
}  // namespace traverse
