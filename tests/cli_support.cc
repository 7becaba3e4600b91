#include "cli_support.h"

#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "test_support.h"

namespace traverse::testing {
namespace {

std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

std::string Slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

CliResult RunCli(const std::vector<std::string>& args) {
  TempDir dir;
  std::string cmd = Quote(TRAVERSE_CLI);
  for (const std::string& a : args) cmd += " " + Quote(a);
  cmd += " >" + Quote((dir / "out").string()) + " 2>" + Quote((dir / "err").string());
  const int status = std::system(cmd.c_str());
  CliResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = Slurp(dir / "out");
  r.err = Slurp(dir / "err");
  return r;
}

std::filesystem::path SharedTinySimulation() {
  return SharedFixture("cli-sim-tiny", TRAVERSE_CLI, [](const std::filesystem::path& d) {
           const auto r = RunCli({"simulate", "--scenario", "tiny", "--out", (d / "sim").string(), "--threads", "2",
                                  "--log-level", "warn"});
           if (r.exit_code != 0) throw std::runtime_error("traverse simulate failed: " + r.err);
         }) /
         "sim";
}

TempDir* TinySimulationSuite::dir_ = nullptr;
std::filesystem::path* TinySimulationSuite::sim_ = nullptr;

void TinySimulationSuite::SetUpTestSuite() {
  dir_ = new TempDir();
  sim_ = new std::filesystem::path(SharedTinySimulation());
}

void TinySimulationSuite::TearDownTestSuite() {
  delete sim_;
  delete dir_;
  sim_ = nullptr;
  dir_ = nullptr;
}

const std::filesystem::path& TinySimulationSuite::Scratch() { return dir_->path(); }

std::filesystem::path TinySimulationSuite::Copy(const std::string& name) {
  const std::filesystem::path to = Scratch() / name;
  std::filesystem::remove_all(to);
  std::filesystem::copy(Sim(), to, std::filesystem::copy_options::recursive);
  return to;
}

int CountLines(const std::string& text) {
  int n = 0;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty()) ++n;
  }
  return n;
}

}  // namespace traverse::testing
