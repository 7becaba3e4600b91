// Shared plumbing of the `traverse` subcommands: one table from names to
// RunX(argc, argv) functions (main.cc), one error-handling wrapper that maps
// bad input to one line on stderr and exit status 2, and the workspace setup
// (a staged product folder, run.log with the command line). No algorithm
// lives in app/.
#pragma once

#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace traverse::app {

// Parses argv with `cli` and runs `body`. Returns the process exit status:
// 0 on success or --help; 2 for a command-line error or traverse::Error (one
// line on stderr naming file/option, field and expectation); 1 for an
// unexpected internal error.
int RunCommand(CLI::App& cli, int argc, char** argv, const std::function<int()>& body);

// Where one run writes its products (docs/formats/products.md). Everything
// is written into a staging folder and published only once the run has
// succeeded, so a product is always complete from one run, never a mix;
// a run that fails or is killed leaves the previous product as it was.
//
// - A dataset (`simulate`, `demo`): the whole folder is the product. It is
//   staged beside `--out` as ".NAME.partial-TAG" (TAG: process id and a random number) and replaces it in one
//   rename. `--out` must be absent, empty or this command's earlier product.
// - A workspace stage (`odometry`, later `track`, `map`, ...): the folder is
//   shared by the stages, each owning its files and its manifest
//   ("<stage>.json"); it must be new, empty or hold an earlier run's
//   run.log. The stage is staged beside it in ".WS.STAGE.partial-TAG"; to
//   publish, the old manifest is removed first, the stage's files are
//   renamed into WS (the previous run's files of this stage that this run
//   did not write are removed), and the new manifest is renamed in last. A
//   stage's files without their manifest are thus recognisably incomplete.
class ProductFolder {
 public:
  struct Kind {
    // The file that says the product is complete; written last.
    std::string manifest;
    // Workspace stages: every file or folder name the stage may write (the
    // manifest included). Empty for a whole-folder product.
    std::vector<std::string> stage_files;
    // Whole-folder products: whether an existing folder with the manifest
    // is this command's earlier product and may be replaced (absent: yes).
    std::function<bool(const std::filesystem::path& manifest)> is_previous_product;
    bool whole_folder() const { return stage_files.empty(); }
  };
  // Checks `out` (exit 2 naming it: a file; a folder that is, holds or lies
  // inside one of `inputs`; one holding other files than a product of this
  // kind; for a whole folder the current folder), creates the staging folder and appends
  // this run's messages, starting with the command line, to run.log (for a
  // whole folder the previous product's run.log is carried over).
  ProductFolder(const std::filesystem::path& out, Kind kind, const std::vector<std::filesystem::path>& inputs,
                int argc, char** argv);
  ~ProductFolder();
  ProductFolder(const ProductFolder&) = delete;
  ProductFolder& operator=(const ProductFolder&) = delete;

  // Where this run writes.
  const std::filesystem::path& dir() const { return staging_; }
  // Moves the staged product into place, replacing the previous one.
  void Publish();

 private:
  void PublishWholeFolder();
  void PublishStage();

  Kind kind_;
  std::filesystem::path out_;
  std::filesystem::path staging_;
  bool published_ = false;
};

// Throws Error naming `flag` when `output` is the same file as one of
// `inputs` (also through links): no command writes over its own input.
void RefuseOutputThatIsAnInput(const std::filesystem::path& output, const std::string& flag,
                               const std::vector<std::filesystem::path>& inputs);

// Adds the common options: --log-level (messages on stderr) and --quiet
// (nothing on stderr but an error line: no progress, no log messages, which
// run.log still receives; pass InitLogging(quiet ? "off" : level)).
void AddCommonOptions(CLI::App& cli, std::string* log_level, bool* quiet);

int RunEval(int argc, char** argv);
int RunDemo(int argc, char** argv);
int RunInfo(int argc, char** argv);
int RunOdometry(int argc, char** argv);
int RunSimulate(int argc, char** argv);
int RunTrack(int argc, char** argv);

}  // namespace traverse::app
