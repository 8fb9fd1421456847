// The fieldcal command line, run as a separate process, over bad input for
// every subcommand: missing, empty, binary, truncated and malformed files,
// huge and non-finite values, degenerate recordings, files that do not
// match, outputs that cannot be written, bad calibration files, bad flags.
// Each case must exit with its documented code, say what is wrong in one
// line on stderr and leave no file behind (and its inputs untouched); the
// few inputs that are fine must give their outputs and no error.
// Also: the happy path, and determinism across runs and thread counts.
#include <fcntl.h>
#include <glog/logging.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/testing.h"

namespace fieldcal {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::MakeTempDir;

// Exit codes (README, apps/exit.h).
constexpr int kOk = 0;
constexpr int kUsage = 1;
constexpr int kBadInput = 2;
constexpr int kDegenerate = 3;
constexpr int kFitFailed = 4;
constexpr int kIoError = 5;
constexpr int kSomeFailed = 6;

// Generous, for sanitizer builds; a run this long has hung.
constexpr auto kTimeout = std::chrono::seconds(300);
constexpr char kUnwritable[] = "/nonexistent/x";

struct ProcessResult {
  int exit_code = -1;  ///< 128 + signal if killed
  bool timed_out = false;
  std::string out;
  std::string err;
};

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void WriteFile(const fs::path& path, const std::string& contents) {
  std::ofstream(path, std::ios::binary) << contents;
}

// Runs the fieldcal binary with `args` in `dir`, stdin from /dev/null;
// stdout and stderr are captured in files outside `dir`.
ProcessResult RunFieldcal(const fs::path& dir,
                          const std::vector<std::string>& args) {
  const fs::path capture = MakeTempDir("cli_test_capture");
  const std::string out_path = (capture / "stdout").string();
  const std::string err_path = (capture / "stderr").string();
  std::vector<std::string> strings = {FIELDCAL_BINARY};
  strings.insert(strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : strings) argv.push_back(s.data());
  argv.push_back(nullptr);

  const pid_t pid = fork();
  CHECK_GE(pid, 0) << "fork failed";
  if (pid == 0) {
    const int in = open("/dev/null", O_RDONLY);
    const int out = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (in < 0 || out < 0 || err < 0 || chdir(dir.c_str()) != 0 ||
        dup2(in, 0) < 0 || dup2(out, 1) < 0 || dup2(err, 2) < 0) {
      _exit(126);
    }
    execv(argv[0], argv.data());
    _exit(127);
  }
  ProcessResult run;
  const auto deadline = std::chrono::steady_clock::now() + kTimeout;
  int status = 0;
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      run.timed_out = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  run.exit_code =
      WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  run.out = ReadFile(out_path);
  run.err = ReadFile(err_path);
  fs::remove_all(capture);
  return run;
}

std::string Show(const std::vector<std::string>& args) {
  std::string shown = "fieldcal";
  for (const std::string& a : args) shown += " " + a;
  return shown;
}

// Files in `dir` (names only), recursively.
std::set<std::string> Listing(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    names.insert(fs::relative(entry.path(), dir).string());
  }
  return names;
}

std::vector<std::string> Split(const std::string& text, char delimiter) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream in(text);
  while (std::getline(in, part, delimiter)) parts.push_back(part);
  return parts;
}

std::string Join(const std::vector<std::string>& parts, char delimiter) {
  std::string joined;
  for (size_t i = 0; i < parts.size(); ++i) {
    joined += (i ? std::string(1, delimiter) : "") + parts[i];
  }
  return joined;
}

// The input files every case gets a copy of, made once from a simulated
// recording and its calibration. Columns of a simulated recording:
// t,mx,my,mz,ax,ay,az,qw,qx,qy,qz.
class InputLibrary {
 public:
  enum Column { kT = 0, kMx, kMy, kMz, kAx, kAy, kAz, kQw };

  void Make() {
    dir_ = MakeTempDir("cli_test_inputs");
    Expect(RunFieldcal(dir_, {"simulate", "--output", "good.csv",
                              "--truth_output", "truth.json", "--seed", "7"}));
    Expect(RunFieldcal(
        dir_, {"calibrate", "--input", "good.csv", "--output", "cal.json"}));
    Expect(RunFieldcal(dir_, {"simulate", "--output", "six_poses.csv",
                              "--static_poses", "6"}));
    Expect(RunFieldcal(
        dir_, {"simulate", "--output", "planar.csv", "--tilt_limit_deg", "0"}));
    const std::vector<std::string> lines =
        Split(ReadFile(dir_ / "good.csv"), '\n');
    const std::string& header = lines[0];
    const std::vector<std::string> rows(lines.begin() + 1, lines.end());
    const auto table = [&](const std::vector<std::string>& body) {
      return header + "\n" + Join(body, '\n') + "\n";
    };
    const auto with_field = [&](int row, int column, const std::string& value) {
      std::vector<std::string> body = rows;
      std::vector<std::string> fields = Split(body[row], ',');
      fields[column] = value;
      body[row] = Join(fields, ',');
      return table(body);
    };
    const auto with_columns = [&](const std::vector<int>& set_columns,
                                  const std::string& value) {
      std::vector<std::string> body;
      for (const std::string& row : rows) {
        std::vector<std::string> fields = Split(row, ',');
        for (int c : set_columns) fields[c] = value;
        body.push_back(Join(fields, ','));
      }
      return table(body);
    };

    Add("empty.csv", "");
    std::mt19937 rng(3);
    std::string junk(4096, '\0');
    for (char& c : junk) c = static_cast<char>(rng());
    Add("junk.bin", junk);
    // Cut in the middle of row 150, inside its fifth field.
    const std::string& cut_row = rows[150];
    size_t cut = 0;
    for (int commas = 0; commas < 4; ++commas) cut = cut_row.find(',', cut) + 1;
    Add("truncated.csv",
        table(std::vector<std::string>(rows.begin(), rows.begin() + 150)) +
            cut_row.substr(0, cut + 3));
    Add("huge.csv", with_field(100, kMx, "1e308"));
    Add("nan.csv", with_field(10, kMy, "nan"));
    Add("inf.csv", with_field(10, kAz, "-inf"));
    Add("text.csv", with_field(5, kAx, "abc"));
    std::vector<std::string> ragged = rows;
    ragged[20] += ",1";
    Add("ragged.csv", table(ragged));
    std::vector<std::string> doubled;
    for (const std::string& row : rows) doubled.insert(doubled.end(), 2, row);
    Add("duplicated.csv", table(doubled));
    Add("bad_quaternion.csv", with_field(30, kQw, "5"));
    Add("repeated.csv", table(std::vector<std::string>(rows.size(), rows[0])));
    Add("three.csv",
        table(std::vector<std::string>(rows.begin(), rows.begin() + 3)));
    Add("constant_mx.csv", with_columns({kMx}, "0.5"));
    Add("constant_acc.csv", with_columns({kAx, kAy, kAz}, "0.5"));
    std::vector<std::string> narrow, mag, late_acc;
    for (const std::string& line : lines) {
      const std::vector<std::string> f = Split(line, ',');
      narrow.push_back(Join({f[kT], f[kMx], f[kMy]}, ','));
      mag.push_back(Join({f[kT], f[kMx], f[kMy], f[kMz]}, ','));
      const std::string late_t =
          late_acc.empty() ? f[kT] : std::to_string(std::stod(f[kT]) + 1000);
      late_acc.push_back(Join({late_t, f[kAx], f[kAy], f[kAz]}, ','));
    }
    // The readings alone, without the attitude columns.
    const auto without_attitude = [&](const std::string& text) {
      std::vector<std::string> out;
      for (const std::string& line : Split(text, '\n')) {
        const std::vector<std::string> f = Split(line, ',');
        out.push_back(Join({f.begin(), f.begin() + kQw}, ','));
      }
      return Join(out, '\n') + "\n";
    };
    Add("huge_no_attitude.csv",
        without_attitude(with_field(100, kMx, "1e308")));
    Add("constant_acc_no_attitude.csv",
        without_attitude(with_columns({kAx, kAy, kAz}, "0.5")));
    Add("three_columns.csv", Join(narrow, '\n') + "\n");
    Add("mag.csv", Join(mag, '\n') + "\n");
    Add("acc_late.csv", Join(late_acc, '\n') + "\n");

    const std::string cal_text = ReadFile(dir_ / "cal.json");
    const json cal = json::parse(cal_text);
    const auto edited = [&](const std::function<void(json*)>& edit) {
      json copy = cal;
      edit(&copy);
      return copy.dump(2) + "\n";
    };
    Add("cal_truncated.json", cal_text.substr(0, cal_text.size() / 2));
    Add("cal_array.json", "[1, 2, 3]\n");
    Add("cal_no_mag.json", edited([](json* j) { j->erase("magnetometer"); }));
    Add("cal_no_acc_b.json",
        edited([](json* j) { (*j)["accelerometer"].erase("b"); }));
    Add("cal_no_field_norm.json",
        edited([](json* j) { j->erase("field_norm"); }));
    Add("cal_singular.json", edited([](json* j) {
          (*j)["magnetometer"]["K"] = {{1, 2, 3}, {2, 4, 6}, {0, 0, 1}};
        }));
    Add("cal_null_entry.json",
        edited([](json* j) { (*j)["accelerometer"]["K"][1][1] = nullptr; }));
    Add("cal_short_b.json", edited([](json* j) {
          (*j)["magnetometer"]["b"] = {1, 2};
        }));
    Add("truth_no_noise.json", [&] {
      json truth = json::parse(ReadFile(dir_ / "truth.json"));
      truth.erase("noise");
      return truth.dump(2) + "\n";
    }());
    Add("cal_bad_gauge.json", edited([](json* j) { (*j)["gauge"] = "foo"; }));
    Add("cal_negative_norm.json",
        edited([](json* j) { (*j)["gravity_norm"] = -9.8; }));
    Add("cal_text_norm.json",
        edited([](json* j) { (*j)["field_norm"] = "47.06"; }));
    Add("cal_bad_uncertainty.json",
        edited([](json* j) { (*j)["uncertainty"]["names"] = 3; }));
    Add("cal_unreliable.json",
        edited([](json* j) { (*j)["uncertainty"]["reliable"] = false; }));
    Add("manifest_ok.csv", "device,input\na,good.csv\n");
    Add("manifest_no_device.csv", "input\ngood.csv\n");
    Add("manifest_duplicate.csv", "device,input\na,good.csv\na,good.csv\n");
    Add("manifest_output_flag.csv",
        "device,input,flags\na,good.csv,--output x.json\n");
    Add("manifest_simulate_flag.csv",
        "device,input,flags\na,good.csv,--samples 5\n");
    Add("manifest_open_quote.csv", "device,input\n\"a,good.csv\n");
    fs::create_directory(dir_ / "taken");  // a directory where a file should go
  }

  void Remove() { fs::remove_all(dir_); }

  // Copies every input into `dir`.
  void CopyTo(const fs::path& dir) const {
    fs::copy(dir_, dir, fs::copy_options::recursive);
  }

  // Whether `dir` holds exactly the inputs, unchanged, and `extra`.
  void ExpectOnlyInputs(const fs::path& dir, std::set<std::string> extra,
                        const std::string& context) const {
    std::set<std::string> expected = Listing(dir_);
    expected.insert(extra.begin(), extra.end());
    EXPECT_EQ(Listing(dir), expected) << context << ": files left behind";
    for (const auto& entry : fs::recursive_directory_iterator(dir_)) {
      if (!entry.is_regular_file()) continue;
      const fs::path copy = dir / fs::relative(entry.path(), dir_);
      EXPECT_EQ(ReadFile(copy), ReadFile(entry.path()))
          << context << ": input " << copy << " changed";
    }
  }

  const fs::path& dir() const { return dir_; }

