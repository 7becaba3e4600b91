#include "traverse/app/command.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <utility>
#include <vector>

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

namespace {

namespace fs = std::filesystem;

// True when `inner` is `outer` or lies inside it (both absolute and normal).
bool IsWithin(const fs::path& inner, const fs::path& outer) {
  auto i = inner.begin();
  for (auto o = outer.begin(); o != outer.end(); ++o, ++i) {
    if (o->empty()) continue;  // a trailing separator
    if (i == inner.end() || *i != *o) return false;
  }
  return true;
}

fs::path Absolute(const fs::path& p) { return fs::weakly_canonical(fs::absolute(p)); }

}  // namespace

ProductFolder::ProductFolder(const fs::path& out, Kind kind, const std::vector<fs::path>& inputs, int argc,
                             char** argv)
    : kind_(std::move(kind)) {
  if (out.empty()) throw Error("--out", "", "an output folder");
  out_ = Absolute(out);
  if (out_.filename().empty() || out_ == out_.root_path()) {
    throw Error(out.string(), "--out", "a folder with a name (not the root folder)");
  }
  const std::string pid = std::to_string(::getpid());
  for (const fs::path& input : inputs) {
    const fs::path in = Absolute(input);
    if (IsWithin(in, out_) || (fs::is_directory(in) && IsWithin(out_, in))) {
      throw Error(out.string(), "--out",
                  "a folder apart from the inputs, but it is, holds or lies inside " + input.string());
    }
  }
  std::error_code ec;
  const fs::file_status st = fs::symlink_status(out_, ec);
  if (fs::exists(st) && !fs::is_directory(fs::status(out_, ec))) {
    throw Error(out.string(), "--out", "a folder, but it is a file");
  }
  if (kind_.whole_folder()) {
    // The folder will be replaced: only by a product of the same command.
    if (IsWithin(Absolute(fs::current_path()), out_)) {
      throw Error(out.string(), "--out", "a folder other than the current one or one above it");
    }
    if (fs::exists(st) && !fs::is_empty(out_)) {
      const fs::path manifest = out_ / kind_.manifest;
      if (!fs::is_regular_file(manifest, ec) || (kind_.is_previous_product && !kind_.is_previous_product(manifest))) {
        throw Error(out.string(), "--out",
                    "a new or empty folder, or a previous product of this command (with its " + kind_.manifest +
                        ") to replace; it holds other files (left untouched)");
      }
    }
    const fs::path parent = out_.parent_path();
    fs::create_directories(parent, ec);
    if (ec || !fs::is_directory(parent)) {
      throw Error(parent.string(), "--out", "a folder that can be created (" + ec.message() + ")");
    }
    staging_ = parent / ("." + out_.filename().string() + ".partial-" + pid);
  } else {
    // A workspace: new, empty, or one that Traverse commands have written
    // (its run.log or a stage's manifest), never a folder of other things.
    if (fs::exists(st) && !fs::is_empty(out_) && !fs::is_regular_file(out_ / "run.log", ec) &&
        !fs::is_regular_file(out_ / kind_.manifest, ec)) {
      throw Error(out.string(), "--out",
                  "a new or empty folder, or a workspace of earlier runs (with their run.log); it holds other files "
                  "(left untouched)");
    }
    fs::create_directories(out_, ec);
    if (ec || !fs::is_directory(out_)) {
      throw Error(out.string(), "--out", "a folder that can be created (" + ec.message() + ")");
    }
    // Beside the workspace, so that a killed run leaves the workspace as it was.
    staging_ = out_.parent_path() /
               ("." + out_.filename().string() + "." + fs::path(kind_.manifest).stem().string() + ".partial-" + pid);
  }
  fs::remove_all(staging_, ec);  // a folder of a dead run that had this process id
  if (!fs::create_directory(staging_, ec) || ec) {
    const std::string reason = ec ? ec.message() : std::string("it exists");
    throw Error(out.string(), "--out",
                kind_.whole_folder()
                    ? "a folder in a place new folders can be made (" + reason + " for " + staging_.string() + ")"
                    : "a folder new files can be written into (" + reason + ")");
  }
  if (kind_.whole_folder()) {
    // The history of the runs that made the previous product.
    if (fs::is_regular_file(out_ / "run.log", ec)) fs::copy_file(out_ / "run.log", staging_ / "run.log", ec);
    AddLogFile(staging_ / "run.log");
  } else {
    AddLogFile(out_ / "run.log");
  }
  std::string command_line;
  for (int i = 0; i < argc; ++i) command_line += (i ? " " : "") + std::string(argv[i]);
  spdlog::debug("command: {}", command_line);
}

ProductFolder::~ProductFolder() {
  if (published_) return;
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

void ProductFolder::Publish() {
  if (kind_.whole_folder()) {
    PublishWholeFolder();
  } else {
    PublishStage();
  }
  published_ = true;
  spdlog::debug("published {}", out_.string());
}

void ProductFolder::PublishWholeFolder() {
  std::error_code ec;
  const fs::path previous =
      out_.parent_path() / ("." + out_.filename().string() + ".previous-" + std::to_string(::getpid()));
  const bool replace = fs::exists(fs::symlink_status(out_, ec));
  if (replace) fs::rename(out_, previous);  // throws filesystem_error naming the path
  fs::rename(staging_, out_);
  if (replace) fs::remove_all(previous, ec);
}

void ProductFolder::PublishStage() {
  std::error_code ec;
  // 1. Without its manifest the stage's files are an incomplete product.
  fs::remove(out_ / kind_.manifest);
  // 2. The previous run's files of this stage that this run did not write.
  for (const std::string& name : kind_.stage_files) {
    if (name != kind_.manifest && !fs::exists(fs::symlink_status(staging_ / name, ec))) fs::remove_all(out_ / name);
  }
  // 3. This run's files; a folder replaces the previous one whole.
  for (const fs::directory_entry& e : fs::directory_iterator(staging_)) {
    const fs::path name = e.path().filename();
    if (name == kind_.manifest) continue;
    if (e.is_directory() && fs::exists(out_ / name)) fs::remove_all(out_ / name);
    fs::rename(e.path(), out_ / name);
  }
  // 4. The manifest last.
  if (fs::exists(staging_ / kind_.manifest, ec)) fs::rename(staging_ / kind_.manifest, out_ / kind_.manifest);
  fs::remove_all(staging_, ec);
}

void RefuseOutputThatIsAnInput(const fs::path& output, const std::string& flag, const std::vector<fs::path>& inputs) {
  std::error_code ec;
  for (const fs::path& input : inputs) {
    if (input.empty()) continue;
    if (fs::equivalent(output, input, ec) || Absolute(output) == Absolute(input)) {
      throw Error(output.string(), flag, "a file other than the input " + input.string() + " (it would be overwritten)");
    }
  }
}

void AddCommonOptions(CLI::App& cli, std::string* log_level, bool* quiet) {
  cli.add_flag("--quiet", *quiet, "nothing on stderr but an error line (no progress, no log messages)")->group("Common");
  // Checked by the parser, so a bad level is one line naming --log-level.
  cli.add_option("--log-level", *log_level, "trace, debug, info, warn, error or off")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}))
      ->group("Common");
}

}  // namespace traverse::app
