#include "traverse/app/command.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>

#include "traverse/util/error.h"
#include "traverse/util/log.h"

namespace traverse::app {

namespace {

// "PATH: cannot create directories (Operation not permitted)" from
// libstdc++'s "filesystem error: cannot create directories: Operation not
// permitted [PATH]".
std::string FilesystemErrorLine(const std::filesystem::filesystem_error& e) {
  std::string what = e.what();
  const std::string prefix = "filesystem error: ";
  if (what.rfind(prefix, 0) == 0) what.erase(0, prefix.size());
  const std::string reason = e.code().message();
  const size_t cut = what.find(": " + reason);
  const std::string operation = cut == std::string::npos ? what : what.substr(0, cut);
  const std::string path = e.path1().empty() ? std::string("(no path)") : e.path1().string();
  return path + ": " + operation + " (" + reason + ")";
}

}  // namespace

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
  } catch (const std::filesystem::filesystem_error& e) {
    // A folder that cannot be created or listed, a file that cannot be
    // moved: the path and the system's reason, as for any bad input.
    std::fprintf(stderr, "%s: error: %s\n", cli.get_name().c_str(), FilesystemErrorLine(e).c_str());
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
  // Refuse a folder that takes no new files before any work is done (run.log
  // may exist already and be writable where nothing else can be created).
  const std::filesystem::path probe = dir / (".write-probe-" + std::to_string(::getpid()));
  if (std::FILE* f = std::fopen(probe.c_str(), "w")) {
    std::fclose(f);
    std::filesystem::remove(probe, ec);
  } else {
    const int err = errno;
    throw Error(dir.string(), "--out", std::string("a folder new files can be written into (") + std::strerror(err) + ")");
  }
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