 private:
  void Add(const std::string& name, const std::string& contents) {
    WriteFile(dir_ / name, contents);
  }
  static void Expect(const ProcessResult& run) {
    ASSERT_EQ(run.exit_code, kOk) << run.err;
  }

  fs::path dir_;
};

class CliFixture : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    library_ = new InputLibrary;
    library_->Make();
  }
  static void TearDownTestSuite() {
    library_->Remove();
    delete library_;
    library_ = nullptr;
  }
  void SetUp() override {
    dir_ = MakeTempDir("cli_test_case");
    library_->CopyTo(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  static InputLibrary* library_;
  fs::path dir_;
};

InputLibrary* CliFixture::library_ = nullptr;

struct CliCase {
  std::string name;
  std::vector<std::string> args;
  int exit_code;
  /// Failure: each must appear in the one stderr line. Success: the output
  /// files that must appear.
  std::vector<std::string> expected;
};

// Arguments for a subcommand's usual invocation, with extra arguments.
std::vector<std::string> Joined(std::vector<std::string> args,
                                const std::vector<std::string>& extra) {
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}
std::vector<std::string> Calibrate(const std::string& input,
                                   std::vector<std::string> extra = {}) {
  return Joined({"calibrate", "--input", input, "--output", "out.json"}, extra);
}
std::vector<std::string> Apply(const std::string& calibration,
                               const std::string& input,
                               std::vector<std::string> extra = {}) {
  return Joined({"apply", "--calibration", calibration, "--input", input,
                 "--output", "out.csv"},
                extra);
}
std::vector<std::string> Report(const std::string& calibration,
                                const std::string& input,
                                std::vector<std::string> extra = {}) {
  return Joined({"report", "--calibration", calibration, "--input", input,
                 "--output", "out.html"},
                extra);
}
std::vector<std::string> Compare(const std::string& calibrations,
                                 const std::string& input,
                                 std::vector<std::string> extra = {}) {
  return Joined({"compare", "--calibrations", calibrations, "--input", input,
                 "--output", "out.json"},
                extra);
}
std::vector<std::string> Export(const std::string& calibration,
                                const std::string& format,
                                std::vector<std::string> extra = {}) {
  return Joined({"export", "--calibration", calibration, "--format", format,
                 "--output", "out.txt"},
                extra);
}
std::vector<std::string> Simulate(std::vector<std::string> extra = {}) {
  return Joined(
      {"simulate", "--output", "sim.csv", "--truth_output", "truth_out.json"},
      extra);
}

std::vector<std::string> Crlb(const std::string& truth,
                              const std::string& input,
                              std::vector<std::string> extra = {}) {
  return Joined(
      {"crlb", "--truth", truth, "--input", input, "--output", "bound.json"},
      extra);
}
std::vector<std::string> MonteCarlo(std::vector<std::string> extra) {
  return Joined(
      {"montecarlo", "--runs", "1", "--methods", "two_step", "--bound=false"},
      extra);
}

// The bundled survey instruments' shots (data/sap6) and the flags that read
// one instrument's, the groups fitted.
const std::string kSurveyShots =
    std::string(FIELDCAL_SOURCE_DIR) + "/data/sap6/shots.csv";
std::vector<std::string> SurveyFlags(const std::string& where) {
  return {"--where",         where,          "--group_column",
          "group",           "--pointing_axis", "-x",
          "--acc_reads_gravity", "--mag_columns", "mag_x,mag_y,mag_z",
          "--acc_columns",   "grav_x,grav_y,grav_z"};
}

std::vector<CliCase> Cases() {
  const std::vector<std::string> two_files = {"--acc_input", "acc_late.csv",
                                              "--time_column", "t"};
  return {
      // calibrate: files.
      {"CalibrateMissingFile",
       Calibrate("missing.csv"),
       kIoError,
       {"missing.csv", "cannot open"}},
      {"CalibrateDirectory",
       Calibrate("taken"),
       kIoError,
       {"taken", "is a directory"}},
      {"CalibrateEmpty",
       Calibrate("empty.csv"),
       kBadInput,
       {"empty.csv", "empty"}},
      {"CalibrateBinaryJunk", Calibrate("junk.bin"), kBadInput, {"junk.bin:"}},
      {"CalibrateTruncatedMidRow",
       Calibrate("truncated.csv"),
       kBadInput,
       {"truncated.csv:152", "expected 11 fields"}},
      {"CalibrateRaggedRow",
       Calibrate("ragged.csv"),
       kBadInput,
       {"ragged.csv:22", "expected 11 fields, found 12"}},
      {"CalibrateTextField",
       Calibrate("text.csv"),
       kBadInput,
       {"text.csv:7", "'abc' is not a number"}},
      {"CalibrateNaN",
       Calibrate("nan.csv"),
       kBadInput,
       {"nan.csv:12", "NaN or infinite"}},
      {"CalibrateInf",
       Calibrate("inf.csv"),
       kBadInput,
       {"inf.csv:12", "NaN or infinite"}},
      {"CalibrateWrongColumns",
       Calibrate("three_columns.csv"),
       kBadInput,
       {"three_columns.csv", "no column named 'mz'"}},
      {"CalibrateColumnIndexOutOfRange",
       Calibrate("good.csv", {"--mag_columns", "1,2,11"}),
       kBadInput,
       {"column index 11", "out of range"}},
      {"CalibrateNoTimeOverlap",
       Calibrate("mag.csv", two_files),
       kBadInput,
       {"no time overlap", "mag.csv", "acc_late.csv"}},
      {"CalibrateTwoFilesWithoutTime",
       Calibrate("mag.csv", {"--acc_input", "acc_late.csv"}),
       kBadInput,
       {"--time_column"}},
      // A dead gyroscope (its readings constant) would call every sample
      // still; with --method gyro it would link nothing.
      {"CalibrateDeadGyroscope",
       Calibrate("mag.csv", {"--acc_input", "good.csv", "--time_column", "t",
                             "--gyro_input", "constant_acc.csv",
                             "--gyro_columns", "ax,ay,az"}),
       kBadInput,
       {"gyroscope's readings never change"}},
      {"CalibrateGyroMethodDeadGyroscope",
       Calibrate("mag.csv", {"--acc_input", "good.csv", "--time_column", "t",
                             "--gyro_input", "constant_acc.csv",
                             "--gyro_columns", "ax,ay,az", "--method", "gyro",
                             "--gyro_noise", "0.01"}),
       kBadInput,
       {"gyroscope's readings never change"}},
      // calibrate: survey shots (data/sap6).
      {"CalibrateWhereMatchesNothing",
       Calibrate(kSurveyShots, SurveyFlags("device=XX")),
       kBadInput,
       {"no row matches --where 'device=XX'", "HC_improved"}},
      {"CalibrateWhereWithoutValue",
       Calibrate(kSurveyShots, SurveyFlags("device")),
       kBadInput,
       {"--where 'device'", "COLUMN=VALUE"}},
      {"CalibrateGroupColumnMissing",
       Calibrate(kSurveyShots,
                 Joined(SurveyFlags("device=HC"), {"--group_column", "nosuch"})),
       kBadInput,
       {"no column named 'nosuch'"}},
      {"CalibrateUnknownPointingAxis",
       Calibrate(kSurveyShots,
                 Joined(SurveyFlags("device=HC"), {"--pointing_axis", "w"})),
       kBadInput,
       {"unknown --pointing_axis 'w'"}},
      {"CalibrateGroupsWithoutPointingAxis",
       Calibrate(kSurveyShots,
                 Joined(SurveyFlags("device=HC"), {"--pointing_axis", ""})),
       kBadInput,
       {"need the pointing axis", "--pointing_axis"}},
      {"CalibrateSurveyWithAutoModels",
       Calibrate(kSurveyShots,
                 Joined(SurveyFlags("device=HC"), {"--model", "auto"})),
       kBadInput,
       {"survey groups need the models named"}},
      {"CalibrateSurveyWithMl",
       Calibrate(kSurveyShots,
                 Joined(SurveyFlags("device=HC"), {"--method", "ml"})),
       kBadInput,
       {"survey groups need --method joint or two_step"}},
      // calibrate: recordings that cannot determine a calibration.
      {"CalibrateHugeValue",
       Calibrate("huge.csv"),
       kBadInput,
       {"magnetometer", "too large"}},
      {"CalibrateDuplicatedRows",
       Calibrate("duplicated.csv", {"--time_column", "t", "--strict_time"}),
       kBadInput,
       {"duplicated.csv:3", "strictly increasing"}},
      {"CalibrateRepeatedSample",
       Calibrate("repeated.csv"),
       kDegenerate,
       {"samples are all the same"}},
      {"CalibrateThreeSamples",
       Calibrate("three.csv"),
       kBadInput,
       {"too few samples: 3"}},
      {"CalibrateThreeSamplesTwoStep",
       Calibrate("three.csv", {"--method", "two_step"}),
       kBadInput,
       {"too few samples: 3"}},
      {"CalibratePlanarRotation",
       Calibrate("planar.csv"),
       kDegenerate,
       {"magnetometer readings lie in a plane", "rotate"}},
      {"CalibrateSixStaticPoses",
       Calibrate("six_poses.csv"),
       kFitFailed,
       {"fit"}},
      {"CalibrateConstantMagColumn",
       Calibrate("constant_mx.csv"),
       kDegenerate,
       {"magnetometer readings lie in a plane"}},
      {"CalibrateConstantAccelerometer",
       Calibrate("constant_acc.csv"),
       kDegenerate,
       {"accelerometer"}},
      // calibrate: outputs.
      {"CalibrateUnwritableOutput",
       {"calibrate", "--input", "good.csv", "--output", kUnwritable},
       kIoError,
       {kUnwritable, "cannot write"}},
      {"CalibrateOutputIsADirectory",
       {"calibrate", "--input", "good.csv", "--output", "taken"},
       kIoError,
       {"taken: cannot write"}},
      {"CalibrateUnwritableRejectedOutput",
       Calibrate("good.csv", {"--rejected_output", kUnwritable}),
       kIoError,
       {kUnwritable, "cannot write"}},
      {"CalibrateRejectedOutputButOutputIsADirectory",
       {"calibrate", "--input", "good.csv", "--output", "taken",
        "--rejected_output", "rejected.csv"},
       kIoError,
       {"taken: cannot write"}},
      // calibrate: flags.
      {"CalibrateNoInput",
       {"calibrate", "--output", "out.json"},
       kBadInput,
       {"--input is required"}},
      {"CalibrateUnknownFlag",
       Calibrate("good.csv", {"--bogus", "1"}),
       kUsage,
       {"unknown command line flag 'bogus'"}},
      {"CalibrateFlagOfAnotherSubcommand",
       Calibrate("good.csv", {"--samples", "5"}),
       kUsage,
       {"--samples is not a flag of 'calibrate'"}},
      {"CalibrateUnexpectedArgument",
       Calibrate("good.csv", {"stray"}),
       kUsage,
       {"unexpected argument 'stray'"}},
      {"CalibrateBadGauge",
       Calibrate("good.csv", {"--gauge", "foo"}),
       kBadInput,
       {"--gauge 'foo'"}},
      {"CalibrateBadLoss",
       Calibrate("good.csv", {"--loss", "foo"}),
       kBadInput,
       {"--loss 'foo'"}},
      {"CalibrateBadMethod",
       Calibrate("good.csv", {"--method", "foo"}),
       kBadInput,
       {"--method 'foo'"}},
      {"CalibrateBadModel",
       Calibrate("good.csv", {"--model", "foo"}),
       kBadInput,
       {"--model 'foo'"}},
      {"CalibrateBadLossScale",
       Calibrate("good.csv", {"--loss_scale", "0"}),
       kBadInput,
       {"--loss_scale"}},
      {"CalibrateBadFieldNorm",
       Calibrate("good.csv", {"--field_norm", "-1"}),
       kBadInput,
       {"--field_norm"}},
      {"CalibrateInfiniteGravityNorm",
       Calibrate("good.csv", {"--gravity_norm", "inf"}),
       kBadInput,
       {"--gravity_norm"}},
      {"CalibrateNegativeThreads",
       Calibrate("good.csv", {"--num_threads", "-2"}),
       kBadInput,
       {"--num_threads"}},
      {"CalibrateNonNumericThreads",
       Calibrate("good.csv", {"--num_threads", "two"}),
       kUsage,
       {"'two'", "num_threads"}},
      {"CalibrateBadMagColumns",
       Calibrate("good.csv", {"--mag_columns", "mx,my"}),
       kBadInput,
       {"--mag_columns 'mx,my' gives 2 columns, expected 3"}},

      // calibrate: calibration files it reads (held values, a prior).
      {"CalibratePriorMissingSensor",
       Calibrate("good.csv", {"--prior", "cal_no_mag.json"}),
       kBadInput,
       {"cal_no_mag.json", "missing key 'magnetometer'"}},
      {"CalibrateMlPrior",
       Calibrate("good.csv", {"--method", "ml", "--prior", "prior.json"}),
       kBadInput,
       {"--method ml does not take a --prior"}},
      {"CalibratePriorSingularK",
       Calibrate("good.csv", {"--prior", "cal_singular.json"}),
       kBadInput,
       {"cal_singular.json", "magnetometer.K is singular"}},
      {"CalibrateHeldCalibrationSingularK",
       Calibrate("good.csv", {"--mag_model", "bias", "--mag_calibration",
                              "cal_singular.json"}),
       kBadInput,
       {"cal_singular.json", "magnetometer.K is singular"}},
      {"CalibrateHeldCalibrationMissingBias",
       Calibrate("good.csv", {"--acc_model", "fixed", "--acc_calibration",
                              "cal_no_acc_b.json"}),
       kBadInput,
       {"cal_no_acc_b.json", "accelerometer.b"}},

      // report and compare: the calibration, the recording, the output.
      // Both work sample by sample, like apply: few or repeated samples
      // are fine.
      {"ReportMissingCalibration",
       Report("missing.json", "good.csv"),
       kIoError,
       {"missing.json", "cannot open"}},
      {"ReportBinaryCalibration",
       Report("junk.bin", "good.csv"),
       kBadInput,
       {"junk.bin", "not valid JSON"}},
      {"ReportCalibrationMissingSensor",
       Report("cal_no_mag.json", "good.csv"),
       kBadInput,
       {"cal_no_mag.json", "missing key 'magnetometer'"}},
      {"ReportCalibrationSingularK",
       Report("cal_singular.json", "good.csv"),
       kBadInput,
       {"cal_singular.json", "magnetometer.K is singular"}},
      {"ReportMissingInput",
       Report("cal.json", "missing.csv"),
       kIoError,
       {"missing.csv", "cannot open"}},
      {"ReportEmptyInput",
       Report("cal.json", "empty.csv"),
       kBadInput,
       {"empty.csv", "empty"}},
      {"ReportBinaryInput",
       Report("cal.json", "junk.bin"),
       kBadInput,
       {"junk.bin:"}},
      {"ReportTruncatedInput",
       Report("cal.json", "truncated.csv"),
       kBadInput,
       {"truncated.csv:152", "expected 11 fields"}},
      {"ReportNaN",
       Report("cal.json", "nan.csv"),
       kBadInput,
       {"nan.csv:12", "NaN or infinite"}},
      {"ReportInf",
       Report("cal.json", "inf.csv"),
       kBadInput,
       {"inf.csv:12", "NaN or infinite"}},
      {"ReportHugeValue",
       Report("cal.json", "huge.csv"),
       kBadInput,
       {"huge.csv:102", "overflows"}},
      {"ReportDuplicatedRows",
       Report("cal.json", "duplicated.csv", {"--time_column", "t", "--strict_time"}),
       kBadInput,
       {"duplicated.csv:3", "strictly increasing"}},
      {"ReportWrongColumns",
       Report("cal.json", "three_columns.csv"),
       kBadInput,
       {"no column named 'mz'"}},
      {"ReportNoTimeOverlap",
       Report("cal.json", "mag.csv", two_files),
       kBadInput,
       {"no time overlap"}},
      {"ReportUnwritableOutput",
       {"report", "--calibration", "cal.json", "--input", "good.csv",
        "--output", kUnwritable},
       kIoError,
       {kUnwritable, "cannot write"}},
      {"ReportOutputIsADirectory",
       {"report", "--calibration", "cal.json", "--input", "good.csv",
        "--output", "taken"},
       kIoError,
       {"taken: cannot write"}},
      {"ReportThreeSamples",
       Report("cal.json", "three.csv"),
       kOk,
       {"out.html"}},
      {"ReportRepeatedSample",
       Report("cal.json", "repeated.csv"),
       kOk,
       {"out.html"}},
      {"ReportConstantAccelerometer",
       Report("cal.json", "constant_acc.csv"),
       kOk,
       {"out.html"}},
      {"CompareMissingCalibration",
       Compare("missing.json", "good.csv"),
       kIoError,
       {"missing.json", "cannot open"}},
      {"CompareTruncatedCalibration",
       Compare("cal.json,cal_truncated.json", "good.csv"),
       kBadInput,
       {"cal_truncated.json", "not valid JSON"}},
      {"CompareCalibrationMissingNorm",
       Compare("cal_no_field_norm.json", "good.csv"),
       kBadInput,
       {"missing key 'field_norm'"}},
      {"CompareCalibrationSingularK",
       Compare("cal_singular.json", "good.csv"),
       kBadInput,
       {"cal_singular.json", "magnetometer.K is singular"}},
      {"CompareMissingInput",
       Compare("cal.json", "missing.csv"),
       kIoError,
       {"missing.csv", "cannot open"}},
      {"CompareEmptyInput",
       Compare("cal.json", "empty.csv"),
       kBadInput,
       {"empty.csv", "empty"}},
      {"CompareBinaryInput",
       Compare("cal.json", "junk.bin"),
       kBadInput,
       {"junk.bin:"}},
      {"CompareTruncatedInput",
       Compare("cal.json", "truncated.csv"),
       kBadInput,
       {"truncated.csv:152", "expected 11 fields"}},
      {"CompareNaN",
       Compare("cal.json", "nan.csv"),
       kBadInput,
       {"nan.csv:12", "NaN or infinite"}},
      {"CompareInf",
       Compare("cal.json", "inf.csv"),
       kBadInput,
       {"inf.csv:12", "NaN or infinite"}},
      {"CompareHugeValue",
       Compare("cal.json", "huge.csv"),
       kBadInput,
       {"huge.csv:102", "overflows"}},
      {"CompareDuplicatedRows",
       Compare("cal.json", "duplicated.csv", {"--time_column", "t", "--strict_time"}),
       kBadInput,
       {"duplicated.csv:3", "strictly increasing"}},
      {"CompareWrongColumns",
       Compare("cal.json", "three_columns.csv"),
       kBadInput,
       {"no column named 'mz'"}},
      {"CompareNoTimeOverlap",
       Compare("cal.json", "mag.csv", two_files),
       kBadInput,
       {"no time overlap"}},
      {"CompareUnwritableOutput",
       {"compare", "--calibrations", "cal.json", "--input", "good.csv",
        "--output", kUnwritable},
       kIoError,
       {kUnwritable, "cannot write"}},
      {"CompareOutputIsADirectory",
       {"compare", "--calibrations", "cal.json", "--input", "good.csv",
        "--output", "taken"},
       kIoError,
       {"taken: cannot write"}},
      {"CompareThreeSamples",
       Compare("cal.json", "three.csv"),
       kOk,
       {"out.json"}},
      {"CompareRepeatedSample",
       Compare("cal.json", "repeated.csv"),
       kOk,
       {"out.json"}},
      {"CompareConstantColumn",
       Compare("cal.json", "constant_mx.csv"),
       kOk,
       {"out.json"}},
      // apply: the calibration file.
      {"ApplyMissingCalibration",
       Apply("missing.json", "good.csv"),
       kIoError,
       {"missing.json", "cannot open"}},
      {"ApplyEmptyCalibration",
       Apply("empty.csv", "good.csv"),
       kBadInput,
       {"empty.csv", "not valid JSON"}},
      {"ApplyBinaryCalibration",
       Apply("junk.bin", "good.csv"),
       kBadInput,
       {"junk.bin", "not valid JSON"}},
      {"ApplyTruncatedCalibration",
       Apply("cal_truncated.json", "good.csv"),
       kBadInput,
       {"cal_truncated.json", "not valid JSON"}},
      {"ApplyCalibrationNotAnObject",
       Apply("cal_array.json", "good.csv"),
       kBadInput,
       {"cal_array.json", "JSON object"}},
      {"ApplyCalibrationMissingSensor",
       Apply("cal_no_mag.json", "good.csv"),
       kBadInput,
       {"cal_no_mag.json", "missing key 'magnetometer'"}},
      {"ApplyCalibrationMissingBias",
       Apply("cal_no_acc_b.json", "good.csv"),
       kBadInput,
       {"cal_no_acc_b.json", "accelerometer.b"}},
      {"ApplyCalibrationMissingNorm",
       Apply("cal_no_field_norm.json", "good.csv"),
       kBadInput,
       {"missing key 'field_norm'"}},
      {"ApplyCalibrationSingularK",
       Apply("cal_singular.json", "good.csv"),
       kBadInput,
       {"cal_singular.json", "magnetometer.K is singular"}},
      {"ApplyCalibrationNullEntry",
       Apply("cal_null_entry.json", "good.csv"),
       kBadInput,
       {"accelerometer.K", "non-numeric"}},
      {"ApplyCalibrationShortBias",
       Apply("cal_short_b.json", "good.csv"),
       kBadInput,
       {"magnetometer.b must be an array of 3 numbers"}},
      {"ApplyCalibrationBadGauge",
       Apply("cal_bad_gauge.json", "good.csv"),
       kBadInput,
       {"unknown gauge"}},
      {"ApplyCalibrationNegativeNorm",
       Apply("cal_negative_norm.json", "good.csv"),
       kBadInput,
       {"must be positive"}},
      {"ApplyRecordingAsCalibration",
       Apply("good.csv", "good.csv"),
       kBadInput,
       {"good.csv", "not valid JSON"}},
      // export.
      {"ExportMissingCalibration",
       Export("missing.json", "c_header"),
       kIoError,
       {"missing.json", "cannot open"}},
      {"ExportCalibrationNotAnObject",
       Export("cal_array.json", "c_header"),
       kBadInput,
       {"cal_array.json", "JSON object"}},
      {"ExportCalibrationMissingSensor",
       Export("cal_no_mag.json", "matlab"),
       kBadInput,
       {"cal_no_mag.json", "missing key 'magnetometer'"}},
      {"ExportCalibrationNullEntry",
       Export("cal_null_entry.json", "ros_yaml"),
       kBadInput,
       {"accelerometer.K", "non-numeric"}},
      {"ExportCalibrationTextNorm",
       Export("cal_text_norm.json", "c_header"),
       kBadInput,
       {"cal_text_norm.json", "'field_norm' is not a finite number"}},
      {"ExportCalibrationBadUncertainty",
       Export("cal_bad_uncertainty.json", "c_header"),
       kBadInput,
       {"cal_bad_uncertainty.json", "'uncertainty' needs 'names'"}},
      {"ExportUnreliableCalibration",
       Export("cal_unreliable.json", "c_header"),
       kBadInput,
       {"cal_unreliable.json", "unreliable", "norm_pull"}},
      {"ExportRecordingAsCalibration",
       Export("good.csv", "c_header"),
       kBadInput,
       {"good.csv", "not valid JSON"}},
      {"ExportUnknownFormat",
       Export("cal.json", "betaflight"),
       kBadInput,
       {"unknown --format 'betaflight'", "ardupilot"}},
      {"ExportNoFormat",
       {"export", "--calibration", "cal.json", "--output", "out.txt"},
       kBadInput,
       {"--format"}},
      {"ExportUnknownUnits",
       Export("cal.json", "px4", {"--mag_units", "tesla"}),
       kBadInput,
       {"--mag_units 'tesla'"}},
      // A simulated calibration is normalised (field 1): no physical units.
      {"ExportNormalisedCalibrationToFirmware",
       Export("cal.json", "ardupilot"),
       kBadInput,
       {"cal.json", "field_norm 1", "not an Earth field", "ardupilot"}},
      {"ExportUnwritableOutput",
       Export("cal.json", "c_header", {"--output", kUnwritable}),
       kIoError,
       {kUnwritable, "cannot write"}},
      {"ExportOutputIsADirectory",
       Export("cal.json", "c_header", {"--output", "taken"}),
       kIoError,
       {"taken: cannot write"}},
      {"ExportOutputIsTheCalibration",
       Export("cal.json", "c_header", {"--output", "./cal.json"}),
       kBadInput,
       {"refusing to overwrite"}},
      {"ExportFlagOfAnotherSubcommand",
       Export("cal.json", "c_header", {"--input", "good.csv"}),
       kUsage,
       {"--input is not a flag of 'export'"}},
      {"ExportCHeader", Export("cal.json", "c_header"), kOk, {"out.txt"}},
      {"ExportMatlabToStandardOutput",
       {"export", "--calibration", "cal.json", "--format", "matlab"},
       kOk,
       {}},
      // batch: the manifest and its flags, checked before any device runs.
      {"BatchNoManifest",
       {"batch", "--output_dir", "out"},
       kBadInput,
       {"--manifest", "--output_dir"}},
      {"BatchMissingManifest",
       {"batch", "--manifest", "missing.csv", "--output_dir", "out"},
       kIoError,
       {"missing.csv", "cannot open"}},
      {"BatchManifestWithoutDeviceColumn",
       {"batch", "--manifest", "manifest_no_device.csv", "--output_dir", "out"},
       kBadInput,
       {"manifest_no_device.csv:1", "no column 'device'"}},
      {"BatchDuplicateDevice",
       {"batch", "--manifest", "manifest_duplicate.csv", "--output_dir", "out"},
       kBadInput,
       {"manifest_duplicate.csv:3", "'a' is also on line 2"}},
      {"BatchDeviceSetsItsOutput",
       {"batch", "--manifest", "manifest_output_flag.csv", "--output_dir",
        "out"},
       kBadInput,
       {"manifest_output_flag.csv:2", "--output is set by batch"}},
      {"BatchDeviceFlagOfAnotherSubcommand",
       {"batch", "--manifest", "manifest_simulate_flag.csv", "--output_dir",
        "out"},
       kBadInput,
       {"device 'a'", "--samples is not a flag of calibrate"}},
      {"BatchQuoteNotClosed",
       {"batch", "--manifest", "manifest_open_quote.csv", "--output_dir",
        "out"},
       kBadInput,
       {"manifest_open_quote.csv:2", "quote is not closed"}},
      {"BatchTooManyJobs",
       {"batch", "--manifest", "manifest_ok.csv", "--output_dir", "out",
        "--jobs", "1000"},
       kBadInput,
       {"--jobs"}},
      {"BatchBadBatchWideFlag",
       {"batch", "--manifest", "manifest_ok.csv", "--output_dir", "out",
        "--method", "foo"},
       kBadInput,
       {"--method", "foo"}},
      {"BatchOutputDirIsAFile",
       {"batch", "--manifest", "manifest_ok.csv", "--output_dir", "good.csv"},
       kIoError,
       {"good.csv", "cannot make the folder"}},
      {"BatchSummarizeFolderWithoutCalibrations",
       {"batch", "--summarize", "taken"},
       kBadInput,
       {"taken: no calibration files"}},
      // apply: the recording.
      {"ApplyMissingInput",
       Apply("cal.json", "missing.csv"),
       kIoError,
       {"missing.csv", "cannot open"}},
      {"ApplyEmptyInput",
       Apply("cal.json", "empty.csv"),
       kBadInput,
       {"empty.csv", "empty"}},
      {"ApplyBinaryInput",
       Apply("cal.json", "junk.bin"),
       kBadInput,
       {"junk.bin:"}},
      {"ApplyTruncatedInput",
       Apply("cal.json", "truncated.csv"),
       kBadInput,
       {"truncated.csv:152", "expected 11 fields"}},
      {"ApplyNaN",
       Apply("cal.json", "nan.csv"),
       kBadInput,
       {"nan.csv:12", "NaN or infinite"}},
      {"ApplyInf",
       Apply("cal.json", "inf.csv"),
       kBadInput,
       {"inf.csv:12", "NaN or infinite"}},
      {"ApplyHugeValue",
       Apply("cal.json", "huge.csv"),
       kBadInput,
       {"huge.csv:102", "overflows"}},
      {"ApplyWrongColumns",
       Apply("cal.json", "three_columns.csv"),
       kBadInput,
       {"no column named 'mz'"}},
      {"ApplyNoTimeOverlap",
       Apply("cal.json", "mag.csv", two_files),
       kBadInput,
       {"no time overlap"}},
      {"ApplyDuplicatedRows",
       Apply("cal.json", "duplicated.csv", {"--time_column", "t", "--strict_time"}),
       kBadInput,
       {"duplicated.csv:3", "strictly increasing"}},
      // apply works sample by sample: few or repeated samples are fine.
      {"ApplyThreeSamples", Apply("cal.json", "three.csv"), kOk, {"out.csv"}},
      {"ApplyRepeatedSample",
       Apply("cal.json", "repeated.csv"),
       kOk,
       {"out.csv"}},
      {"ApplyConstantColumn",
       Apply("cal.json", "constant_mx.csv"),
       kOk,
       {"out.csv"}},
      {"ApplyTruthFile", Apply("truth.json", "good.csv"), kOk, {"out.csv"}},
      // apply: outputs and flags.
      {"ApplyUnwritableOutput",
       {"apply", "--calibration", "cal.json", "--input", "good.csv", "--output",
        kUnwritable},
       kIoError,
       {kUnwritable, "cannot write"}},
      {"ApplyOutputIsADirectory",
       {"apply", "--calibration", "cal.json", "--input", "good.csv", "--output",
        "taken"},
       kIoError,
       {"taken: cannot write"}},
      {"ApplyNoOutput",
       {"apply", "--calibration", "cal.json", "--input", "good.csv"},
       kBadInput,
       {"--output"}},
      {"ApplyUnknownFlag",
       Apply("cal.json", "good.csv", {"--bogus"}),
       kUsage,
       {"unknown command line flag 'bogus'"}},
      {"ApplyFlagOfAnotherSubcommand",
       Apply("cal.json", "good.csv", {"--gauge", "acc_upper"}),
       kUsage,
       {"--gauge is not a flag of 'apply'"}},

      // simulate.
      {"SimulateUnwritableOutput",
       {"simulate", "--output", kUnwritable},
       kIoError,
       {kUnwritable, "cannot write"}},
      {"SimulateUnwritableTruth",
       {"simulate", "--output", "sim.csv", "--truth_output", kUnwritable},
       kIoError,
       {kUnwritable, "cannot write"}},
      {"SimulateTruthIsADirectory",
       {"simulate", "--output", "sim.csv", "--truth_output", "taken"},
       kIoError,
       {"taken: cannot write"}},
      {"SimulateNoOutput", {"simulate"}, kBadInput, {"--output"}},
      {"SimulateHandheldWithoutInertialOutput",
       {"simulate", "--output", "sim.csv", "--trajectory", "handheld"},
       kBadInput,
       {"--acc_output", "--trajectory handheld"}},
      {"SimulateInertialOutputIsTheOutput",
       {"simulate", "--output", "sim.csv", "--trajectory", "handheld",
        "--acc_output", "sim.csv"},
       kBadInput,
       {"--acc_output 'sim.csv' is the --output file; refusing to overwrite it"}},
      {"SimulateHeldFractionWithoutHandheld",
       {"simulate", "--output", "sim.csv", "--held_fraction", "0.5"},
       kBadInput,
       {"--held_fraction goes with --trajectory handheld"}},
      {"SimulateUnknownTrajectory",
       {"simulate", "--output", "sim.csv", "--trajectory", "spiral"},
       kBadInput,
       {"--trajectory", "spiral"}},
      {"SimulateNoSamples",
       Simulate({"--samples", "0"}),
       kBadInput,
       {"--samples"}},
      {"SimulateNonNumericSamples",
       Simulate({"--samples", "many"}),
       kUsage,
       {"'many'", "samples"}},
      {"SimulateTwoScaleErrors",
       Simulate({"--acc_scale_error", "0.2,0.1"}),
       kBadInput,
       {"--acc_scale_error '0.2,0.1' must be three numbers"}},
      {"SimulateScaleErrorOfMinusOne",
       Simulate({"--acc_scale_error", "0,-1,0"}),
       kBadInput,
       {"--acc_scale_error must be finite and above -1"}},
      {"SimulateInfiniteField",
       Simulate({"--field_norm", "inf"}),
       kBadInput,
       {"--field_norm"}},
      {"SimulateNegativeGravity",
       Simulate({"--gravity_norm", "-1"}),
       kBadInput,
       {"--gravity_norm"}},
      {"SimulateNaNNoise",
       Simulate({"--mag_noise", "nan"}),
       kBadInput,
       {"noise"}},
      {"SimulateOverflowingNoise",
       Simulate({"--acc_noise", "1e308"}),
       kBadInput,
       {"overflow"}},
      {"SimulateBadAngle",
       Simulate({"--angle_deg", "200"}),
       kBadInput,
       {"--angle_deg"}},
      {"SimulateBadTilt",
       Simulate({"--tilt_limit_deg", "-1"}),
       kBadInput,
       {"--tilt_limit_deg"}},
      {"SimulateBadPoses",
       Simulate({"--static_poses", "-1"}),
       kBadInput,
       {"--static_poses"}},
      {"SimulateBadFraction",
       Simulate({"--disturbance_fraction", "2"}),
       kBadInput,
       {"fraction"}},
      {"SimulateUnknownFlag",
       Simulate({"--bogus", "1"}),
       kUsage,
       {"unknown command line flag 'bogus'"}},
      {"SimulateFlagOfAnotherSubcommand",
       Simulate({"--method", "joint"}),
       kUsage,
       {"--method is not a flag of 'simulate'"}},
      {"SimulateThreeSamples",
       Simulate({"--samples", "3"}),
       kOk,
       {"sim.csv", "truth_out.json"}},

      // crlb.
      {"CrlbNoTruth",
       {"crlb", "--input", "good.csv", "--output", "b.json"},
       kBadInput,
       {"--truth is required"}},
      {"CrlbMissingTruth",
       Crlb("missing.json", "good.csv"),
       kIoError,
       {"missing.json", "cannot open"}},
      {"CrlbBinaryTruth",
       Crlb("junk.bin", "good.csv"),
       kBadInput,
       {"junk.bin", "not valid JSON"}},
      {"CrlbTruthMissingSensor",
       Crlb("cal_no_mag.json", "good.csv"),
       kBadInput,
       {"missing key 'magnetometer'"}},
      {"CrlbTruthSingularK",
       Crlb("cal_singular.json", "good.csv"),
       kBadInput,
       {"magnetometer.K is singular"}},
      {"CrlbTruthWithoutNoise",
       Crlb("truth_no_noise.json", "good.csv"),
       kBadInput,
       {"truth_no_noise.json", "--mag_noise"}},
      {"CrlbMissingInput",
       Crlb("truth.json", "missing.csv"),
       kIoError,
       {"missing.csv", "cannot open"}},
      {"CrlbEmptyInput",
       Crlb("truth.json", "empty.csv"),
       kBadInput,
       {"empty.csv", "empty"}},
      {"CrlbBinaryInput",
       Crlb("truth.json", "junk.bin"),
       kBadInput,
       {"junk.bin:"}},
      {"CrlbTruncatedInput",
       Crlb("truth.json", "truncated.csv"),
       kBadInput,
       {"truncated.csv:152"}},
      {"CrlbNaN",
       Crlb("truth.json", "nan.csv"),
       kBadInput,
       {"nan.csv:12", "NaN or infinite"}},
      {"CrlbBadQuaternion",
       Crlb("truth.json", "bad_quaternion.csv"),
       kBadInput,
       {"bad_quaternion.csv:32", "unit quaternion"}},
      {"CrlbThreeSamples",
       Crlb("truth.json", "three.csv"),
       kDegenerate,
       {"cannot determine"}},
      {"CrlbRepeatedSample",
       Crlb("truth.json", "repeated.csv"),
       kDegenerate,
       {"cannot determine"}},
      {"CrlbNoTimeOverlap",
       Crlb("truth.json", "mag.csv", two_files),
       kBadInput,
       {"no time overlap"}},
      {"CrlbInf",
       Crlb("truth.json", "inf.csv"),
       kBadInput,
       {"inf.csv:12", "NaN or infinite"}},
      {"CrlbDuplicatedRows",
       Crlb("truth.json", "duplicated.csv", {"--time_column", "t", "--strict_time"}),
       kBadInput,
       {"duplicated.csv:3", "strictly increasing"}},
      {"CrlbWrongColumns",
       Crlb("truth.json", "three_columns.csv"),
       kBadInput,
       {"no column named 'mz'"}},
      // Without attitude columns the readings give the attitudes (TRIAD).
      {"CrlbHugeValueWithoutAttitudes",
       Crlb("truth.json", "huge_no_attitude.csv"),
       kBadInput,
       {"huge_no_attitude.csv:102", "overflows"}},
      {"CrlbConstantAccelerometerWithoutAttitudes",
       Crlb("truth.json", "constant_acc_no_attitude.csv"),
       kDegenerate,
       {"cannot determine"}},
      {"CrlbOutputIsADirectory",
       {"crlb", "--truth", "truth.json", "--input", "good.csv", "--output",
        "taken"},
       kIoError,
       {"taken: cannot write"}},
      {"CrlbUnwritableOutput",
       {"crlb", "--truth", "truth.json", "--input", "good.csv", "--output",
        kUnwritable},
       kIoError,
       {kUnwritable, "cannot write"}},
      {"CrlbBadGauge",
       Crlb("truth.json", "good.csv", {"--gauge", "foo"}),
       kBadInput,
       {"--gauge 'foo'"}},
      {"CrlbUnknownFlag",
       Crlb("truth.json", "good.csv", {"--bogus", "1"}),
       kUsage,
       {"unknown command line flag 'bogus'"}},
      {"CrlbFlagOfAnotherSubcommand",
       Crlb("truth.json", "good.csv", {"--method", "joint"}),
       kUsage,
       {"--method is not a flag of 'crlb'"}},
      {"CrlbOfAGoodRecording",
       Crlb("truth.json", "good.csv"),
       kOk,
       {"bound.json"}},

      // montecarlo (one quick run where it gets as far as running).
      {"MonteCarloBadScenario",
       {"montecarlo", "--scenario", "foo"},
       kBadInput,
       {"unknown scenario 'foo'"}},
      {"MonteCarloNoRuns",
       {"montecarlo", "--runs", "0"},
       kBadInput,
       {"--runs"}},
      {"MonteCarloBadMethod",
       {"montecarlo", "--methods", "two_step,foo"},
       kBadInput,
       {"unknown method 'foo'"}},
      {"MonteCarloNoMethods",
       {"montecarlo", "--methods", ""},
       kBadInput,
       {"--methods is empty"}},
      {"MonteCarloBadGauge",
       {"montecarlo", "--gauge", "foo"},
       kBadInput,
       {"--gauge 'foo'"}},
      {"MonteCarloBadLoss",
       {"montecarlo", "--loss", "foo"},
       kBadInput,
       {"--loss 'foo'"}},
      {"MonteCarloBadLossScale",
       {"montecarlo", "--loss_scale", "-1"},
       kBadInput,
       {"--loss_scale"}},
      {"MonteCarloNegativeThreads",
       {"montecarlo", "--num_threads", "-1"},
       kBadInput,
       {"--num_threads"}},
      {"MonteCarloThreeSamples",
       {"montecarlo", "--samples", "3"},
       kBadInput,
       {"12 samples"}},
      {"MonteCarloUnwritableOutput",
       MonteCarlo({"--output", kUnwritable}),
       kIoError,
       {kUnwritable, "cannot write"}},
      {"MonteCarloUnwritableMarkdown",
       MonteCarlo({"--output", "mc.json", "--markdown", kUnwritable}),
       kIoError,
       {kUnwritable, "cannot write"}},
      {"MonteCarloUnknownFlag",
       {"montecarlo", "--bogus", "1"},
       kUsage,
       {"unknown command line flag 'bogus'"}},
      {"MonteCarloFlagOfAnotherSubcommand",
       {"montecarlo", "--input", "good.csv"},
       kUsage,
       {"--input is not a flag of 'montecarlo'"}},
      {"MonteCarloOneRun",
       MonteCarlo({"--output", "mc.json"}),
       kOk,
       {"mc.json"}},

      // No subcommand that exists.
      {"UnknownSubcommand",
       {"calibrat", "--input", "good.csv"},
       kUsage,
       {"unknown subcommand 'calibrat'"}},
  };
}

class CliTest : public CliFixture,
                public ::testing::WithParamInterface<CliCase> {};

// The lines of a subcommand's stderr other than its own progress reports
// ("montecarlo seed_paper: 1/1 runs, ..."), which a long command may print.
std::vector<std::string> DiagnosticLines(const std::string& subcommand,
                                         const std::string& err) {
  std::vector<std::string> lines;
  for (const std::string& line : Split(err, '\n')) {
    if (line.rfind(subcommand + " ", 0) != 0) lines.push_back(line);
  }
  return lines;
}

// A successful run may warn (glog "W..." lines) but reports no error.
void ExpectNoError(const std::string& err, const std::string& context) {
  for (const std::string& line : Split(err, '\n')) {
    EXPECT_TRUE(line.rfind("fieldcal:", 0) != 0 && line.rfind("E", 0) != 0 &&
                line.rfind("F", 0) != 0)
        << "an error on success: " << context;
  }
}

TEST_P(CliTest, ExitCodeOneLineNoFileLeft) {
  const CliCase& c = GetParam();
  const ProcessResult run = RunFieldcal(dir_, c.args);
  const std::string context = Show(c.args) + "\nstderr:\n" + run.err;
  ASSERT_FALSE(run.timed_out) << "hung: " << context;
  EXPECT_EQ(run.exit_code, c.exit_code) << context;
  if (c.exit_code == kOk) {
    ExpectNoError(run.err, context);
    library_->ExpectOnlyInputs(
        dir_, std::set<std::string>(c.expected.begin(), c.expected.end()),
        context);
    return;
  }
  const std::vector<std::string> lines = DiagnosticLines(c.args[0], run.err);
  EXPECT_EQ(lines.size(), 1u) << "not one line: " << context;
  EXPECT_TRUE(!run.err.empty() && run.err.back() == '\n') << context;
  const std::string error = lines.empty() ? "" : lines.back();
  for (const std::string& word : c.expected) {
    EXPECT_NE(error.find(word), std::string::npos)
        << "lacks '" << word << "': " << context;
  }
  library_->ExpectOnlyInputs(dir_, {}, context);
}

std::string CaseName(const ::testing::TestParamInfo<CliCase>& info) {
  return info.param.name;
}

INSTANTIATE_TEST_SUITE_P(BadInput, CliTest, ::testing::ValuesIn(Cases()),
                         CaseName);

// The subcommands `fieldcal --help` lists.
std::vector<std::string> ListedSubcommands() {
  const ProcessResult run = RunFieldcal(fs::temp_directory_path(), {"--help"});
  EXPECT_EQ(run.exit_code, kOk) << run.err;
  std::vector<std::string> names;
  for (const std::string& line : Split(run.out, '\n')) {
    // "  name" alone on its line; summaries are indented further.
    if (line.size() > 2 && line.rfind("  ", 0) == 0 && line[2] != ' ' &&
        line.find(' ', 2) == std::string::npos) {
      names.push_back(line.substr(2));
    }
  }
  return names;
}

TEST(CliCoverage, EverySubcommandHasBadInputCases) {
  const std::vector<std::string> listed = ListedSubcommands();
  EXPECT_GE(listed.size(), 3u);
  std::map<std::string, int> cases;
  for (const CliCase& c : Cases()) ++cases[c.args.empty() ? "" : c.args[0]];
  for (const std::string& name : listed) {
    EXPECT_GE(cases[name], 3) << "add cli_test cases for '" << name << "'";
    const ProcessResult help =
        RunFieldcal(fs::temp_directory_path(), {name, "--help"});
    EXPECT_EQ(help.exit_code, kOk) << name << ": " << help.err;
    EXPECT_NE(help.out.find("flags:"), std::string::npos) << help.out;
  }
}

class CliPipeline : public CliFixture {
 protected:
  // Runs and expects success.
  ProcessResult Succeed(const std::vector<std::string>& args) {
    const ProcessResult run = RunFieldcal(dir_, args);
    EXPECT_EQ(run.exit_code, kOk) << Show(args) << "\n" << run.err;
    ExpectNoError(run.err, Show(args));
    return run;
  }
};

TEST_F(CliPipeline, SimulateCalibrateApply) {
  Succeed({"simulate", "--output", "sim.csv", "--truth_output", "t.json",
           "--samples", "400", "--seed", "11"});
  Succeed({"calibrate", "--input", "sim.csv", "--output", "c.json",
           "--rejected_output", "rejected.csv"});
  Succeed({"apply", "--calibration", "c.json", "--input", "sim.csv",
           "--time_column", "t", "--output", "applied.csv"});
  library_->ExpectOnlyInputs(
      dir_, {"sim.csv", "t.json", "c.json", "rejected.csv", "applied.csv"},
      "pipeline");
  const json calibration = json::parse(ReadFile(dir_ / "c.json"));
  EXPECT_EQ(calibration["uncertainty"]["names"].size(), 22u);
  EXPECT_EQ(calibration["samples"]["used"], 400);
  const std::vector<std::string> applied =
      Split(ReadFile(dir_ / "applied.csv"), '\n');
  ASSERT_EQ(applied.size(), 401u);
  EXPECT_EQ(applied[0],
            "t,mx,my,mz,ax,ay,az,field_norm,gravity_norm,angle_deg");
}

// A calibration's gyroscope block applied: the gyroscope's readings less its
// bias, through its matrix, at the time its clock offset says, and the
// accelerometer paired as the fit paired it (acc_shift_s: the same as
// --acc_time_offset). The inertial stream is every 5 ms and the pairs every
// 20 ms at its stamps, so a 5 ms offset takes the reading one before.
TEST_F(CliPipeline, AppliesTheGyroscopesCalibration) {
  Succeed({"simulate", "--output", "sim.csv", "--samples", "200"});
  Succeed({"calibrate", "--input", "sim.csv", "--output", "c.json"});
  Succeed({"simulate", "--trajectory", "handheld", "--samples", "50",
           "--seed", "3", "--output", "mag.csv", "--acc_output", "acc.csv"});
  json calibration = json::parse(ReadFile(dir_ / "c.json"));
  const Eigen::Vector3d bias(0.01, -0.02, 0.03);
  Eigen::Matrix3d matrix;
  matrix << 1.01, 0.002, -0.003, 0.001, 0.99, 0.004, -0.002, 0.003, 1.005;
  calibration["gyroscope"] = {
      {"bias", {bias[0], bias[1], bias[2]}},
      {"model", "full"},
      {"matrix", {{matrix(0, 0), matrix(0, 1), matrix(0, 2)},
                  {matrix(1, 0), matrix(1, 1), matrix(1, 2)},
                  {matrix(2, 0), matrix(2, 1), matrix(2, 2)}}},
      {"time_offset_s", 0.005},
      {"acc_shift_s", 0.005}};
  WriteFile(dir_ / "gyro.json", calibration.dump());
  calibration["gyroscope"]["acc_shift_s"] = 0.0;
  calibration["gyroscope"]["time_offset_s"] = 0.0;
  WriteFile(dir_ / "gyro_unshifted.json", calibration.dump());
  const std::vector<std::string> apply = {
      "apply", "--input", "mag.csv", "--acc_input", "acc.csv",
      "--gyro_input", "acc.csv", "--gyro_columns", "gx,gy,gz",
      "--time_column", "t"};
  std::vector<std::string> shifted = apply, offset_flag = apply;
  shifted.insert(shifted.end(), {"--calibration", "gyro.json", "--output",
                                 "shifted.csv"});
  offset_flag.insert(offset_flag.end(),
                     {"--calibration", "gyro_unshifted.json",
                      "--acc_time_offset", "0.005", "--output", "flag.csv"});
  Succeed(shifted);
  Succeed(offset_flag);
  const std::vector<std::string> rows = Split(ReadFile(dir_ / "shifted.csv"), '\n');
  const std::vector<std::string> flag = Split(ReadFile(dir_ / "flag.csv"), '\n');
  const std::vector<std::string> inertial = Split(ReadFile(dir_ / "acc.csv"), '\n');
  ASSERT_GE(rows.size(), 40u);
  EXPECT_EQ(rows[0],
            "t,mx,my,mz,ax,ay,az,field_norm,gravity_norm,angle_deg,gx,gy,gz");
  // Rows from the second on (the first pair is before the shifted stream).
  for (size_t r = 2; r < rows.size() && r + 1 < flag.size(); ++r) {
    SCOPED_TRACE(rows[r]);
    const std::vector<std::string> got = Split(rows[r], ',');
    const std::vector<std::string> want = Split(flag[r - 1], ',');
    ASSERT_EQ(got.size(), 13u);
    // --acc_time_offset drops the first pair: its row r - 1 is our row r.
    for (int k = 4; k <= 6; ++k) {
      EXPECT_NEAR(std::stod(got[k]), std::stod(want[k]), 1e-9);
    }
    const std::vector<std::string> reading =
        Split(inertial[1 + 4 * (r - 1) - 1], ',');
    const Eigen::Vector3d w(std::stod(reading[4]), std::stod(reading[5]),
                            std::stod(reading[6]));
    const Eigen::Vector3d expected = matrix * (w - bias);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(std::stod(got[10 + k]), expected[k], 1e-9);
    }
  }
}

