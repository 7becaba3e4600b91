// The commands under bad input and faults (docs/reliability.md): one
// regression test per class of case. Each class is tried on every command
// or reader it applies to; the expectation is always the README's: exit 2
// with one line naming the file or option, or a flagged fallback where the
// docs promise one; no input overwritten; a product folder complete or absent.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fcntl.h>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <thread>

#include "cli_support.h"
#include "test_support.h"
#include "traverse/io/dataset.h"
#include "traverse/util/text.h"

extern char** environ;

namespace traverse {
namespace {

using testing::CountLines;
using testing::RunCli;
using testing::WriteText;
namespace fs = std::filesystem;

nlohmann::json ReadJson(const fs::path& p) { return nlohmann::json::parse(ReadFileBytes(p)); }

// Every regular file under `dir` (relative path -> bytes).
std::map<std::string, std::string> Snapshot(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = ReadFileBytes(e.path());
  }
  return files;
}

// A run that must be refused: exit 2, exactly one line naming `mention`.
void ExpectOneLine(const testing::CliResult& r, const std::string& mention, const std::string& what) {
  EXPECT_EQ(r.exit_code, 2) << what << ": " << r.err;
  EXPECT_EQ(CountLines(r.err), 1) << what << ": " << r.err;
  EXPECT_EQ(r.err.find("internal error"), std::string::npos) << what << ": " << r.err;
  EXPECT_NE(r.err.find(mention), std::string::npos) << what << ": expected '" << mention << "' in: " << r.err;
}

// The simulated `tiny` traverse (13 stereo pairs at 320x240 with wheels, IMU
// and ground truth), shared by this suite's processes; tests damage copies.
class CliReliability : public testing::TinySimulationSuite {
 protected:
  static fs::path Ws(const std::string& name) { return Scratch() / name; }
  static void EditManifest(const fs::path& ds, const std::function<void(nlohmann::json&)>& edit) {
    nlohmann::json m = ReadJson(ds / "dataset.json");
    edit(m);
    WriteText(ds / "dataset.json", m.dump(2));
  }
};

// Class 1: numbers a double cannot hold, and integers beyond 64 bits, in
// each JSON input: the reader's file/field line, not an internal error.
TEST_F(CliReliability, JsonNumbersBeyondTheirRangeAreOneLine) {
  const fs::path ds = Copy("numbers");
  const std::string original = ReadFileBytes(ds / "dataset.json");
  struct Case {
    std::string from, to, mention;
  };
  const nlohmann::json m = nlohmann::json::parse(original);
  const std::string fx = nlohmann::json(m["cameras"][0]["fx"]).dump();
  const std::string width = nlohmann::json(m["cameras"][0]["width"]).dump();
  const std::vector<Case> cases = {
      {"\"fx\": " + fx, "\"fx\": 1e400", "cameras[0].fx: expected a number within the range of a double, got 1e400"},
      {"\"fx\": " + fx, "\"fx\": -1e400", "cameras[0].fx: expected a number within the range of a double, got -1e400"},
      {"\"width\": " + width, "\"width\": 9223372036854775808", "cameras[0].width: expected an integer within 64-bit"},
      {"\"width\": " + width, "\"width\": 18446744073709551616", "cameras[0].width: expected an integer"},
  };
  for (const Case& c : cases) {
    std::string text = m.dump(2);
    const size_t at = text.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    text.replace(at, c.from.size(), c.to);
    WriteText(ds / "dataset.json", text);
    ExpectOneLine(RunCli({"info", ds.string()}), c.mention, "info " + c.to);
    ExpectOneLine(RunCli({"odometry", ds.string(), "--out", Ws("ws-numbers").string(), "--quiet"}), c.mention,
                  "odometry " + c.to);
    EXPECT_FALSE(fs::exists(Ws("ws-numbers")));
  }
  // The Devon Island calibration is JSON too.
  if (fs::exists(testing::DataDir() / "devon_island")) {
    const fs::path devon = Scratch() / "devon-numbers";
    fs::copy(testing::DataDir() / "devon_island", devon, fs::copy_options::recursive);
    nlohmann::json c = ReadJson(devon / "calibration.json");
    std::string text = c.dump(2);
    const std::string from = "\"baseline_m\": " + nlohmann::json(c["baseline_m"]).dump();
    text.replace(text.find(from), from.size(), "\"baseline_m\": 1e999");
    WriteText(devon / "calibration.json", text);
    ExpectOneLine(RunCli({"odometry", devon.string(), "--out", Ws("ws-devon-numbers").string(), "--quiet"}),
                  "baseline_m: expected a number within the range of a double, got 1e999", "devon 1e999");
  }
}

// Class 2: nesting that would overflow the stack of a recursive copy, in a
// member the reader keeps (metadata) and at the root.
TEST_F(CliReliability, DeepNestingIsRefusedNotACrash) {
  const fs::path ds = Copy("nesting");
  const std::string deep = std::string(200000, '[') + std::string(200000, ']');
  EditManifest(ds, [](nlohmann::json& m) { m["metadata"] = "DEEP"; });
  std::string text = ReadFileBytes(ds / "dataset.json");
  text.replace(text.find("\"DEEP\""), 6, deep);
  WriteText(ds / "dataset.json", text);
  ExpectOneLine(RunCli({"info", ds.string()}), ": metadata[0][0][0][0][0]...: expected JSON nested at most 100 levels deep",
                "info");
  ExpectOneLine(RunCli({"odometry", ds.string(), "--out", Ws("ws-deep").string(), "--quiet"}),
                ": metadata[0][0][0][0][0]...: expected JSON nested at most 100 levels deep", "odometry");
  WriteText(ds / "dataset.json", std::string(100000, '{'));
  const auto r = RunCli({"info", ds.string()});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
}

// Class 3: a frame of another size than its calibration is a flagged bad
// frame; a camera none of whose frames has that size is refused before work.
TEST_F(CliReliability, FramesOfAnotherSizeAreFlaggedAndAllOfThemRefused) {
  const fs::path ds = Copy("sizes");
  const Dataset d = ReadDataset(ds);
  auto shrink = [&](const std::string& name) {
    const fs::path p = d.ImagePath(name);
    cv::Mat img = cv::imread(p.string(), cv::IMREAD_UNCHANGED), small;
    cv::resize(img, small, cv::Size(img.cols * 3 / 4, img.rows * 3 / 4), 0, 0, cv::INTER_AREA);
    ASSERT_TRUE(cv::imwrite(p.string(), small));
  };
  shrink(d.frames[5].left);
  shrink(d.frames[5].right);
  const auto r = RunCli({"odometry", ds.string(), "--out", Ws("ws-one-size").string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  const nlohmann::json j = ReadJson(Ws("ws-one-size") / "odometry.json");
  EXPECT_EQ(j["summary"]["failed_steps"], 1);
  EXPECT_EQ(j["frames"][5]["fallback"], "deadreckoning");
  EXPECT_NE(j["frames"][5]["reason"].get<std::string>().find("left image of 240x180 px, calibrated 320x240"),
            std::string::npos)
      << j["frames"][5]["reason"];
  EXPECT_TRUE(j["frames"][6]["vo"]["ok"].get<bool>());
  EXPECT_LT(j["summary"]["final_error_pct"].get<double>(), 2.0);

  // Every left image of another size: refused, nothing written.
  for (size_t k = 0; k < d.frames.size(); ++k) {
    if (k != 5) shrink(d.frames[k].left);
  }
  ExpectOneLine(RunCli({"odometry", ds.string(), "--out", Ws("ws-all-sizes").string()}),
                "dataset.json: cameras.left.width/height: expected the size of the camera's images, 320x240 px",
                "stereo, all frames");
  EXPECT_FALSE(fs::exists(Ws("ws-all-sizes")));
  ExpectOneLine(RunCli({"odometry", ds.string(), "--method", "mono", "--out", Ws("ws-all-sizes-mono").string()}),
                "dataset.json: cameras.left.width/height", "mono, all frames");
}

// Class 4: a FIFO, a device or a folder where a file is expected is refused
// by name, never opened (a FIFO would block the reader forever).
TEST_F(CliReliability, NonRegularFilesAreRefusedNotReadOrWaitedFor) {
  const fs::path ds = Copy("special");
  const Dataset d = ReadDataset(ds);
  // A FIFO at an image path.
  const fs::path image = d.ImagePath(d.frames[3].left);
  fs::remove(image);
  ASSERT_EQ(::mkfifo(image.c_str(), 0600), 0);
  ExpectOneLine(RunCli({"odometry", ds.string(), "--out", Ws("ws-fifo").string(), "--quiet"}),
                image.string() + ": frame 3: expected a regular file, got a named pipe (FIFO)", "FIFO image");
  EXPECT_FALSE(fs::exists(Ws("ws-fifo")));
  // A folder at an image path.
  fs::remove(image);
  fs::create_directory(image);
  ExpectOneLine(RunCli({"odometry", ds.string(), "--out", Ws("ws-dir").string(), "--quiet"}),
                image.string() + ": frame 3: expected a regular file, got a folder", "folder image");
  fs::remove(image);
  fs::copy_file(Sim() / d.frames[3].left, image);
  // A device behind a link as the ground truth.
  fs::remove(ds / "groundtruth.tum");
  fs::create_symlink("/dev/zero", ds / "groundtruth.tum");
  ExpectOneLine(RunCli({"info", ds.string()}), "groundtruth.tum: expected a regular file, got a device", "device gt");
  ExpectOneLine(RunCli({"eval", "--gt", (ds / "groundtruth.tum").string(), "--est", (Sim() / "groundtruth.tum").string()}),
                "groundtruth.tum: expected a regular file, got a device", "eval device");
  fs::remove(ds / "groundtruth.tum");
  // A FIFO as the manifest and as frames.csv.
  ASSERT_EQ(::mkfifo((ds / "groundtruth.tum").c_str(), 0600), 0);
  ExpectOneLine(RunCli({"eval", "--gt", (ds / "groundtruth.tum").string(), "--est", (Sim() / "groundtruth.tum").string()}),
                "expected a regular file, got a named pipe (FIFO)", "eval FIFO");
  fs::remove(ds / "frames.csv");
  ASSERT_EQ(::mkfifo((ds / "frames.csv").c_str(), 0600), 0);
  ExpectOneLine(RunCli({"info", ds.string()}), "frames.csv: expected a regular file, got a named pipe (FIFO)",
                "FIFO frames.csv");
}

// Class 5: an output nothing can be written into is one line naming it.
TEST_F(CliReliability, OutputsThatCannotBeWrittenAreOneLine) {
  if (!fs::is_directory("/proc/self")) GTEST_SKIP() << "no /proc on this machine";
  ExpectOneLine(RunCli({"odometry", Sim().string(), "--out", "/proc/self/ws"}),
                "/proc/self/ws: --out: expected a folder that can be created (", "odometry /proc");
  ExpectOneLine(RunCli({"odometry", Sim().string(), "--out", "/proc/self"}),
                "/proc/self: --out: expected a new or empty folder, or a workspace of earlier runs",
                "odometry into /proc/self");
  ExpectOneLine(RunCli({"simulate", "--scenario", "tiny", "--frames", "2", "--out", "/proc/self/ds"}),
                "/proc/self/ds: --out: expected a folder in a place new folders can be made (", "simulate /proc");
  ExpectOneLine(RunCli({"eval", "--gt", (Sim() / "groundtruth.tum").string(), "--est",
                        (Sim() / "groundtruth.tum").string(), "--out", "/proc/self/e.json"}),
                "/proc/self/e.json", "eval /proc");
  // An existing file where the folder should be.
  WriteText(Ws("a-file"), "x");
  ExpectOneLine(RunCli({"odometry", Sim().string(), "--out", Ws("a-file").string()}),
                "a-file: --out: expected a folder, but it is a file", "odometry onto a file");
  EXPECT_EQ(ReadFileBytes(Ws("a-file")), "x");
}

// Class 6: no command writes over one of its inputs.
TEST_F(CliReliability, AnOutputThatIsAnInputIsRefusedAndTheInputKept) {
  const fs::path ds = Copy("inputs");
  const auto before = Snapshot(ds);
  const fs::path gt = ds / "groundtruth.tum";
  ExpectOneLine(RunCli({"eval", "--gt", gt.string(), "--est", gt.string(), "--out", gt.string()}),
                "--out: expected a file other than the input", "eval --out GT");
  fs::create_symlink(gt, Ws("gt-link.tum"));
  ExpectOneLine(RunCli({"eval", "--gt", Ws("gt-link.tum").string(), "--est", gt.string(), "--out", gt.string()}),
                "--out: expected a file other than the input", "eval --out GT via a link");
  ExpectOneLine(RunCli({"odometry", ds.string(), "--out", ds.string()}), "--out: expected a folder apart from the inputs",
                "odometry --out DATASET");
  EXPECT_EQ(Snapshot(ds), before);
}

// The folder in `dir` whose name starts with `prefix` ("" if none).
fs::path FindFolder(const fs::path& dir, const std::string& prefix) {
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().filename().string().rfind(prefix, 0) == 0) return e.path();
  }
  return {};
}

// Spawns `traverse args...` with stdout/stderr to /dev/null; returns its pid.
pid_t Spawn(const std::vector<std::string>& args) {
  std::vector<std::string> all = {TRAVERSE_CLI};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid = -1;
  if (posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ) != 0) pid = -1;
  posix_spawn_file_actions_destroy(&actions);
  return pid;
}

