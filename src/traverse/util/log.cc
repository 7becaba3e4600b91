#include "traverse/util/log.h"

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

const EnumNames<spdlog::level::level_enum>& LevelNames() {
  static const EnumNames<spdlog::level::level_enum> names = {
      {"trace", spdlog::level::trace}, {"debug", spdlog::level::debug}, {"info", spdlog::level::info},
      {"warn", spdlog::level::warn},   {"error", spdlog::level::err},   {"off", spdlog::level::off}};
  return names;
}

}  // namespace

void LogOptions::Bind(OptionsBinder& binder) {
  OptionsBinder::Scope scope(binder, "LogOptions");
  std::vector<std::string> names;
  for (const auto& entry : LevelNames()) names.push_back(entry.first);
  binder.Add("log-level", &level, "level", "messages printed on stderr: " + EnumChoices(LevelNames()))
      ->check(CLI::IsMember(names, CLI::ignore_case));
}

void LogOptions::Check() const { static_cast<void>(ParseEnum(level, LevelNames(), "LogOptions", "level")); }

void InitLogging(const std::string& level) {
  const spdlog::level::level_enum lvl = ParseEnum(level, LevelNames(), "LogOptions", "level");
  auto sink = std::make_shared<spdlog::sinks::stderr_color_sink_mt>();
  sink->set_level(lvl);
  auto logger = std::make_shared<spdlog::logger>("traverse", sink);
  logger->set_level(std::min(lvl, spdlog::level::debug));
  logger->set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  spdlog::set_default_logger(logger);
}

void AddLogFile(const std::filesystem::path& path) {
  // A folder the user may not write into is the user's to fix: one line
  // naming the file, with the system's reason (not the sink's exception).
  if (std::FILE* probe = std::fopen(path.c_str(), "a")) {
    std::fclose(probe);
  } else {
    const int err = errno;
    throw Error(path.string(), "", std::string("a file that can be written (") + std::strerror(err) + ")");
  }
  auto sink = std::make_shared<spdlog::sinks::basic_file_sink_mt>(path.string(), /*truncate=*/false);
  sink->set_level(spdlog::level::debug);
  sink->set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%l] %v");
  spdlog::default_logger()->sinks().push_back(sink);
}

}  // namespace traverse