// A hand-held simulation's two files calibrate as a phone's do; the
// gyroscope's file (here the accelerometer's own) reaches the still test,
// which then keeps fewer samples: those turning faster than 0.1 rad/s go.
TEST_F(CliPipeline, SimulatedHandheldFilesCalibrateWithTheirGyroscope) {
  Succeed({"simulate", "--trajectory", "handheld", "--samples", "1500",
           "--seed", "3", "--output", "mag.csv", "--acc_output", "acc.csv"});
  const std::vector<std::string> calibrate = {
      "calibrate", "--input", "mag.csv", "--acc_input", "acc.csv",
      "--time_column", "t", "--output", "c.json"};
  Succeed(calibrate);
  const json without = json::parse(ReadFile(dir_ / "c.json"));
  std::vector<std::string> with_gyro = calibrate;
  with_gyro.insert(with_gyro.end(), {"--gyro_input", "acc.csv",
                                     "--gyro_columns", "gx,gy,gz"});
  Succeed(with_gyro);
  const json with = json::parse(ReadFile(dir_ / "c.json"));
  EXPECT_EQ(without["samples"]["used"], 1500);
  EXPECT_EQ(with["samples"]["used"], 1500);
  int held = 0;
  const std::vector<std::string> rows = Split(ReadFile(dir_ / "mag.csv"), '\n');
  for (size_t r = 1; r < rows.size(); ++r) {
    held += !rows[r].empty() && rows[r].back() == '1';
  }
  const int still_with = with["samples"]["still"];
  EXPECT_GT(held, 100);
  EXPECT_LT(still_with, without["samples"]["still"].get<int>());
  EXPECT_LT(still_with, 2 * held);
}

