#include "traverse/app/command.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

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
  for (const fs::path& part : outer) {
    if (part.empty()) continue;  // a trailing separator
    if (i == inner.end() || *i != part) return false;
    ++i;
  }
  return true;
}

// Absolute, links resolved, without a trailing separator ("new/" and
// "new/." name the folder "new").
fs::path Absolute(const fs::path& p) {
  fs::path a = fs::weakly_canonical(fs::absolute(p));
  while (a.has_relative_path() && a.filename().empty()) a = a.parent_path();
  return a;
}

// The file system a path is on (0 if it cannot be told).
dev_t DeviceOf(const fs::path& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 ? st.st_dev : 0;
}

// "PID-XXXXXXXX": unique between processes, also where every process has
// the same id (containers), so no run ever takes another's folder.
std::string RunTag() {
  std::random_device rd;
  return fmt::format("{}-{:08x}", ::getpid(), rd());
}

// Makes a new folder `stem` + RunTag(); never reuses an existing one.
fs::path MakeUniqueFolder(const fs::path& parent, const std::string& stem) {
  for (int attempt = 0; attempt < 16; ++attempt) {
    const fs::path dir = parent / (stem + RunTag());
    std::error_code ec;
    if (fs::create_directory(dir, ec)) return dir;
    if (ec && ec != std::errc::file_exists) {
      throw fs::filesystem_error("cannot create a folder", dir, ec);
    }
  }
  throw fs::filesystem_error("cannot create a folder", parent / stem, std::make_error_code(std::errc::file_exists));
}

}  // namespace

