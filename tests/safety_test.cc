// Data safety and resource limits of the fieldcal tool, run as a separate
// process: an output that is one of the inputs (under any name) is refused
// before anything is read; pipes, "-" and devices are written through, not
// replaced; a full disk, SIGINT and SIGTERM leave no file and the previous
// output intact (SIGINT and SIGTERM also for benchmarks/paper_figures);
// huge thread counts are capped; bad noise levels and columns named twice
// are refused; a recording too large for the memory allowed is refused
// before the estimate allocates it.
#include <fcntl.h>
#include <glog/logging.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "fieldcal/io/atomic_file.h"

namespace fieldcal {
namespace {

// Under AddressSanitizer (the CI's second stage) the tool reserves terabytes
// of shadow address space, which `ulimit -v` forbids, and its runtime must
// be the first library loaded, which the ENOSPC shim's LD_PRELOAD breaks:
// those tests run in the plain build only.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#define SKIP_UNDER_ADDRESS_SANITIZER()                                     \
  if (kAddressSanitizer) {                                                 \
    GTEST_SKIP() << "AddressSanitizer: no ulimit -v, no LD_PRELOAD shim"; \
  }

namespace fs = std::filesystem;

constexpr int kOk = 0;
constexpr int kBadInput = 2;
constexpr int kIoError = 5;
constexpr auto kTimeout = std::chrono::seconds(120);

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void WriteFile(const fs::path& path, const std::string& contents) {
  std::ofstream(path, std::ios::binary) << contents;
}

fs::path MakeTempDir(const std::string& prefix) {
  std::string dir = (fs::temp_directory_path() / (prefix + ".XXXXXX")).string();
  CHECK_NE(mkdtemp(dir.data()), nullptr) << dir;
  return fs::canonical(dir);
}

// Names in `dir` (not recursive).
std::set<std::string> Listing(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    names.insert(entry.path().filename().string());
  }
  return names;
}

struct Launch {
  std::vector<std::string> env;  ///< NAME=value, added to the environment
  long address_space_kb = 0;     ///< ulimit -v; 0: none
  std::string program = FIELDCAL_BINARY;
};

struct Child {
  pid_t pid = -1;
  fs::path capture;
};

struct Result {
  int exit_code = -1;  ///< 128 + signal if killed
  std::string out;
  std::string err;
};

// Starts the program (fieldcal unless `launch` says) with `args` in `dir`,
// stdin /dev/null, stdout and stderr captured outside `dir`.
Child Start(const fs::path& dir, const std::vector<std::string>& args,
            const Launch& launch = {}) {
  Child child;
  child.capture = MakeTempDir("safety_test_capture");
  const std::string out = (child.capture / "stdout").string();
  const std::string err = (child.capture / "stderr").string();
  std::vector<std::string> strings = {launch.program};
  strings.insert(strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : strings) argv.push_back(s.data());
  argv.push_back(nullptr);
  child.pid = fork();
  CHECK_GE(child.pid, 0) << "fork failed";
  if (child.pid == 0) {
    for (const std::string& e : launch.env) putenv(strdup(e.c_str()));
    if (launch.address_space_kb > 0) {
      const rlim_t bytes = static_cast<rlim_t>(launch.address_space_kb) * 1024;
      const struct rlimit limit = {bytes, bytes};
      if (setrlimit(RLIMIT_AS, &limit) != 0) _exit(126);
    }
    const int in_fd = open("/dev/null", O_RDONLY);
    const int out_fd = open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err_fd = open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (in_fd < 0 || out_fd < 0 || err_fd < 0 || chdir(dir.c_str()) != 0 ||
        dup2(in_fd, 0) < 0 || dup2(out_fd, 1) < 0 || dup2(err_fd, 2) < 0) {
      _exit(126);
    }
    execv(argv[0], argv.data());
    _exit(127);
  }
  return child;
}

Result Wait(const Child& child) {
  const auto deadline = std::chrono::steady_clock::now() + kTimeout;
  int status = 0;
  while (waitpid(child.pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      kill(child.pid, SIGKILL);
      waitpid(child.pid, &status, 0);
      ADD_FAILURE() << "timed out";
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  Result result;
  result.exit_code =
      WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  result.out = ReadFile(child.capture / "stdout");
  result.err = ReadFile(child.capture / "stderr");
  fs::remove_all(child.capture);
  return result;
}

// Waits until the child catches `signal` (its SigCgt in /proc), so that a
// signal sent next meets the tool's handler, not the default action, however
// slowly the process starts (under a sanitizer on a loaded machine, it took
// more than the half second the tests wait into the work).
void AwaitHandler(pid_t pid, int signal) {
  const auto deadline = std::chrono::steady_clock::now() + kTimeout;
  const std::string status = "/proc/" + std::to_string(pid) + "/status";
  while (std::chrono::steady_clock::now() < deadline) {
    std::ifstream in(status);
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind("SigCgt:", 0) != 0) continue;
      const unsigned long long caught = std::stoull(line.substr(7), nullptr, 16);
      if (caught >> (signal - 1) & 1) return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ADD_FAILURE() << "signal " << signal << " never caught by " << pid;
}

Result RunFieldcal(const fs::path& dir, const std::vector<std::string>& args,
           const Launch& launch = {}) {
  return Wait(Start(dir, args, launch));
}

std::string Show(const std::vector<std::string>& args) {
  std::string shown = "fieldcal";
  for (const std::string& a : args) shown += " " + a;
  return shown;
}

// A failure: the code, and one line on stderr holding `text`.
void ExpectFailure(const Result& r, int code, const std::string& text,
                   const std::string& context) {
  EXPECT_EQ(r.exit_code, code) << context << "\n" << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1)
      << context << "\n" << r.err;
  EXPECT_NE(r.err.find(text), std::string::npos) << context << "\n" << r.err;
}

class SafetyTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = MakeTempDir("safety_test"); }
  void TearDown() override { fs::remove_all(dir_); }