// --alignment fixed: each full model becomes symmetric (the shape without a
// rotation), so the rotation between the sensors is held at none; with
// --model auto no full model is tried.
TEST_F(CliPipeline, AlignmentFixedHoldsTheRotation) {
  Succeed({"simulate", "--output", "sim.csv", "--truth_output", "t.json",
           "--samples", "400", "--seed", "11"});
  for (const std::vector<std::string>& models :
       {std::vector<std::string>{}, {"--model", "auto"}}) {
    std::vector<std::string> args = {"calibrate", "--input", "sim.csv",
                                      "--alignment", "fixed", "--output",
                                      "c.json"};
    args.insert(args.end(), models.begin(), models.end());
    Succeed(args);
    const json c = json::parse(ReadFile(dir_ / "c.json"));
    EXPECT_NE(c["mag_model"], "full") << Show(args);
    EXPECT_NE(c["acc_model"], "full") << Show(args);
    for (const char* axis : {"x", "y", "z"}) {
      const json& m = c["derived"][std::string("misalignment_") + axis + "_deg"];
      EXPECT_NEAR(m["value"].get<double>(), 0.0, 1e-9) << Show(args);
    }
  }
  const ProcessResult wrong = RunFieldcal(
      dir_, {"calibrate", "--input", "sim.csv", "--alignment", "sideways"});
  EXPECT_EQ(wrong.exit_code, kBadInput);
  EXPECT_NE(wrong.err.find("unknown --alignment 'sideways'"), std::string::npos)
      << wrong.err;
}

