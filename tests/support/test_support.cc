#include "test_support.h"

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <memory>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

namespace traverse::testing {

std::filesystem::path DataDir() {
  if (const char* env = std::getenv("TRAVERSE_DATA_DIR"); env != nullptr && *env != '\0') return env;
  return TRAVERSE_DEFAULT_DATA_DIR;
}

TempDir::TempDir() {
  static std::atomic<int> counter{0};
  const std::filesystem::path base = std::filesystem::temp_directory_path();
  const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = "traverse_";
  if (info != nullptr) name += std::string(info->test_suite_name()) + "_" + info->name() + "_";
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  name += std::to_string(getpid()) + "_" + std::to_string(counter++);
  path_ = base / name;
  std::filesystem::remove_all(path_);
  std::filesystem::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

std::filesystem::path SelfExecutable() { return std::filesystem::read_symlink("/proc/self/exe"); }

std::filesystem::path SharedFixture(const std::string& name, const std::filesystem::path& depends_on,
                                    const std::function<void(const std::filesystem::path&)>& make) {
  namespace fs = std::filesystem;
  const auto stamp = fs::last_write_time(depends_on).time_since_epoch().count();
  const std::string key = std::to_string(stamp) + "-" + std::to_string(fs::file_size(depends_on));
  const fs::path base = fs::path(TRAVERSE_TEST_CACHE_DIR);
  const fs::path final_dir = base / (name + "-" + key);
  if (fs::exists(final_dir / ".complete")) return final_dir;
  fs::create_directories(base);
  const fs::path tmp = base / (name + "-" + key + ".tmp." + std::to_string(getpid()));
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  make(tmp);
  WriteText(tmp / ".complete", "");
  std::error_code ec;
  fs::rename(tmp, final_dir, ec);  // fails if another process got there first: theirs is identical
  if (ec) fs::remove_all(tmp, ec);
  return final_dir;
}

std::string RunCommand(const std::string& command) {
  std::string out;
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen((command + " 2>&1").c_str(), "r"), pclose);
  if (!pipe) return out;
  char buffer[4096];
  while (size_t n = fread(buffer, 1, sizeof buffer, pipe.get())) out.append(buffer, n);
  return out;
}

void WriteText(const std::filesystem::path& path, const std::string& contents) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error("cannot write test input " + path.string());
  out << contents;
}

}  // namespace traverse::testing