ProductFolder::ProductFolder(const fs::path& out, Kind kind, const std::vector<fs::path>& inputs, int argc,
                             char** argv)
    : kind_(std::move(kind)) {
  if (out.empty()) throw Error("--out", "", "an output folder");
  out_ = Absolute(out);
  if (!out_.has_relative_path()) throw Error(out.string(), "--out", "a folder with a name (not the root folder)");
  for (const fs::path& input : inputs) {
    const fs::path in = Absolute(input);
    if (IsWithin(in, out_) || (fs::is_directory(in) && IsWithin(out_, in))) {
      throw Error(out.string(), "--out",
                  "a folder apart from the inputs, but it is, holds or lies inside " + input.string());
    }
  }
  std::error_code ec;
  const fs::file_status st = fs::symlink_status(out_, ec);
  const bool exists = fs::exists(st);
  if (exists && !fs::is_directory(fs::status(out_, ec))) throw Error(out.string(), "--out", "a folder, but it is a file");
  const fs::path parent = out_.parent_path();
  const std::string name = out_.filename().string();
  if (kind_.whole_folder()) {
    // The folder will be replaced: only by a product of the same command.
    if (IsWithin(Absolute(fs::current_path()), out_)) {
      throw Error(out.string(), "--out", "a folder other than the current one or one above it");
    }
    if (exists && !fs::is_empty(out_)) {
      const fs::path manifest = out_ / kind_.manifest;
      if (!fs::is_regular_file(manifest, ec) || (kind_.is_previous_product && !kind_.is_previous_product(manifest))) {
        throw Error(out.string(), "--out",
                    "a new or empty folder, or a previous product of this command (with its " + kind_.manifest +
                        ") to replace; it holds other files (left untouched)");
      }
    }
    fs::create_directories(parent, ec);
    if (ec || !fs::is_directory(parent)) {
      throw Error(parent.string(), "--out", "a folder that can be created (" + ec.message() + ")");
    }
    // Replaced by a rename, so it must be on its parent's file system.
    if (exists && DeviceOf(out_) != DeviceOf(parent)) {
      throw Error(out.string(), "--out",
                  "a folder that is not a mount point (it is replaced whole when the run has succeeded); name a "
                  "folder inside it");
    }
  } else {
    // A workspace: new, empty, or one that Traverse commands have written
    // (its run.log or a stage's manifest), never a folder of other things,
    // nor a dataset or demo folder (replaced whole by their commands).
    if (exists && !fs::is_empty(out_)) {
      if (fs::exists(out_ / "dataset.json", ec) || fs::exists(out_ / "demo.json", ec)) {
        throw Error(out.string(), "--out",
                    "a workspace, not a dataset or demo folder (which their commands replace whole)");
      }
      if (!fs::is_regular_file(out_ / "run.log", ec) && !fs::is_regular_file(out_ / kind_.manifest, ec)) {
        throw Error(out.string(), "--out",
                    "a new or empty folder, or a workspace of earlier runs (with their run.log); it holds other "
                    "files (left untouched)");
      }
    }
    fs::create_directories(out_, ec);
    if (ec || !fs::is_directory(out_)) {
      throw Error(out.string(), "--out", "a folder that can be created (" + ec.message() + ")");
    }
  }
  const std::string stem =
      "." + name + (kind_.whole_folder() ? "" : "." + fs::path(kind_.manifest).stem().string()) + ".partial-";
  try {
    if (kind_.whole_folder() || DeviceOf(out_) == DeviceOf(parent)) {
      staging_ = MakeUniqueFolder(parent, stem);
    }
  } catch (const fs::filesystem_error& e) {
    if (kind_.whole_folder()) {
      throw Error(out.string(), "--out",
                  "a folder in a place new folders can be made (" + e.code().message() + " in " + parent.string() +
                      ")");
    }
  }
  // A workspace that is a mount point, or whose parent takes no new
  // folders: staged inside it (a killed run then leaves that folder too).
  if (staging_.empty()) {
    try {
      staging_ = MakeUniqueFolder(out_, stem);
    } catch (const fs::filesystem_error& e) {
      throw Error(out.string(), "--out", "a folder new files can be written into (" + e.code().message() + ")");
    }
  }
  try {
    if (kind_.whole_folder()) {
      // The history of the runs that made the previous product.
      if (fs::is_regular_file(out_ / "run.log", ec)) fs::copy_file(out_ / "run.log", staging_ / "run.log", ec);
      AddLogFile(staging_ / "run.log");
    } else {
      AddLogFile(out_ / "run.log");
    }
  } catch (...) {
    fs::remove_all(staging_, ec);
    throw;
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
  const bool replace = fs::exists(fs::symlink_status(out_, ec));
  fs::path previous;
  if (replace) {
    // Moved aside under a name of its own, put back if the new one cannot go in.
    previous = MakeUniqueFolder(out_.parent_path(), "." + out_.filename().string() + ".previous-");
    fs::remove(previous);
    fs::rename(out_, previous);  // throws filesystem_error naming the path
  }
  try {
    fs::rename(staging_, out_);
  } catch (...) {
    if (replace) fs::rename(previous, out_, ec);
    throw;
  }
  if (replace) fs::remove_all(previous, ec);
}

void ProductFolder::PublishStage() {
  std::error_code ec;
  // The previous run's files of this stage go aside first, the manifest
  // before all: without it the stage's files are an incomplete product. On
  // any failure they are put back, and the workspace is as it was.
  const fs::path aside = MakeUniqueFolder(out_, "." + fs::path(kind_.manifest).stem().string() + ".previous-");
  std::vector<std::string> moved_aside, moved_in;
  std::vector<std::string> order = {kind_.manifest};
  for (const std::string& f : kind_.stage_files) {
    if (f != kind_.manifest) order.push_back(f);
  }
  try {
    for (const std::string& f : order) {
      if (!fs::exists(fs::symlink_status(out_ / f, ec))) continue;
      fs::rename(out_ / f, aside / f);
      moved_aside.push_back(f);
    }
    std::vector<std::string> staged;
    for (const fs::directory_entry& e : fs::directory_iterator(staging_)) {
      if (e.path().filename() != kind_.manifest) staged.push_back(e.path().filename().string());
    }
    if (fs::exists(staging_ / kind_.manifest, ec)) staged.push_back(kind_.manifest);  // the manifest last
    for (const std::string& f : staged) {
      if (fs::exists(fs::symlink_status(out_ / f, ec))) fs::remove_all(out_ / f);  // not a file of this stage's
      fs::rename(staging_ / f, out_ / f);
      moved_in.push_back(f);
    }
  } catch (...) {
    for (auto it = moved_in.rbegin(); it != moved_in.rend(); ++it) fs::remove_all(out_ / *it, ec);
    for (const std::string& f : moved_aside) fs::rename(aside / f, out_ / f, ec);
    fs::remove_all(aside, ec);
    throw;
  }
  fs::remove_all(aside, ec);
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