// --timings: every stage on stderr with the total, and in the file from
// "load" on; without it the file has no times (it stays reproducible).
TEST_F(CliPipeline, TimingsListEveryStage) {
  Succeed({"simulate", "--output", "sim.csv", "--truth_output", "t.json",
           "--samples", "400", "--seed", "11"});
  const ProcessResult timed = Succeed({"calibrate", "--input", "sim.csv",
                                       "--timings", "--output", "c.json"});
  for (const char* stage : {"load", "selection", "two_step", "joint",
                            "summary", "write", "total"}) {
    EXPECT_NE(timed.err.find(std::string("\n") + stage + " "),
              std::string::npos)
        << stage << "\n" << timed.err;
  }
  const json c = json::parse(ReadFile(dir_ / "c.json"));
  ASSERT_TRUE(c["timings"].is_array());
  EXPECT_EQ(c["timings"][0]["stage"], "load");
  for (const json& t : c["timings"]) {
    EXPECT_GE(t["seconds"].get<double>(), 0.0) << t.dump();
  }
  Succeed({"calibrate", "--input", "sim.csv", "--output", "c.json"});
  EXPECT_FALSE(json::parse(ReadFile(dir_ / "c.json")).contains("timings"));
}

// The C header's constants applied to the recording are `fieldcal apply`'s
// vectors (to 1e-9 of the norm: apply writes 10 digits); standard output
// gets the same bytes as the file.
TEST_F(CliPipeline, ExportedCHeaderGivesApplysVectors) {
  Succeed({"apply", "--calibration", "cal.json", "--input", "good.csv",
           "--output", "applied.csv"});
  Succeed({"export", "--calibration", "cal.json", "--format", "c_header",
           "--output", "cal.h"});
  const std::string header = ReadFile(dir_ / "cal.h");
  const ProcessResult to_stdout = Succeed(
      {"export", "--calibration", "cal.json", "--format", "c_header"});
  EXPECT_EQ(to_stdout.out, header);
  EXPECT_NE(to_stdout.err.find("export c_header: exact"), std::string::npos)
      << to_stdout.err;
  // The numbers of one constant, up to its ';'.
  const auto numbers = [&](const std::string& name) {
    const size_t at = header.find(name + " =");
    EXPECT_NE(at, std::string::npos) << name;
    std::vector<double> out;
    std::string text = header.substr(at + name.size() + 2);
    text = text.substr(0, text.find(';'));
    for (char& c : text) {
      if (c == '{' || c == '}' || c == ',') c = ' ';
    }
    std::istringstream in(text);
    for (double x; in >> x;) out.push_back(x);
    return out;
  };
  const std::vector<double> Km = numbers("FIELDCAL_MAG_K[3][3]");
  const std::vector<double> bm = numbers("FIELDCAL_MAG_B[3]");
  const std::vector<double> Ka = numbers("FIELDCAL_ACC_K[3][3]");
  const std::vector<double> ba = numbers("FIELDCAL_ACC_B[3]");
  ASSERT_EQ(Km.size() + bm.size() + Ka.size() + ba.size(), 24u);
  const std::vector<std::string> raw = Split(ReadFile(dir_ / "good.csv"), '\n');
  const std::vector<std::string> applied =
      Split(ReadFile(dir_ / "applied.csv"), '\n');
  ASSERT_EQ(raw.size(), applied.size());
  for (size_t row = 1; row < raw.size(); ++row) {
    if (raw[row].empty()) continue;
    const std::vector<std::string> u = Split(raw[row], ',');
    const std::vector<std::string> v = Split(applied[row], ',');
    for (int sensor = 0; sensor < 2; ++sensor) {
      const std::vector<double>& K = sensor ? Ka : Km;
      const std::vector<double>& b = sensor ? ba : bm;
      double error = 0.0, norm = 0.0;
      for (int i = 0; i < 3; ++i) {
        double x = 0.0;
        for (int j = 0; j < 3; ++j) {
          x += K[3 * i + j] * (std::stod(u[1 + 3 * sensor + j]) - b[j]);
        }
        const double want = std::stod(v[3 * sensor + i]);
        error += (x - want) * (x - want);
        norm += want * want;
      }
      ASSERT_LE(std::sqrt(error), 1e-9 * std::sqrt(norm))
          << "row " << row << " sensor " << sensor;
    }
  }
}