// Kills `pid` once `ready` holds (checked every 5 ms); true when it was
// killed, false when it finished first.
bool KillWhen(pid_t pid, const std::function<bool()>& ready) {
  for (int i = 0; i < 60000; ++i) {
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) return false;
    if (ready()) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return WIFSIGNALED(status);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  return true;
}

// Class 7: a re-run killed mid-way leaves the previous product complete and
// untouched (the new one is staged beside it), never a mix of two runs.
TEST_F(CliReliability, AKilledReRunLeavesThePreviousProductWhole) {
  const fs::path ds = Scratch() / "rerun";
  fs::remove_all(ds);
  ASSERT_EQ(RunCli({"simulate", "--scenario", "tiny", "--frames", "6", "--out", ds.string(), "--quiet"}).exit_code, 0);
  const auto dataset_before = Snapshot(ds);
  const pid_t sim = Spawn({"simulate", "--scenario", "tiny", "--seed", "7", "--out", ds.string(), "--threads", "1"});
  ASSERT_GT(sim, 0);
  const std::string staging_prefix = ".rerun.partial-" + std::to_string(sim) + "-";
  fs::path staging;
  if (KillWhen(sim, [&] {
        staging = FindFolder(Scratch(), staging_prefix);
        return !staging.empty() && fs::exists(staging / "left" / "000001.png");
      })) {
    EXPECT_EQ(Snapshot(ds), dataset_before) << "the killed re-simulation touched the previous dataset";
    EXPECT_TRUE(fs::exists(staging)) << "the staging folder shows the interrupted run";
    fs::remove_all(staging);
  }
  EXPECT_EQ(RunCli({"info", ds.string()}).exit_code, 0);  // old or, had it finished, new: complete either way

  // The same for a workspace: a killed re-run keeps the previous products.
  const fs::path ws = Ws("ws-rerun");
  ASSERT_EQ(RunCli({"odometry", ds.string(), "--out", ws.string(), "--quiet"}).exit_code, 0);
  const auto ws_before = Snapshot(ws);
  const pid_t odo = Spawn({"odometry", Sim().string(), "--out", ws.string()});
  ASSERT_GT(odo, 0);
  const std::string ws_prefix = ".ws-rerun.odometry.partial-" + std::to_string(odo) + "-";
  fs::path ws_staging;
  if (KillWhen(odo, [&] {
        ws_staging = FindFolder(Scratch(), ws_prefix);
        return !ws_staging.empty();
      })) {
    // The previous run's products as they were; only the log tells of the
    // killed run, whose staging folder beside the workspace is left.
    auto after = Snapshot(ws);
    EXPECT_EQ(after["run.log"].rfind(ws_before.at("run.log"), 0), 0u);
    after.erase("run.log");
    auto expected = ws_before;
    expected.erase("run.log");
    EXPECT_EQ(after, expected) << "the killed re-run touched the previous workspace's products";
    EXPECT_TRUE(fs::exists(ws_staging));
    fs::remove_all(ws_staging);
  }
  // A re-run that completes replaces the stage's products, removes those it
  // did not write, keeps the log's history and the other stages' files.
  ASSERT_EQ(RunCli({"odometry", ds.string(), "--out", ws.string(), "--quiet", "--kitti-poses"}).exit_code, 0);
  ASSERT_TRUE(fs::exists(ws / "trajectory.kitti"));
  WriteText(ws / "track.json", "{}");  // another stage's manifest
  ASSERT_EQ(RunCli({"odometry", Sim().string(), "--out", ws.string(), "--quiet"}).exit_code, 0);
  EXPECT_EQ(ReadFileBytes(ws / "run.log").rfind(ws_before.at("run.log"), 0), 0u)
      << "run.log keeps the earlier runs' lines first";
  EXPECT_EQ(ReadJson(ws / "odometry.json")["settings"]["dataset"], Sim().string());
  EXPECT_FALSE(fs::exists(ws / "trajectory.kitti")) << "a product of an earlier run beside this run's";
  EXPECT_EQ(ReadFileBytes(ws / "track.json"), "{}");
  for (const auto& e : fs::directory_iterator(Scratch())) {
    EXPECT_EQ(e.path().filename().string().find(".ws-rerun.odometry.partial-"), std::string::npos) << e.path();
  }
  // A folder of other things is not a workspace: refused, untouched.
  fs::create_directories(Ws("notes"));
  WriteText(Ws("notes") / "todo.txt", "x");
  ExpectOneLine(RunCli({"odometry", Sim().string(), "--out", Ws("notes").string()}),
                "notes: --out: expected a new or empty folder, or a workspace of earlier runs", "odometry into notes");
  EXPECT_EQ(Snapshot(Ws("notes")).size(), 1u);
  // Nor is a folder inside the dataset or around it.
  ExpectOneLine(RunCli({"odometry", ds.string(), "--out", (ds / "left").string()}),
                "--out: expected a folder apart from the inputs", "odometry into the dataset's image folder");
  ExpectOneLine(RunCli({"odometry", ds.string(), "--out", (ds / "ws").string()}),
                "--out: expected a folder apart from the inputs", "odometry into a new folder inside the dataset");
  // A completed re-simulation replaces the dataset whole, leaving nothing beside it.
  ASSERT_EQ(RunCli({"simulate", "--scenario", "tiny", "--frames", "3", "--out", ds.string(), "--quiet"}).exit_code, 0);
  EXPECT_EQ(ReadDataset(ds).frames.size(), 3u);
  EXPECT_FALSE(fs::exists(ds / "left" / "000005.png")) << "a frame of the previous simulation";
  for (const auto& e : fs::directory_iterator(Scratch())) {
    EXPECT_EQ(e.path().filename().string().find(".rerun.p"), std::string::npos) << e.path();
  }
}

