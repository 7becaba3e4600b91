// Helpers shared by every test program.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <string>

#include "traverse/util/error.h"

namespace traverse::testing {

// The real-data folder: $TRAVERSE_DATA_DIR, else ../shared/data of the source tree.
std::filesystem::path DataDir();

// A fresh empty directory, removed with its contents on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// Expensive deterministic fixtures (a simulated traverse, rendered frames)
// shared by the test processes of one build: ctest runs every test of a
// suite in its own process, and each would otherwise rebuild the fixture in
// SetUpTestSuite. Returns <build>/test-cache/<name>-<key>, where the key
// changes whenever `depends_on` (the test program or the CLI it runs) is
// rebuilt, so a fixture never outlives the code that made it. If the folder
// is complete it is returned as is; else `make(dir)` fills a private
// temporary folder which is then renamed into place (when two processes race,
// both results are identical and the first rename wins).
std::filesystem::path SharedFixture(const std::string& name, const std::filesystem::path& depends_on,
                                    const std::function<void(const std::filesystem::path&)>& make);

// The running test program (for SharedFixture's key).
std::filesystem::path SelfExecutable();

// True in AddressSanitizer builds, where tests shorten their heaviest loops.
#if defined(__SANITIZE_ADDRESS__)
inline constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
inline constexpr bool kSanitized = true;
#else
inline constexpr bool kSanitized = false;
#endif
#else
inline constexpr bool kSanitized = false;
#endif

// Runs a shell command (e.g. an independent reader such as gdalinfo) and
// returns what it printed on stdout and stderr.
std::string RunCommand(const std::string& command);

// Writes `contents` to `path` (test inputs, not products).
void WriteText(const std::filesystem::path& path, const std::string& contents);

// Runs `fn`, which must throw traverse::Error, and returns its message; a
// test failure (and "") if it throws nothing.
template <typename Fn>
std::string ErrorMessage(Fn&& fn) {
  try {
    fn();
  } catch (const ::traverse::Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no traverse::Error thrown";
  return "";
}

// Runs `fn`, which must throw traverse::OptionError, and returns the struct
// and field(s) it names, "Owner.field" ("Owner.a/b" for several); a test
// failure (and "") if it throws nothing or another error.
template <typename Fn>
std::string OptionErrorField(Fn&& fn) {
  try {
    fn();
  } catch (const ::traverse::OptionError& e) {
    std::string out = e.owner() + ".";
    for (size_t i = 0; i < e.fields().size(); ++i) out += (i > 0 ? "/" : "") + e.fields()[i];
    return out;
  } catch (const ::traverse::Error& e) {
    ADD_FAILURE() << "a traverse::Error that is not an OptionError: " << e.what();
    return "";
  }
  ADD_FAILURE() << "no traverse::OptionError thrown";
  return "";
}

}  // namespace traverse::testing

// Skips the current test with a message naming the missing path when a real
// data set is absent. Never fakes the data.
#define TRV_REQUIRE_DATA(relative_path)                                                     \
  do {                                                                                      \
    const std::filesystem::path trv_data_path_ = ::traverse::testing::DataDir() / (relative_path); \
    if (!std::filesystem::exists(trv_data_path_)) {                                         \
      GTEST_SKIP() << "real data not found: " << trv_data_path_.string();                 \
    }                                                                                       \
  } while (0)