// A row whose time goes back is dropped (not the file refused), counted in
// the summary and the file; the calibration is that of the file without it.
TEST_F(CliPipeline, RowOutOfTimeOrderIsDroppedAndCounted) {
  Succeed({"simulate", "--output", "sim.csv", "--samples", "300"});
  std::vector<std::string> lines = Split(ReadFile(dir_ / "sim.csv"), '\n');
  std::string ordered, glitch;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].empty()) continue;
    ordered += lines[i] + "\n";
    glitch += lines[i] + "\n";
    if (i == 150) glitch += "0.5" + lines[i].substr(lines[i].find(',')) + "\n";
  }
  WriteFile(dir_ / "ordered.csv", ordered);
  WriteFile(dir_ / "glitch.csv", glitch);
  for (const std::string name : {"ordered", "glitch"}) {
    const ProcessResult run = Succeed(
        {"calibrate", "--input", name + ".csv", "--time_column", "t",
         "--num_threads", "1", "--output", name + ".json"});
    EXPECT_EQ(run.out.find("1 rows dropped to keep the times increasing") !=
                  std::string::npos,
              name == "glitch")
        << run.out;
  }
  json a = json::parse(ReadFile(dir_ / "ordered.json"));
  json b = json::parse(ReadFile(dir_ / "glitch.json"));
  EXPECT_EQ(a["samples"]["dropped_time_order"], 0);
  EXPECT_EQ(b["samples"]["dropped_time_order"], 1);
  EXPECT_EQ(a["mag"], b["mag"]);
  EXPECT_EQ(a["acc"], b["acc"]);
  EXPECT_EQ(a["uncertainty"], b["uncertainty"]);
  const ProcessResult strict = RunFieldcal(
      dir_, {"calibrate", "--input", "glitch.csv", "--time_column", "t",
             "--strict_time"});
  EXPECT_EQ(strict.exit_code, kBadInput);
  EXPECT_NE(strict.err.find("glitch.csv:152: time 0.5 s"), std::string::npos)
      << strict.err;
}

