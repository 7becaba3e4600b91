// The options conventions of options.h: fields named in library code, flags
// at the command line, enums parsed once by the binder.
#include "traverse/util/options.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "traverse/util/error.h"
#include "traverse/util/log.h"

namespace traverse {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

enum class Method { kStereo, kMono, kDeadReckoning };
const EnumNames<Method> kMethodNames = {
    {"stereo", Method::kStereo}, {"mono", Method::kMono}, {"deadreckoning", Method::kDeadReckoning}};

struct MatchOptions {
  double max_ratio = 0.8;
  void Bind(OptionsBinder& b) {
    OptionsBinder::Scope scope(b, "MatchOptions");
    b.Add("match-ratio", &max_ratio, "max_ratio", "ratio test");
  }
  void Check() const {
    if (!(max_ratio > 0.0 && max_ratio <= 1.0)) {
      throw OptionError("MatchOptions", "max_ratio", "a ratio in (0, 1], got " + std::to_string(max_ratio));
    }
  }
};

struct VoOptions {
  Method method = Method::kStereo;
  double prior_radius_px = 40.0;
  bool refine = true;
  MatchOptions match;
  MatchOptions loop_match;
  void Bind(OptionsBinder& b) {
    OptionsBinder::Scope scope(b, "VoOptions");
    b.AddEnum("method", &method, "method", kMethodNames, "odometry method");
    b.Add("prior-radius", &prior_radius_px, "prior_radius_px", "search radius [px]");
    b.AddFlag("refine", &refine, "refine", "refine matches");
    match.Bind(b);
    OptionsBinder::Prefix loop(b, "loop-");
    loop_match.Bind(b);
  }
  void Check() const {
    if (!(prior_radius_px > 0.0)) throw OptionError("VoOptions", "prior_radius_px", "a positive radius [px], got 0");
    match.Check();
    loop_match.Check();
  }
};

// argv for CLI11 from a list of arguments.
void Parse(CLI::App& app, std::vector<std::string> args) {
  args.insert(args.begin(), "prog");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  app.parse(static_cast<int>(argv.size()), argv.data());
}

std::string CheckMessage(const VoOptions& options) {
  try {
    options.Check();
  } catch (const OptionError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no OptionError thrown";
  return "";
}

TEST(OptionError, NamesTheStructFieldWithoutABinder) {
  const OptionError e("VoOptions", "prior_radius_px", "a positive radius [px], got 0");
  EXPECT_STREQ(e.what(), "VoOptions: prior_radius_px: expected a positive radius [px], got 0");
  EXPECT_EQ(e.owner(), "VoOptions");
  EXPECT_EQ(e.field(), "prior_radius_px");
  EXPECT_EQ(e.file(), "VoOptions");
  EXPECT_EQ(e.flag(), "");
  EXPECT_EQ(e.expectation(), "a positive radius [px], got 0");
  const Error& base = e;  // one catch block for every bad input
  EXPECT_THAT(base.what(), HasSubstr("prior_radius_px"));
}

TEST(OptionError, NamesTheFlagWhileABinderHasBoundTheField) {
  VoOptions options;
  CLI::App app;
  {
    OptionsBinder binder(&app);
    options.Bind(binder);
    Parse(app, {"--prior-radius", "0"});
    const std::string message = CheckMessage(options);
    EXPECT_EQ(message, "--prior-radius: expected a positive radius [px], got 0");
    try {
      options.Check();
    } catch (const OptionError& e) {
      EXPECT_EQ(e.flag(), "--prior-radius");
      EXPECT_EQ(e.file(), "--prior-radius");
      EXPECT_EQ(e.field(), "prior_radius_px");  // the struct field, still
    }
    EXPECT_EQ(binder.FlagFor("VoOptions", "prior_radius_px"), "--prior-radius");
    EXPECT_EQ(binder.FlagFor("VoOptions", "no_such_field"), "");
    EXPECT_EQ(binder.FlagFor("OtherOptions", "prior_radius_px"), "");
  }
  // The binder is gone: library use again.
  EXPECT_EQ(CheckMessage(options), "VoOptions: prior_radius_px: expected a positive radius [px], got 0");
}

TEST(OptionError, AFieldNoBinderBoundKeepsItsStructName) {
  CLI::App app;
  OptionsBinder binder(&app);
  VoOptions options;
  options.Bind(binder);
  const OptionError e("VoOptions", "hidden_threshold", "a positive threshold");
  EXPECT_STREQ(e.what(), "VoOptions: hidden_threshold: expected a positive threshold");
}

TEST(OptionError, SeveralFieldsNameTheirFlagsTogether) {
  struct PatchOptions {
    double width_m = 0.4, depth_m = 0.3, distance_m = 0.0;
    void Bind(OptionsBinder& b) {
      OptionsBinder::Scope scope(b, "PatchOptions");
      b.Add("patch-width", &width_m, "width_m", "width [m]");
      b.Add("patch-depth", &depth_m, "depth_m", "depth [m]");
    }
  } patch;
  const auto message = [] {
    return std::string(OptionError("PatchOptions", {"width_m", "depth_m"}, "a patch inside the image").what());
  };
  EXPECT_EQ(message(), "PatchOptions: width_m/depth_m: expected a patch inside the image");
  CLI::App app;
  OptionsBinder binder(&app);
  patch.Bind(binder);
  EXPECT_EQ(message(), "--patch-width/--patch-depth: expected a patch inside the image");
  // distance_m is not bound: the struct names all three.
  EXPECT_EQ(std::string(OptionError("PatchOptions", {"width_m", "distance_m"}, "x").what()),
            "PatchOptions: width_m/distance_m: expected x");
}

TEST(OptionsBinder, NestedStructsOwnTheirFields) {
  CLI::App app;
  OptionsBinder binder(&app);
  VoOptions options;
  options.Bind(binder);
  EXPECT_EQ(binder.FlagFor("VoOptions", "prior_radius_px"), "--prior-radius");
  EXPECT_EQ(binder.FlagFor("VoOptions", "max_ratio"), "");  // MatchOptions' field, in its own scope
  EXPECT_EQ(binder.FlagFor("VoOptions", "refine"), "--refine");
  Parse(app, {"--match-ratio", "0.7", "--loop-match-ratio", "0.9"});
  EXPECT_EQ(options.match.max_ratio, 0.7);
  EXPECT_EQ(options.loop_match.max_ratio, 0.9);
}

TEST(OptionsBinder, ATypeBoundTwiceNamesTheFlagGivenOnTheCommandLine) {
  {
    CLI::App app;
    OptionsBinder binder(&app);
    VoOptions options;
    options.Bind(binder);
    Parse(app, {"--loop-match-ratio", "1.5"});
    EXPECT_EQ(CheckMessage(options), "--loop-match-ratio: expected a ratio in (0, 1], got 1.500000");
  }
  {  // Neither given (a bad default in code): both named.
    CLI::App app;
    OptionsBinder binder(&app);
    VoOptions options;
    options.match.max_ratio = 0.0;
    options.Bind(binder);
    Parse(app, {});
    EXPECT_THAT(CheckMessage(options), HasSubstr("--match-ratio or --loop-match-ratio: expected a ratio"));
  }
}

TEST(OptionsBinder, EnumsAreParsedByNameAndRecordedByName) {
  CLI::App app;
  OptionsBinder binder(&app);
  VoOptions options;
  options.Bind(binder);
  const std::string help = app.help();
  EXPECT_THAT(help, HasSubstr("--method"));
  EXPECT_THAT(help, HasSubstr("stereo|mono|deadreckoning"));
  EXPECT_EQ(binder.Settings()["method"], "stereo");
  Parse(app, {"--method", "Mono"});
  EXPECT_EQ(options.method, Method::kMono);
  EXPECT_EQ(binder.Settings()["method"], "mono");  // the name, not the number
  EXPECT_EQ(binder.Settings()["loop-match-ratio"], 0.8);
}

TEST(OptionsBinder, AWrongEnumNameIsACommandLineErrorNamingTheFlag) {
  for (const char* bad : {"lidar", "1", ""}) {
    CLI::App app;
    OptionsBinder binder(&app);
    VoOptions options;
    options.Bind(binder);
    try {
      Parse(app, {"--method", bad});
      ADD_FAILURE() << "accepted --method '" << bad << "'";
    } catch (const CLI::ParseError& e) {
      EXPECT_THAT(e.what(), HasSubstr("--method"));
      EXPECT_THAT(e.what(), HasSubstr("one of stereo, mono, deadreckoning"));
    }
    EXPECT_EQ(options.method, Method::kStereo);
  }
}

TEST(EnumNames, NameParseAndChoices) {
  EXPECT_EQ(EnumName(Method::kDeadReckoning, kMethodNames), "deadreckoning");
  EXPECT_EQ(EnumName(static_cast<Method>(7), kMethodNames), "<7>");
  EXPECT_TRUE(HasEnumName(Method::kMono, kMethodNames));
  EXPECT_FALSE(HasEnumName(static_cast<Method>(7), kMethodNames));
  EXPECT_EQ(EnumChoices(kMethodNames), "stereo, mono, deadreckoning");
  EXPECT_EQ(FindEnum("STEREO", kMethodNames), Method::kStereo);
  EXPECT_EQ(FindEnum("stere", kMethodNames), std::nullopt);
  EXPECT_EQ(ParseEnum("mono", kMethodNames, "VoOptions", "method"), Method::kMono);
  try {
    ParseEnum("lidar", kMethodNames, "VoOptions", "method");
    ADD_FAILURE() << "no OptionError";
  } catch (const OptionError& e) {
    EXPECT_STREQ(e.what(), "VoOptions: method: expected one of stereo, mono, deadreckoning; got 'lidar'");
  }
}

TEST(OptionsBinder, TheOldFormStillBindsAlongside) {
  struct Legacy {
    int levels = 4;
    void Bind(OptionsBinder& b) { b.Add("levels", &levels, "pyramid levels"); }
    void Check() const {
      if (levels < 1) throw Error("--levels", "", "at least 1 level");
    }
  } legacy;
  CLI::App app;
  OptionsBinder binder(&app);
  VoOptions options;
  options.Bind(binder);
  legacy.Bind(binder);
  Parse(app, {"--levels", "0", "--prior-radius", "5"});
  EXPECT_EQ(options.prior_radius_px, 5.0);
  EXPECT_EQ(binder.Settings()["levels"], 0);
  try {
    legacy.Check();
    ADD_FAILURE() << "no Error";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "--levels: expected at least 1 level");
  }
}

TEST(OptionsBinder, TheLatestBinderAnswersFirst) {
  CLI::App outer_app, inner_app;
  OptionsBinder outer(&outer_app);
  VoOptions a;
  a.Bind(outer);
  OptionsBinder inner(&inner_app);
  MatchOptions b;
  {
    OptionsBinder::Scope scope(inner, "VoOptions");
    inner.Add("radius", &b.max_ratio, "prior_radius_px", "another name");
  }
  EXPECT_THAT(OptionError("VoOptions", "prior_radius_px", "x").what(), HasSubstr("--radius: expected x"));
  EXPECT_THAT(OptionError("VoOptions", "prior_radius_px", "x").what(), Not(HasSubstr("--prior-radius")));
}

TEST(LogOptions, AnUnknownLevelNamesTheFieldOrTheFlag) {
  const auto message = [](const std::string& level) {
    try {
      InitLogging(level);
    } catch (const OptionError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message("loud"), "LogOptions: level: expected one of trace, debug, info, warn, error, off; got 'loud'");
  EXPECT_EQ(message("warn"), "no error");
  LogOptions options;
  CLI::App app;
  OptionsBinder binder(&app);
  options.Bind(binder);
  EXPECT_EQ(message("loud"), "--log-level: expected one of trace, debug, info, warn, error, off; got 'loud'");
  options.level = "loud";
  EXPECT_THROW(options.Check(), OptionError);
  EXPECT_THROW(Parse(app, {"--log-level", "loud"}), CLI::ParseError);
  Parse(app, {"--log-level", "error"});
  EXPECT_EQ(options.level, "error");
  EXPECT_NO_THROW(options.Check());
  InitLogging("info");
}

TEST(OptionsBinderDeathTest, AFieldNameOutsideAScopeIsAProgrammerError) {
  EXPECT_DEATH(
      {
        CLI::App app;
        OptionsBinder binder(&app);
        double x = 0;
        binder.Add("x", &x, "x", "a field without its struct");
      },
      "outside any OptionsBinder::Scope");
}

}  // namespace
}  // namespace traverse