  // A simulated recording `name` (and its truth, truth.json).
  void Simulate(const std::string& name, int samples = 300) {
    ASSERT_EQ(RunFieldcal(dir_, {"simulate", "--output", name, "--truth_output",
                         "truth.json", "--samples", std::to_string(samples)})
                  .exit_code,
              kOk);
  }

  fs::path dir_;
};

// Every subcommand with its file flags: inputs, then outputs.
struct FileFlags {
  std::string command;
  std::vector<std::string> inputs;
  std::vector<std::string> outputs;
};

const std::vector<FileFlags>& AllFileFlags() {
  static const std::vector<FileFlags> kFlags = {
      {"calibrate",
       {"input", "acc_input", "mag_calibration", "acc_calibration", "prior"},
       {"output", "rejected_output"}},
      {"apply", {"input", "calibration"}, {"output"}},
      {"compare",
       {"input", "calibrations", "peer_input", "reference_attitude"},
       {"output"}},
      {"report", {"input", "calibration"}, {"output"}},
      {"simulate", {}, {"output", "truth_output"}},
      {"crlb", {"input", "truth"}, {"output"}},
      {"export", {"calibration"}, {"output"}},
      {"montecarlo", {}, {"output", "markdown"}},
  };
  return kFlags;
}

// Another name of `file` in `dir` (the same, ./, a symbolic or a hard link),
// by `form`; links are made here.
std::string OtherName(const fs::path& dir, const std::string& file, int form) {
  switch (form % 4) {
    case 0:
      return file;
    case 1:
      return "./" + file;
    case 2:
      fs::create_symlink(file, dir / ("sym_" + file));
      return "sym_" + file;
    default:
      fs::create_hard_link(dir / file, dir / ("hard_" + file));
      return "hard_" + file;
  }
}

// Each output flag naming each input (and each other output) of its
// subcommand, under the four names of a file: refused before reading,
// exit 2, the file untouched.
TEST_F(SafetyTest, OutputThatIsAnInputIsRefused) {
  int form = 0;
  for (const FileFlags& f : AllFileFlags()) {
    std::vector<std::pair<std::string, std::string>> targets;  // flag, file
    for (const std::string& in : f.inputs) targets.emplace_back(in, "");
    for (size_t o = 1; o < f.outputs.size(); ++o) {
      targets.emplace_back(f.outputs[0], "");
    }
    for (const std::string& out : f.outputs) {
      for (const auto& target : targets) {
        if (target.first == out) continue;
        const fs::path dir = MakeTempDir("safety_test_case");
        std::map<std::string, std::string> value;
        std::vector<std::string> args = {f.command};
        for (const std::string& in : f.inputs) value[in] = "in_" + in + ".txt";
        for (const std::string& o : f.outputs) value[o] = "out_" + o + ".txt";
        const std::string victim = value[target.first];
        WriteFile(dir / victim, "precious\n");
        // --calibrations is a list: the victim second.
        const std::string name = OtherName(dir, victim, form++);
        value[out] = name;
        if (target.first == "calibrations") {
          WriteFile(dir / "first.json", "{}\n");
          value["calibrations"] = "first.json," + victim;
        }
        for (const auto& [flag, path] : value) {
          args.insert(args.end(), {"--" + flag, path});
        }
        const std::set<std::string> before = Listing(dir);
        const Result r = RunFieldcal(dir, args);
        ExpectFailure(r, kBadInput, "refusing to overwrite", Show(args));
        EXPECT_NE(r.err.find("--" + out + " '" + name + "'"),
                  std::string::npos)
            << r.err;
        EXPECT_EQ(ReadFile(dir / victim), "precious\n") << Show(args);
        EXPECT_EQ(Listing(dir), before) << Show(args);
        fs::remove_all(dir);
      }
    }
  }
}