// calibrate on the bundled real recording when present (else the simulated
// one) with `threads` threads, writing `output` and `extra` flags.
std::vector<std::string> CalibrateForDeterminism(
    const std::string& threads, const std::string& output,
    std::vector<std::string> extra = {}) {
  const std::string nexus =
      FIELDCAL_SOURCE_DIR "/data/nexus5/calib_mag_Nexus5_d1/";
  if (fs::exists(nexus + "magnetometer.txt")) {
    extra.insert(extra.end(),
                 {"--input", nexus + "magnetometer.txt", "--acc_input",
                  nexus + "accelerometer.txt", "--mag_columns", "1,2,3",
                  "--acc_columns", "1,2,3", "--time_column", "0",
                  "--field_norm", "47.06", "--gravity_norm", "9.80665"});
  } else {
    extra.insert(extra.end(), {"--input", "good.csv"});
  }
  return Joined({"calibrate", "--num_threads", threads, "--output", output},
                extra);
}

TEST_F(CliPipeline, SameInputSameBytes) {
  for (const std::string method : {"joint", "ml"}) {
    for (const std::string threads : {"1", "2"}) {
      for (const std::string name : {"a", "b"}) {
        Succeed(CalibrateForDeterminism(
            threads, name + ".json",
            {"--method", method, "--rejected_output", name + ".csv"}));
      }
      EXPECT_EQ(ReadFile(dir_ / "a.json"), ReadFile(dir_ / "b.json"))
          << "--method " << method << " --num_threads " << threads;
      EXPECT_EQ(ReadFile(dir_ / "a.csv"), ReadFile(dir_ / "b.csv"))
          << "--method " << method << " --num_threads " << threads;
    }
  }
  for (const std::string name : {"a", "b"}) {
    Succeed({"simulate", "--output", name + ".sim", "--truth_output",
             name + ".truth", "--seed", "5"});
    Succeed({"apply", "--calibration", "cal.json", "--input", "good.csv",
             "--output", name + ".applied"});
    Succeed({"crlb", "--truth", "truth.json", "--input", "good.csv", "--output",
             name + ".bound"});
    Succeed(Report("cal.json", "good.csv", {"--output", name + ".html"}));
    Succeed(Compare("cal.json", "good.csv", {"--output", name + ".compare"}));
  }
  for (const std::string suffix :
       {".sim", ".truth", ".applied", ".bound", ".html", ".compare"}) {
    EXPECT_EQ(ReadFile(dir_ / ("a" + suffix)), ReadFile(dir_ / ("b" + suffix)))
        << suffix;
  }
}

// The rows of a CSV file with a header, each cell by column name (quoted
// cells as RFC 4180 writes them).
std::vector<std::map<std::string, std::string>> CsvRows(const std::string& text) {
  std::vector<std::vector<std::string>> lines;
  for (const std::string& line : Split(text, '\n')) {
    std::vector<std::string> cells(1);
    bool quoted = false;
    for (size_t i = 0; i < line.size(); ++i) {
      if (line[i] == '"') {
        if (quoted && i + 1 < line.size() && line[i + 1] == '"') {
          cells.back() += line[++i];
        } else {
          quoted = !quoted;
        }
      } else if (line[i] == ',' && !quoted) {
        cells.emplace_back();
      } else {
        cells.back() += line[i];
      }
    }
    if (!line.empty()) lines.push_back(cells);
  }
  std::vector<std::map<std::string, std::string>> rows;
  for (size_t r = 1; r < lines.size(); ++r) {
    EXPECT_EQ(lines[r].size(), lines[0].size()) << "row " << r;
    std::map<std::string, std::string> row;
    for (size_t c = 0; c < lines[r].size() && c < lines[0].size(); ++c) {
      row[lines[0][c]] = lines[r][c];
    }
    rows.push_back(row);
  }
  return rows;
}

