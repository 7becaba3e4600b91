#include "traverse/app/command.h"

#include <cstdio>

#include "traverse/util/error.h"
#include "traverse/util/log.h"

namespace traverse::app {

int RunCommand(CLI::App& cli, int argc, char** argv, const std::function<int()>& body) {
  try {
    cli.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return cli.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return cli.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return cli.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "%s: error: %s (see --help)\n", cli.get_name().c_str(), e.what());
    return kExitBadInput;
  }
  try {
    return body();
  } catch (const Error& e) {
    std::fprintf(stderr, "%s: error: %s\n", cli.get_name().c_str(), e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: internal error: %s\n", cli.get_name().c_str(), e.what());
    return 1;
  }
}

void OpenWorkspace(const std::filesystem::path& dir, int argc, char** argv) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) {
    throw Error(dir.string(), "--out", "a folder that can be created (" + ec.message() + ")");
  }
  AddLogFile(dir / "run.log");
  std::string command_line;
  for (int i = 0; i < argc; ++i) command_line += (i ? " " : "") + std::string(argv[i]);
  spdlog::debug("command: {}", command_line);
}

void AddCommonOptions(CLI::App& cli, std::string* log_level) {
  // Checked by the parser, so a bad level is one line naming --log-level.
  cli.add_option("--log-level", *log_level, "trace, debug, info, warn, error or off")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}))
      ->group("Common");
}

}  // namespace traverse::app
