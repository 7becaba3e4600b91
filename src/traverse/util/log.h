// Logging through spdlog. Call InitLogging once in main; modules then use
// spdlog::info / warn / debug directly. A workspace run adds its run.log.
#pragma once

#include <spdlog/spdlog.h>

#include <filesystem>
#include <string>

namespace traverse {

class OptionsBinder;

// The command line's logging options.
struct LogOptions {
  // Level of the messages printed on stderr: trace, debug, info, warn, error
  // or off.
  std::string level = "info";
  // --log-level (a level name; anything else is a command-line error).
  void Bind(OptionsBinder& binder);
  // Throws OptionError("LogOptions", "level", ...) for an unknown level name.
  void Check() const;
};

// Logs to stderr at `level` ("trace", "debug", "info", "warn", "error", "off").
// Throws OptionError("LogOptions", "level", ...) for an unknown level name.
void InitLogging(const std::string& level = "info");

// Also writes every message (at debug level and above) to `path`, e.g. the
// workspace's run.log. Appends, so resumed runs keep their history.
// Throws traverse::Error naming the file if it cannot be opened for writing.
void AddLogFile(const std::filesystem::path& path);

}  // namespace traverse