// Each device of a batch gets the file `calibrate` writes for it (the
// batch's flags, then its own), a failing device stops no other, the
// summary holds every device in manifest order, and the hard iron it shows
// is the simulation's within its sigma. --resume skips what is done;
// --summarize rebuilds the same table.
TEST_F(CliPipeline, BatchCalibratesEachDeviceAsCalibrateDoes) {
  for (const std::string seed : {"11", "12"}) {
    Succeed({"simulate", "--output", "sim" + seed + ".csv", "--truth_output",
             "truth" + seed + ".json", "--samples", "1500", "--seed", seed});
  }
  WriteFile(dir_ / "devices.csv",
            "device,input,flags\n"
            "sim_a,sim11.csv,\n"
            "sim_b,sim12.csv,--mag_model diagonal --noselect_static\n"
            "broken,text.csv,\n");
  const std::vector<std::string> batch = {"batch", "--manifest", "devices.csv",
                                          "--output_dir", "out", "--loss",
                                          "cauchy", "--jobs", "2"};
  const ProcessResult run = RunFieldcal(dir_, batch);
  ASSERT_EQ(run.exit_code, kSomeFailed) << run.err;
  EXPECT_NE(run.out.find("3 devices"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("1 failed"), std::string::npos) << run.out;
  EXPECT_EQ(Listing(dir_ / "out"),
            (std::set<std::string>{"sim_a.json", "sim_a.html", "sim_b.json",
                                   "sim_b.html", "summary.csv",
                                   "summary.html"}));
  Succeed({"calibrate", "--input", "sim11.csv", "--loss", "cauchy",
           "--num_threads", "1", "--output", "a.json"});
  Succeed({"calibrate", "--input", "sim12.csv", "--loss", "cauchy",
           "--num_threads", "1", "--mag_model", "diagonal",
           "--select_static=false", "--output", "b.json"});
  EXPECT_EQ(ReadFile(dir_ / "out/sim_a.json"), ReadFile(dir_ / "a.json"));
  EXPECT_EQ(ReadFile(dir_ / "out/sim_b.json"), ReadFile(dir_ / "b.json"));

  const std::string summary = ReadFile(dir_ / "out/summary.csv");
  const auto rows = CsvRows(summary);
  ASSERT_EQ(rows.size(), 3u) << summary;
  EXPECT_EQ(rows[0].at("device"), "sim_a");
  EXPECT_EQ(rows[1].at("models"), "diagonal/full");
  EXPECT_EQ(rows[2].at("status"), "failed");
  EXPECT_EQ(rows[2].at("exit_code"), std::to_string(kBadInput));
  EXPECT_NE(rows[2].at("error").find("text.csv"), std::string::npos);
  for (int r : {0, 1}) {
    const json truth = json::parse(
        ReadFile(dir_ / (r == 0 ? "truth11.json" : "truth12.json")));
    EXPECT_EQ(rows[r].at("status"), "ok");
    for (int axis = 0; axis < 3; ++axis) {
      const std::string name = "mag.b" + std::to_string(axis);
      const double sigma = std::stod(rows[r].at(name + "_sigma"));
      EXPECT_GT(sigma, 0.0);
      EXPECT_NEAR(std::stod(rows[r].at(name)),
                  truth["magnetometer"]["b"][axis].get<double>(), 4 * sigma)
          << rows[r].at("device") << " " << name;
    }
  }

  const ProcessResult resumed = RunFieldcal(dir_, Joined(batch, {"--resume"}));
  EXPECT_EQ(resumed.exit_code, kSomeFailed) << resumed.err;
  EXPECT_NE(resumed.err.find("sim_a done before, skipped"), std::string::npos)
      << resumed.err;
  EXPECT_EQ(ReadFile(dir_ / "out/summary.csv"), summary);

  const ProcessResult summarized = RunFieldcal(
      dir_, {"batch", "--summarize", "out", "--manifest", "devices.csv"});
  EXPECT_EQ(summarized.exit_code, kSomeFailed) << summarized.err;
  const auto again = CsvRows(ReadFile(dir_ / "out/summary.csv"));
  ASSERT_EQ(again.size(), 3u);
  EXPECT_EQ(again[0], rows[0]);
  EXPECT_EQ(again[1], rows[1]);
  EXPECT_EQ(again[2].at("status"), "failed");
  EXPECT_NE(again[2].at("error").find("broken.json"), std::string::npos);
}

// The bundled phone's two hand-held recordings as one batch: each is
// calibrated as `calibrate` calibrates it, fits the one local field, and
// its factory-calibrated accelerometer keeps scales near 1.
TEST_F(CliPipeline, BatchOfTheBundledPhone) {
  const std::string data = std::string(FIELDCAL_SOURCE_DIR) + "/data/nexus5/";
  std::string manifest = "device,input,acc_input\n";
  for (const std::string day : {"d1", "d2"}) {
    const std::string folder = data + "calib_mag_Nexus5_" + day + "/";
    manifest += day + "," + folder + "magnetometer.txt," + folder +
                "accelerometer.txt\n";
  }
  WriteFile(dir_ / "phone.csv", manifest);
  const std::vector<std::string> common = {
      "--mag_columns", "1,2,3", "--acc_columns", "1,2,3", "--time_column", "0",
      "--field_norm", "47.06", "--gravity_norm", "9.80665", "--model", "auto"};
  Succeed(Joined({"batch", "--manifest", "phone.csv", "--output_dir", "out"},
                 common));
  const auto rows = CsvRows(ReadFile(dir_ / "out/summary.csv"));
  ASSERT_EQ(rows.size(), 2u);
  for (const auto& row : rows) {
    SCOPED_TRACE(row.at("device"));
    EXPECT_EQ(row.at("status"), "ok");
    EXPECT_LT(std::stod(row.at("field_norm_spread_pct")), 1.5);
    for (const char* axis : {"x", "y", "z"}) {
      EXPECT_NEAR(std::stod(row.at(std::string("acc.scale_") + axis)), 1.0,
                  0.03);
    }
  }
  const std::string d1 = data + "calib_mag_Nexus5_d1/";
  Succeed(Joined({"calibrate", "--input", d1 + "magnetometer.txt",
                  "--acc_input", d1 + "accelerometer.txt", "--num_threads",
                  "1", "--output", "d1.json"},
                 common));
  EXPECT_EQ(ReadFile(dir_ / "out/d1.json"), ReadFile(dir_ / "d1.json"));
}

// A peer stream that starts later than the recording (a phone's calibrated
// stream, here the bundled one without its first 199 samples): every
// method is compared over the samples the peer has, and the summary and the
// file say how many. A peer with no sample at the recording's times is
// refused.
TEST_F(CliPipeline, ComparePeerStartingLaterUsesTheOverlap) {
  const std::string d1 =
      std::string(FIELDCAL_SOURCE_DIR) + "/data/nexus5/calib_mag_Nexus5_d1/";
  const std::vector<std::string> rows =
      Split(ReadFile(d1 + "magnetometer-calibrated.txt"), '\n');
  std::string late, shifted;
  for (size_t i = 0; i < rows.size(); ++i) {
    if (rows[i].empty()) continue;
    if (i >= 199) late += rows[i] + "\n";
    const size_t space = rows[i].find(' ');
    shifted += std::to_string(std::stod(rows[i].substr(0, space)) + 1000.0) +
               rows[i].substr(space) + "\n";
  }
  WriteFile(dir_ / "late.txt", late);
  WriteFile(dir_ / "shifted.txt", shifted);
  const std::vector<std::string> compare = {
      "compare", "--input", d1 + "magnetometer.txt", "--acc_input",
      d1 + "accelerometer.txt", "--mag_columns", "1,2,3", "--acc_columns",
      "1,2,3", "--time_column", "0", "--peer_columns", "1,2,3"};
  const ProcessResult run = Succeed(
      Joined(compare, {"--peer_input", "late.txt", "--output", "c.json"}));
  const int in_peer = static_cast<int>(Split(late, '\n').size());
  const json out = json::parse(ReadFile(dir_ / "c.json"));
  EXPECT_LT(out["samples_compared"].get<int>(), in_peer + 1);
  EXPECT_GT(out["samples_compared"].get<int>(), in_peer - 10);
  EXPECT_NE(run.out.find("peer: " + out["samples_compared"].dump() + " of"),
            std::string::npos)
      << run.out;
  const json& methods = out["methods"];
  ASSERT_EQ(methods.size(), 2u);
  EXPECT_EQ(methods[0]["still_samples"], methods[1]["still_samples"]);
  // The phone's own calibration fits the field better than none.
  EXPECT_LT(methods[1]["field_norm_spread"].get<double>(),
            methods[0]["field_norm_spread"].get<double>());

  const ProcessResult none =
      RunFieldcal(dir_, Joined(compare, {"--peer_input", "shifted.txt"}));
  EXPECT_EQ(none.exit_code, kBadInput) << none.err;
  EXPECT_NE(none.err.find("no time overlap between shifted.txt"),
            std::string::npos)
      << none.err;
}

// Gravity within 12 degrees of the board's z axis: the full models do not
// converge. By default the models are then chosen (here the accelerometer
// held at K = I, the simulated readings being in output units) and the file
// and the summary say why; models the user names are kept, and fail.
TEST_F(CliPipeline, FullModelsThatFailAreFollowedByTheModelChoice) {
  Succeed({"simulate", "--output", "level.csv", "--tilt_limit_deg", "12",
           "--samples", "1000", "--seed", "3"});
  const ProcessResult run =
      Succeed({"calibrate", "--input", "level.csv", "--output", "c.json"});
  EXPECT_NE(run.out.find("models chosen (as --model auto): with the full "
                         "models the joint fit did not converge"),
            std::string::npos)
      << run.out;
  const json c = json::parse(ReadFile(dir_ / "c.json"));
  EXPECT_NE(c["full_models_failed"].get<std::string>().find("did not converge"),
            std::string::npos);
  EXPECT_TRUE(c.contains("model_choice"));
  EXPECT_NE(c["acc_model"], "full");
  const ProcessResult named = RunFieldcal(
      dir_, {"calibrate", "--input", "level.csv", "--mag_model", "full",
             "--acc_model", "full", "--output", "n.json"});
  EXPECT_EQ(named.exit_code, kFitFailed) << named.err;
  EXPECT_FALSE(fs::exists(dir_ / "n.json"));
}

// The thread count changes no byte of a calibration file: the library's
// sums are over fixed chunks combined in order (estimator/parallel.h), and
// the joint's solve evaluates its batches on the threads but sums them on
// one, in Ceres's order (CompressedCostPreparer).
TEST_F(CliPipeline, ThreadCountChangesNoEstimate) {
  for (const std::string method : {"two_step", "joint", "ml"}) {
    for (const std::string threads : {"1", "2"}) {
      Succeed({"calibrate", "--method", method, "--input", "good.csv",
               "--num_threads", threads, "--output",
               method + threads + ".json"});
      Succeed(CalibrateForDeterminism(threads,
                                      "real_" + method + threads + ".json",
                                      {"--method", method}));
    }
    EXPECT_EQ(ReadFile(dir_ / (method + "1.json")),
              ReadFile(dir_ / (method + "2.json")))
        << "--method " << method;
    EXPECT_EQ(ReadFile(dir_ / ("real_" + method + "1.json")),
              ReadFile(dir_ / ("real_" + method + "2.json")))
        << "--method " << method << " on the real recording";
  }
}

// montecarlo spreads its runs over the threads; its JSON also holds run
// times, so the estimates are compared, not the bytes.
TEST_F(CliPipeline, MonteCarloThreadCountChangesNoEstimate) {
  for (const std::string threads : {"1", "2"}) {
    Succeed({"montecarlo", "--runs", "4", "--samples", "60", "--methods",
             "two_step,joint", "--num_threads", threads, "--output",
             "mc" + threads + ".json"});
  }
  // Everything but the thread count and the times.
  const auto estimates = [&](const std::string& path) {
    json mc = json::parse(ReadFile(dir_ / path));
    mc.erase("threads");
    mc.erase("wall_seconds");
    mc["bound"].erase("seconds_per_run");
    for (json& method : mc["methods"]) {
      method.erase("seconds_per_run");
      method.erase("cpu_seconds_per_run");
    }
    return mc;
  };
  EXPECT_EQ(estimates("mc1.json"), estimates("mc2.json"));
}

// --correct_bias=false runs the joint uncorrected: at sigma 0.1 and 10^4
// samples its scales shrink by O(sigma²), several bound sigmas, where the
// corrected joint's diagonal entries are unbiased within chance.
TEST_F(CliPipeline, MonteCarloCorrectBiasFalseShrinksTheScales) {
  constexpr int kRuns = 4;
  // Mean over the six diagonal entries of bias / bound.
  const auto diagonal_bias = [&](const std::string& path) {
    const json mc = json::parse(ReadFile(dir_ / path));
    double sum = 0.0;
    for (const json& p : mc["methods"][0]["parameters"]) {
      const std::string name = p["name"];
      // mag.K00 ... acc.K22
      if (name.size() == 7 && name[4] == 'K' && name[5] == name[6]) {
        sum += p["bias"].get<double>() / p["bound"].get<double>();
      }
    }
    EXPECT_NE(sum, 0.0) << path << " has no diagonal entries";
    return sum / 6.0;
  };
  for (const std::string correct : {"true", "false"}) {
    Succeed({"montecarlo", "--scenario", "noise10", "--samples", "10000",
             "--runs", std::to_string(kRuns), "--methods", "joint",
             "--correct_bias=" + correct, "--output",
             "mc_" + correct + ".json"});
  }
  // The mean of 6 x 4 errors of unit spread: chance moves it by about 0.2.
  EXPECT_LT(std::abs(diagonal_bias("mc_true.json")), 1.0);
  EXPECT_LT(diagonal_bias("mc_false.json"), -2.0);
}

// The bundled accelerometer recording with a disturbed magnetometer
// (data/nexus5/README.md): the summary says, in one whole line, that the
// accelerometer was fitted by its own norm, and the file records it.
TEST_F(CliPipeline, DisturbedRecordingSaysTheAccelerometerWasDecoupled) {
  const std::string d2 =
      std::string(FIELDCAL_SOURCE_DIR) + "/data/nexus5/calib_acc_Nexus5_d2/";
  const ProcessResult run = Succeed(
      {"calibrate", "--input", d2 + "magnetometer.txt", "--acc_input",
       d2 + "accelerometer.txt", "--mag_columns", "1,2,3", "--acc_columns",
       "1,2,3", "--time_column", "0", "--field_norm", "47.06",
       "--gravity_norm", "9.80665", "--output", "c.json"});
  const json out = json::parse(ReadFile(dir_ / "c.json"));
  ASSERT_TRUE(out.contains("decoupling")) << run.out;
  EXPECT_EQ(out["decoupling"]["accelerometer"], "own norm");
  const double pull = out["decoupling"]["coupled_norm_pull"].get<double>();
  char line[256];
  std::snprintf(line, sizeof line,
                "decoupled: the accelerometer from its own norm (the joint's "
                "dot products pulled it: norm pull %.3g), the magnetometer "
                "and the angle refitted with it held; gauge acc_upper, not "
                "mag_upper: the accelerometer's own fit is upper triangular\n",
                pull);
  EXPECT_NE(run.out.find(line), std::string::npos) << run.out;
  // The summary's sigmas: the accelerometer's, fitted to its own norm, and
  // none for the rotation between the sensors.
  const auto summary_line = [&](const std::string& name) {
    const size_t at = run.out.find("\n  " + name + " ");
    return at == std::string::npos
               ? std::string()
               : run.out.substr(at + 1, run.out.find('\n', at + 1) - at - 1);
  };
  EXPECT_NE(summary_line("acc.scale_x").find("+-"), std::string::npos)
      << run.out;
  const std::string rotation = summary_line("misalignment_z_deg");
  ASSERT_FALSE(rotation.empty()) << run.out;
  EXPECT_EQ(rotation.find("+-"), std::string::npos) << rotation;
}

// The survey block and summary of a bundled instrument (README's survey
// example): every shot's angles, each group's spread fitted and held out,
// and the shots of a group pointing one way.
TEST_F(CliPipeline, SurveyShotsGiveAnglesAndGroupSpreads) {
  const ProcessResult run = Succeed(Joined(
      {"calibrate", "--input", kSurveyShots, "--output", "hc.json"},
      SurveyFlags("device=HC")));
  EXPECT_NE(run.out.find("survey: within-group spread"), std::string::npos)
      << run.out;
  const json survey = json::parse(ReadFile(dir_ / "hc.json"))["survey"];
  EXPECT_EQ(survey["named_axis"], json::array({-1.0, 0.0, 0.0}));
  EXPECT_TRUE(survey["groups_fitted"].get<bool>());
  ASSERT_EQ(survey["groups"].size(), 2u);
  for (const json& group : survey["groups"]) {
    EXPECT_EQ(group["shots"], 8);
    EXPECT_GT(group["spread_deg"].get<double>(), 0.0);
    EXPECT_GT(group["held_out_spread_deg"].get<double>(), 0.0);
  }
  ASSERT_EQ(survey["shots"].size(), 24u);
  std::map<std::string, std::vector<double>> azimuths;
  for (const json& shot : survey["shots"]) {
    const double azimuth = shot["azimuth_deg"].get<double>();
    EXPECT_GE(azimuth, 0.0);
    EXPECT_LT(azimuth, 360.0);
    EXPECT_GT(shot["azimuth_sigma_deg"].get<double>(), 0.0);
    if (!shot["group"].is_null()) {
      azimuths[shot["group"].get<std::string>()].push_back(azimuth);
    }
  }
  ASSERT_EQ(azimuths.size(), 2u);
  for (const auto& [name, values] : azimuths) {
    const auto [low, high] = std::minmax_element(values.begin(), values.end());
    EXPECT_LT(*high - *low, 2.0) << name;
  }
  // apply gives each shot the angles calibrate reported for it.
  Succeed({"apply", "--calibration",
           "hc.json", "--input", kSurveyShots, "--where", "device=HC",
           "--group_column", "group", "--mag_columns", "mag_x,mag_y,mag_z",
           "--acc_columns", "grav_x,grav_y,grav_z", "--output", "hc.csv"});
  const std::vector<std::map<std::string, std::string>> rows =
      CsvRows(ReadFile(dir_ / "hc.csv"));
  ASSERT_EQ(rows.size(), 24u);
  for (size_t i = 0; i < rows.size(); ++i) {
    const json& shot = survey["shots"][i];
    EXPECT_NEAR(std::stod(rows[i].at("azimuth_deg")),
                shot["azimuth_deg"].get<double>(), 1e-6);
    EXPECT_NEAR(std::stod(rows[i].at("inclination_deg")),
                shot["inclination_deg"].get<double>(), 1e-6);
  }
}

}  // namespace
}  // namespace fieldcal