// A batch whose outputs would include one of its inputs (another device's
// calibration file, its own manifest as the summary) is refused before any
// device runs.
TEST_F(SafetyTest, BatchOutputThatIsAnInputIsRefused) {
  Simulate("rec.csv");
  fs::create_directory(dir_ / "out");
  WriteFile(dir_ / "out/b.json", "precious\n");
  WriteFile(dir_ / "devices.csv", "device,input\na,out/b.json\nb,rec.csv\n");
  WriteFile(dir_ / "out/summary.csv", "device,input\na,../rec.csv\n");
  for (const std::string manifest : {"devices.csv", "out/summary.csv"}) {
    const std::set<std::string> before = Listing(dir_);
    const std::vector<std::string> args = {"batch", "--manifest", manifest,
                                           "--output_dir", "out"};
    ExpectFailure(RunFieldcal(dir_, args), kBadInput, "refusing to overwrite",
                  Show(args));
    EXPECT_EQ(Listing(dir_), before) << Show(args);
  }
  EXPECT_EQ(ReadFile(dir_ / "out/b.json"), "precious\n");
}

// Stopped mid-batch, batch passes the signal on to its running devices:
// every calibration file left is whole, no summary is written, and nothing
// is written after it has ended.
TEST_F(SafetyTest, InterruptedBatchLeavesWholeDevicesOnly) {
  Simulate("rec.csv", 3000);
  std::string manifest = "device,input\n";
  for (int d = 0; d < 40; ++d) manifest += "d" + std::to_string(d) + ",rec.csv\n";
  WriteFile(dir_ / "devices.csv", manifest);
  const std::vector<std::string> args = {"batch", "--manifest", "devices.csv",
                                         "--output_dir", "out", "--jobs", "2"};
  const Child child = Start(dir_, args);
  AwaitHandler(child.pid, SIGTERM);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  kill(child.pid, SIGTERM);
  const Result r = Wait(child);
  EXPECT_EQ(r.exit_code, 128 + SIGTERM) << r.err;
  const std::string line = "fieldcal: terminated (SIGTERM)\n";
  ASSERT_GE(r.err.size(), line.size());
  EXPECT_EQ(r.err.substr(r.err.size() - line.size()), line) << r.err;
  const std::set<std::string> left = Listing(dir_ / "out");
  EXPECT_EQ(left.count("summary.csv"), 0u);
  for (const std::string& name : left) {
    EXPECT_EQ(name.find(".tmp."), std::string::npos) << "a temporary left: " << name;
    if (fs::path(name).extension() == ".json") {
      EXPECT_TRUE(nlohmann::json::accept(ReadFile(dir_ / "out" / name))) << name;
    }
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  EXPECT_EQ(Listing(dir_ / "out"), left) << "a device went on after the batch";
}

// Neither file exists yet: the canonical paths are compared.
TEST_F(SafetyTest, OutputThatIsAMissingInputIsRefused) {
  const std::vector<std::string> args = {"calibrate", "--input", "new.csv",
                                         "--output", "./sub/../new.csv"};
  fs::create_directory(dir_ / "sub");
  ExpectFailure(RunFieldcal(dir_, args), kBadInput, "refusing to overwrite",
                Show(args));
  EXPECT_FALSE(fs::exists(dir_ / "new.csv"));
}

TEST_F(SafetyTest, NamedPipeIsWrittenThrough) {
  const fs::path pipe = dir_ / "pipe";
  ASSERT_EQ(mkfifo(pipe.c_str(), 0600), 0);
  std::string read;
  std::thread reader([&] { read = ReadFile(pipe); });
  const Result r = RunFieldcal(dir_, {"simulate", "--output", "pipe"});
  reader.join();
  EXPECT_EQ(r.exit_code, kOk) << r.err;
  EXPECT_EQ(read.rfind("t,mx,my,mz", 0), 0u) << read.substr(0, 100);
  struct stat info;
  ASSERT_EQ(lstat(pipe.c_str(), &info), 0);
  EXPECT_TRUE(S_ISFIFO(info.st_mode)) << "the pipe was replaced";
  EXPECT_EQ(Listing(dir_), std::set<std::string>{"pipe"});
}

TEST_F(SafetyTest, DashIsStandardOutput) {
  Result r = RunFieldcal(dir_, {"simulate", "--output", "-"});
  EXPECT_EQ(r.exit_code, kOk) << r.err;
  EXPECT_EQ(r.out.rfind("t,mx,my,mz", 0), 0u);
  EXPECT_TRUE(Listing(dir_).empty());
  Simulate("rec.csv");
  r = RunFieldcal(dir_, {"calibrate", "--input", "rec.csv", "--output", "-"});
  EXPECT_EQ(r.exit_code, kOk) << r.err;
  // The calibration alone on stdout; the summary went to stderr.
  EXPECT_TRUE(nlohmann::json::parse(r.out).contains("magnetometer"));
  EXPECT_NE(r.err.find("fieldcal calibration"), std::string::npos);
}

// The link stays a link; its target is replaced.
TEST_F(SafetyTest, SymbolicLinkOutputKeepsTheLink) {
  WriteFile(dir_ / "target.csv", "old\n");
  fs::create_symlink("target.csv", dir_ / "link.csv");
  ASSERT_EQ(RunFieldcal(dir_, {"simulate", "--output", "link.csv"}).exit_code, kOk);
  EXPECT_TRUE(fs::is_symlink(dir_ / "link.csv"));
  EXPECT_EQ(ReadFile(dir_ / "target.csv").rfind("t,mx", 0), 0u);
}

TEST_F(SafetyTest, HugeThreadCountIsCapped) {
  Simulate("rec.csv");
  Result r = RunFieldcal(dir_, {"calibrate", "--input", "rec.csv", "--num_threads",
                        "100000", "--output", "cal.json"});
  EXPECT_EQ(r.exit_code, kOk) << r.err;
  r = RunFieldcal(dir_, {"montecarlo", "--runs", "2", "--methods", "two_step",
                 "--bound=false", "--num_threads", "100000", "--output",
                 "mc.json"});
  ASSERT_EQ(r.exit_code, kOk) << r.err;
  const int cores = std::max(1u, std::thread::hardware_concurrency());
  EXPECT_EQ(nlohmann::json::parse(ReadFile(dir_ / "mc.json"))["threads"],
            4 * cores);
}

TEST_F(SafetyTest, BadNoiseLevelsAreRefused) {
  Simulate("rec.csv");
  for (const std::string flag : {"--mag_noise", "--acc_noise"}) {
    for (const std::string value : {"0", "-1", "-0.5"}) {
      const std::vector<std::vector<std::string>> commands = {
          {"simulate", "--output", "sim.csv", flag, value},
          {"crlb", "--truth", "truth.json", "--input", "rec.csv", "--output",
           "bound.json", flag, value},
          {"calibrate", "--input", "rec.csv", "--output", "cal.json", flag,
           value}};
      for (const auto& args : commands) {
        ExpectFailure(RunFieldcal(dir_, args), kBadInput,
                      flag + " must be positive", Show(args));
      }
    }
  }
  EXPECT_EQ(Listing(dir_), (std::set<std::string>{"rec.csv", "truth.json"}));
}

TEST_F(SafetyTest, ColumnNamedTwiceIsRefused) {
  Simulate("rec.csv");
  for (const std::string columns : {"1,1,1", "mx,my,mx", "1,mx,3"}) {
    const std::vector<std::string> args = {"calibrate", "--input", "rec.csv",
                                           "--mag_columns", columns};
    ExpectFailure(RunFieldcal(dir_, args), kBadInput, "twice", Show(args));
  }
}

// A long run stopped by a signal `delay` after its handler is up: its code,
// one line, no file left.
void ExpectInterrupted(const fs::path& dir, const std::vector<std::string>& args,
                       int signal, const std::string& line,
                       std::chrono::milliseconds delay,
                       const Launch& launch = {}) {
  const std::set<std::string> before = Listing(dir);
  const Child child = Start(dir, args, launch);
  AwaitHandler(child.pid, signal);
  std::this_thread::sleep_for(delay);
  kill(child.pid, signal);
  const Result r = Wait(child);
  EXPECT_EQ(r.exit_code, 128 + signal) << Show(args) << "\n" << r.err;
  // Progress lines may come first; the last line says why it stopped.
  ASSERT_GE(r.err.size(), line.size()) << r.err;
  EXPECT_EQ(r.err.substr(r.err.size() - line.size()), line) << r.err;
  EXPECT_EQ(Listing(dir), before) << Show(args);
}

TEST_F(SafetyTest, InterruptedMonteCarloLeavesNothing) {
  const std::vector<std::string> args = {
      "montecarlo", "--runs",   "100000",  "--methods", "joint",
      "--output",   "mc.json",  "--markdown", "mc.md"};
  ExpectInterrupted(dir_, args, SIGINT, "fieldcal: interrupted (SIGINT)\n",
                    std::chrono::milliseconds(500));
  ExpectInterrupted(dir_, args, SIGTERM, "fieldcal: terminated (SIGTERM)\n",
                    std::chrono::milliseconds(500));
}

TEST_F(SafetyTest, InterruptedMlCalibrationLeavesNothing) {
  Simulate("big.csv", 100000);
  const std::vector<std::string> args = {
      "calibrate", "--input", "big.csv", "--method", "ml", "--output",
      "cal.json", "--rejected_output", "rejected.csv"};
  ExpectInterrupted(dir_, args, SIGTERM, "fieldcal: terminated (SIGTERM)\n",
                    std::chrono::milliseconds(1500));
}

// paper_figures into the folder it runs in: Figures 1 and 2 from 20 runs
// (a fraction of a second), then Figure 3 from a million runs at N = 1000.
// Stopped in Figure 3, it leaves no file: it wrote Figures 1 and 2 as soon
// as they were done.
TEST_F(SafetyTest, InterruptedPaperFiguresLeavesNothing) {
  if (std::string(PAPER_FIGURES_BINARY).empty()) {
    GTEST_SKIP() << "paper_figures is not built (FIELDCAL_BUILD_BENCHMARKS=OFF)";
  }
  const std::vector<std::string> args = {
      "--runs",       "20",      "--sample_counts",       "1000",
      "--sweep_runs", "1000000", "--sweep_sample_budget", "1000000000",
      "--output_dir", "."};
  const Launch launch = {{}, 0, PAPER_FIGURES_BINARY};
  ExpectInterrupted(dir_, args, SIGINT, "fieldcal: interrupted (SIGINT)\n",
                    std::chrono::milliseconds(1000), launch);
  ExpectInterrupted(dir_, args, SIGTERM, "fieldcal: terminated (SIGTERM)\n",
                    std::chrono::milliseconds(1000), launch);
  EXPECT_TRUE(Listing(dir_).empty());
}

// Set before the temporaries are done: nothing is written.
TEST_F(SafetyTest, CancelledWriteLeavesNothing) {
  WriteFile(dir_ / "a.json", "old\n");
  const std::atomic<bool> cancel{true};
  const Status s = io::WriteFilesAtomically(
      {{(dir_ / "a.json").string(), "new\n"}, {(dir_ / "b.json").string(), ""}},
      &cancel);
  EXPECT_EQ(s.code(), StatusCode::kCancelled);
  EXPECT_EQ(Listing(dir_), std::set<std::string>{"a.json"});
  EXPECT_EQ(ReadFile(dir_ / "a.json"), "old\n");
}

// A full disk, at write() and at fsync(): exit 5, "No space left", the
// previous file intact, no temporary left.
TEST_F(SafetyTest, FullDiskKeepsThePreviousFile) {
  SKIP_UNDER_ADDRESS_SANITIZER();
  Simulate("rec.csv");
  const fs::path out = dir_ / "out";
  fs::create_directory(out);
  WriteFile(out / "cal.json", "previous\n");
  for (const std::string at : {"write", "fsync"}) {
    const std::vector<std::string> args = {
        "calibrate", "--input", "rec.csv", "--output", "out/cal.json",
        "--rejected_output", "out/rejected.csv"};
    const Launch launch = {{std::string("LD_PRELOAD=") + ENOSPC_SHIM,
                            "FIELDCAL_ENOSPC_DIR=" + out.string(),
                            "FIELDCAL_ENOSPC_AT=" + at}};
    ExpectFailure(RunFieldcal(dir_, args, launch), kIoError,
                  "No space left on device", at);
    EXPECT_EQ(ReadFile(out / "cal.json"), "previous\n") << at;
    EXPECT_EQ(Listing(out), std::set<std::string>{"cal.json"}) << at;
  }
}

// An export onto a full disk: exit 5, the previous file intact.
TEST_F(SafetyTest, FullDiskKeepsThePreviousExport) {
  SKIP_UNDER_ADDRESS_SANITIZER();
  Simulate("rec.csv");
  const fs::path out = dir_ / "out";
  fs::create_directory(out);
  WriteFile(out / "cal.h", "previous\n");
  const std::vector<std::string> args = {"export", "--calibration",
                                         "truth.json", "--format", "c_header",
                                         "--output", "out/cal.h"};
  const Launch launch = {{std::string("LD_PRELOAD=") + ENOSPC_SHIM,
                          "FIELDCAL_ENOSPC_DIR=" + out.string(),
                          "FIELDCAL_ENOSPC_AT=write"}};
  ExpectFailure(RunFieldcal(dir_, args, launch), kIoError,
                "No space left on device", Show(args));
  EXPECT_EQ(ReadFile(out / "cal.h"), "previous\n");
  EXPECT_EQ(Listing(out), std::set<std::string>{"cal.h"});
}

// The README's bundled calibration runs under ulimit -v 500000 despite the
// allocator's address-space reservation.
TEST_F(SafetyTest, BundledCalibrationRunsUnderAddressSpaceLimit) {
  SKIP_UNDER_ADDRESS_SANITIZER();
  const std::string data =
      std::string(FIELDCAL_SOURCE_DIR) + "/data/nexus5/calib_mag_Nexus5_d1/";
  const Result r = RunFieldcal(
      dir_,
      {"calibrate", "--input", data + "magnetometer.txt", "--acc_input",
       data + "accelerometer.txt", "--mag_columns", "1,2,3", "--acc_columns",
       "1,2,3", "--time_column", "0", "--field_norm", "47.06",
       "--gravity_norm", "9.80665", "--output", "nexus5_d1.json"},
      {{}, 500000});
  EXPECT_EQ(r.exit_code, kOk) << r.err;
  EXPECT_TRUE(fs::exists(dir_ / "nexus5_d1.json"));
}

// 10^5 samples: about 400 MB for the ml (the table read takes less than
// 200 MB, the joint's limit).
TEST_F(SafetyTest, RecordingTooLargeForMemoryIsRefused) {
  SKIP_UNDER_ADDRESS_SANITIZER();
  Simulate("big.csv", 100000);
  const std::vector<std::string> args = {"calibrate", "--input", "big.csv",
                                         "--method", "ml", "--output",
                                         "cal.json"};
  ExpectFailure(RunFieldcal(dir_, args, {{}, 300000}), kBadInput,
                "100000 samples need about 400 MB for --method ml",
                Show(args));
  EXPECT_EQ(Listing(dir_), (std::set<std::string>{"big.csv", "truth.json"}));
}

// Under a cgroup v2 memory limit, where this process's cgroup lets it make
// one (a container usually does not).
TEST_F(SafetyTest, BundledCalibrationRunsUnderCgroupMemoryLimit) {
  SKIP_UNDER_ADDRESS_SANITIZER();
  std::ifstream cgroup_file("/proc/self/cgroup");
  std::string line, own;
  while (std::getline(cgroup_file, line)) {
    if (line.rfind("0::", 0) == 0) own = line.substr(3);
  }
  const fs::path parent = fs::path("/sys/fs/cgroup") / own.substr(own.empty() ? 0 : 1);
  const fs::path group = parent / ("fieldcal_safety_" + std::to_string(getpid()));
  std::error_code error;
  if (own.empty() || !fs::exists(parent / "memory.max") ||
      !fs::create_directory(group, error)) {
    GTEST_SKIP() << "no cgroup v2 memory controller this test may use";
  }
  WriteFile(group / "memory.max", "400000000\n");
  const std::string data =
      std::string(FIELDCAL_SOURCE_DIR) + "/data/nexus5/calib_mag_Nexus5_d1/";
  const Child child =
      Start(dir_, {"calibrate", "--input", data + "magnetometer.txt",
                   "--acc_input", data + "accelerometer.txt", "--mag_columns",
                   "1,2,3", "--acc_columns", "1,2,3", "--time_column", "0",
                   "--output", "cal.json"});
  WriteFile(group / "cgroup.procs", std::to_string(child.pid) + "\n");
  const Result r = Wait(child);
  fs::remove(group, error);
  EXPECT_EQ(r.exit_code, kOk) << r.err;
}

}  // namespace
}  // namespace fieldcal