// Class 8 is covered per command in cli_simulate_test.cc and
// cli_odometry_test.cc (OutOfRangeOptionsNameTheirFlag); here the options of
// eval and the shared ones.
TEST_F(CliReliability, ImpossibleEvalOptionsNameTheirFlag) {
  const std::string gt = (Sim() / "groundtruth.tum").string();
  ExpectOneLine(RunCli({"eval", "--gt", gt, "--est", gt, "--segments", "0"}), "--segments", "segments 0");
  ExpectOneLine(RunCli({"eval", "--gt", gt, "--est", gt, "--segments", "-5,10"}), "--segments", "segments -5");
  ExpectOneLine(RunCli({"odometry", Sim().string(), "--out", Ws("ws-maxf").string(), "--max-frames", "-1"}),
                "--max-frames", "max-frames -1");
}

// Class 9: a PDS3 label asking for an absurd image (80 GB here, with a
// sparse data file long enough to pass the size check) is refused before
// anything is allocated.
TEST_F(CliReliability, AbsurdPds3AllocationsAreRefusedBeforeAllocating) {
  const fs::path lbl = Ws("huge.lbl");
  WriteText(lbl, "PDS_VERSION_ID = PDS3\r\n^IMAGE = \"HUGE.IMG\"\r\nOBJECT = IMAGE\r\n LINES = 200000\r\n"
                 " LINE_SAMPLES = 200000\r\n SAMPLE_TYPE = MSB_UNSIGNED_INTEGER\r\n SAMPLE_BITS = 16\r\n"
                 "END_OBJECT = IMAGE\r\nEND\r\n");
  { std::ofstream(Ws("HUGE.IMG")) << "x"; }
  std::error_code ec;
  fs::resize_file(Ws("HUGE.IMG"), uintmax_t{80'000'000'000}, ec);  // sparse; the check must not need it
  ExpectOneLine(RunCli({"info", lbl.string()}), "IMAGE/LINES: expected an image of at most 4096 MiB", "info");
  fs::remove(Ws("HUGE.IMG"));
}

// Class 10: --quiet leaves nothing but the error line, and no library
// prints its own: a corrupt PNG mid-run is a flagged frame whose reason is
// libpng's, never a libpng line on stderr.
TEST_F(CliReliability, QuietMeansOneLineAndLibrariesSpeakThroughUs) {
  const fs::path ds = Copy("corrupt-png");
  const Dataset d = ReadDataset(ds);
  std::string png = ReadFileBytes(d.ImagePath(d.frames[4].left));
  png[png.size() / 2] = static_cast<char>(png[png.size() / 2] ^ 0x55);  // a CRC error
  WriteText(d.ImagePath(d.frames[4].left), png);
  std::string cut = ReadFileBytes(d.ImagePath(d.frames[8].right));
  WriteText(d.ImagePath(d.frames[8].right), cut.substr(0, cut.size() / 3));  // truncated
  for (const bool quiet : {true, false}) {
    std::vector<std::string> args = {"odometry", ds.string(), "--out", Ws(quiet ? "ws-q" : "ws-nq").string()};
    if (quiet) args.push_back("--quiet");
    const auto r = RunCli(args);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    // libpng's own lines would start "libpng error:" / "libpng warning:".
    EXPECT_EQ(r.err.find("libpng error"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("libpng warning"), std::string::npos) << r.err;
    if (quiet) EXPECT_EQ(r.err, "");
    const nlohmann::json j = ReadJson(Ws(quiet ? "ws-q" : "ws-nq") / "odometry.json");
    EXPECT_NE(j["frames"][4]["reason"].get<std::string>().find("libpng: "), std::string::npos) << j["frames"][4];
    EXPECT_NE(j["frames"][8]["reason"].get<std::string>().find("unreadable right image"), std::string::npos)
        << j["frames"][8];
    // The log file has what stderr did not.
    EXPECT_NE(ReadFileBytes(Ws(quiet ? "ws-q" : "ws-nq") / "run.log").find("VO step failed"), std::string::npos);
  }
  // A run that fails late with --quiet: the error line alone.
  const fs::path image = d.ImagePath(d.frames[2].left);
  fs::remove(image);
  const auto r = RunCli({"odometry", ds.string(), "--out", Ws("ws-q-fail").string(), "--quiet"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
}

// Class 11: every path in a manifest stays inside the dataset folder.
TEST_F(CliReliability, ManifestPathsMayNotLeaveTheDataset) {
  const fs::path ds = Copy("escape");
  const std::string original = ReadFileBytes(ds / "dataset.json");
  struct Case {
    std::function<void(nlohmann::json&)> edit;
    std::string mention;
  };
  const std::vector<Case> cases = {
      {[](nlohmann::json& m) { m["frames"] = "../escape/frames.csv"; }, "dataset.json: frames: expected a relative path inside"},
      {[&](nlohmann::json& m) { m["frames"] = (ds / "frames.csv").string(); }, "dataset.json: frames: expected a relative path inside"},
      {[](nlohmann::json& m) { m["groundtruth"] = "/etc/passwd"; }, "dataset.json: groundtruth: expected a relative path inside"},
      {[](nlohmann::json& m) { m["imu"]["file"] = "../../imu.csv"; }, "dataset.json: imu.file: expected a relative path inside"},
      {[](nlohmann::json& m) { m["wheels"]["file"] = "/dev/stdin"; }, "dataset.json: wheels.file: expected a relative path inside"},
      {[](nlohmann::json& m) { m["orbital"] = nlohmann::json::array({"../x.tif"}); }, "dataset.json: orbital[0]: expected a raster path inside"},
  };
  for (const Case& c : cases) {
    WriteText(ds / "dataset.json", original);
    EditManifest(ds, c.edit);
    ExpectOneLine(RunCli({"info", ds.string()}), c.mention, c.mention);
  }
  WriteText(ds / "dataset.json", original);
  std::string frames = ReadFileBytes(ds / "frames.csv");
  const size_t at = frames.find("left/000002.png");
  ASSERT_NE(at, std::string::npos);
  frames.replace(at, 15, "../../etc/hosts");
  WriteText(ds / "frames.csv", frames);
  ExpectOneLine(RunCli({"info", ds.string()}), "left/right: expected an image path inside the dataset folder",
                "frames.csv image path");
}

}  // namespace
}  // namespace traverse
