// fieldcal: joint magnetometer and accelerometer calibration.
// Usage: fieldcal SUBCOMMAND [--flag value ...]; fieldcal SUBCOMMAND --help.
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <new>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "apps/memory.h"

namespace fieldcal::apps {

namespace {

struct Subcommand {
  const char* name;
  const char* summary;
  int (*run)();
  std::vector<std::string> flags;
};

const std::vector<std::string> kInputFlags = {
    "input", "acc_input", "mag_columns", "acc_columns", "time_column",
    "strict_time", "acc_time_offset", "gyro_input"};

// The flags naming files read and files written: no output may be one of
// the command's inputs (or another of its outputs).
const std::vector<std::string> kFileInputFlags = {
    "input",           "acc_input", "gyro_input", "calibration", "calibrations",
    "prior",           "mag_calibration", "acc_calibration", "truth",
    "peer_input",      "reference_attitude"};
const std::vector<std::string> kFileOutputFlags = {
    "output", "rejected_output", "truth_output", "acc_output", "markdown"};

std::vector<std::string> Concat(std::vector<std::string> a,
                                const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Survey shots (README, "Survey instruments").
const std::vector<std::string> kSurveyFlags = {
    "group_column", "free_group", "where", "pointing_axis",
    "acc_reads_gravity", "estimate_pointing_axis", "fit_groups",
    "hold_out_groups"};

const std::vector<std::string>& CalibrateFlags() {
  static const std::vector<std::string> kFlags = Concat(
      Concat(Concat(kInputFlags, kSurveyFlags),
             {"output", "method", "gauge", "field_norm", "gravity_norm",
              "loss", "loss_scale", "mag_noise", "acc_noise",
              "rejected_output", "num_threads", "model", "mag_model",
              "acc_model", "alignment", "timings", "mag_calibration",
              "acc_calibration", "prior", "robust_init", "gyro_noise",
              "estimate_time_offset", "gyro_bias_walk", "gyro_model"}),
      SelectionFlagNames());
  return kFlags;
}

// Those of calibrate's flags batch passes on to every device (it sets the
// files and the threads itself).
std::vector<std::string> BatchCalibrateFlags() {
  std::vector<std::string> flags;
  for (const std::string& name : CalibrateFlags()) {
    if (name != "input" && name != "acc_input" && name != "gyro_input" &&
        name != "output" &&
        name != "rejected_output" && name != "num_threads") {
      flags.push_back(name);
    }
  }
  return flags;
}

const std::vector<Subcommand>& Subcommands() {
  static const std::vector<Subcommand> kSubcommands = {
      {"calibrate",
       "estimate both sensors' calibration from a recording and write the "
       "calibration file",
       RunCalibrate, CalibrateFlags()},
      {"apply",
       "apply a calibration file to a recording: calibrated vectors, norms "
       "and field-gravity angle per sample",
       RunApply,
       Concat(kInputFlags, {"calibration", "output", "where", "group_column",
                            "gyro_columns"})},
      {"export",
       "write a calibration in a firmware's or tool's own format "
       "(ArduPilot, PX4, Adafruit/MotionCal, C header, ROS YAML, MATLAB), "
       "saying what the format cannot hold and what that costs",
       RunExport,
       {"calibration", "format", "output", "mag_units", "acc_units"}},
      {"batch",
       "calibrate many devices in one run, from a manifest (one row per "
       "device): each device's calibration file and report, and one "
       "summary table (CSV and HTML)",
       RunBatch,
       Concat({"manifest", "output_dir", "jobs", "resume", "summarize"},
              BatchCalibrateFlags())},
      {"compare",
       "compare calibrations of one recording (and the raw readings, a "
       "peer's calibrated stream): field-norm spread, angle spread on still "
       "samples, TRIAD attitude error against a reference attitude",
       RunCompare,
       Concat(Concat(kInputFlags, {"calibrations", "peer_input",
                                   "peer_columns", "peer_bias_columns",
                                   "reference_attitude", "reference_columns",
                                   "output"}),
              SelectionFlagNames())},
      {"report",
       "write a self-contained HTML report of a calibration on a recording: "
       "points, residuals, coverage, parameters and the diagnosis",
       RunReport,
       Concat(Concat(kInputFlags, {"calibration", "output", "group_column",
                                   "free_group", "where"}),
              SelectionFlagNames())},
      {"simulate",
       "write a synthetic recording with known truth (CSV) and the truth "
       "(calibration-file JSON)",
       RunSimulate,
       {"output", "truth_output", "samples", "seed", "mag_noise", "acc_noise",
        "field_norm", "gravity_norm", "angle_deg", "tilt_limit_deg",
        "static_poses", "disturbance_fraction", "motion_fraction",
        "random_truth", "acc_scale_error", "trajectory", "acc_output",
        "held_fraction"}},
      {"crlb",
       "the Cramer-Rao bound of a recording's attitudes for a known truth "
       "(covariance of the 22 parameters)",
       RunCrlb,
       Concat(kInputFlags,
              {"truth", "output", "gauge", "mag_noise", "acc_noise"})},
      {"montecarlo",
       "accuracy of the estimators over seeded simulations of a scenario, "
       "against the Cramer-Rao bound (JSON and Markdown)",
       RunMonteCarloCommand,
       {"scenario", "samples", "runs", "seed", "methods", "gauge", "loss",
        "loss_scale", "known_noise", "correct_bias", "bound", "num_threads",
        "gyro_model", "output",
        "markdown"}},
  };
  return kSubcommands;
}

// The files given by those of `names` that are the command's flags, with
// the flag of each (--calibrations: a comma-separated list).
std::vector<std::pair<std::string, std::string>> GivenFiles(
    const Subcommand& command, const std::vector<std::string>& names) {
  std::vector<std::pair<std::string, std::string>> files;
  for (const std::string& name : names) {
    if (std::find(command.flags.begin(), command.flags.end(), name) ==
        command.flags.end()) {
      continue;
    }
    std::istringstream value(
        gflags::GetCommandLineFlagInfoOrDie(name.c_str()).current_value);
    std::string path;
    while (std::getline(value, path, name == "calibrations" ? ',' : '\0')) {
      if (!path.empty()) files.emplace_back(name, path);
    }
  }
  return files;
}

// Refuses, before anything is read, an output that is one of the inputs or
// another output ("-", standard output, excepted).
int CheckOutputsAreNotInputs(const Subcommand& command) {
  const auto outputs = GivenFiles(command, kFileOutputFlags);
  std::vector<std::pair<std::string, std::string>> others =
      GivenFiles(command, kFileInputFlags);
  for (const auto& [flag, path] : outputs) {
    for (const auto& [other_flag, other] : others) {
      if (path != "-" && FileIdentity(path) == FileIdentity(other)) {
        return Fail(InvalidInput(
            "--" + flag + " '" + path + "' is the --" + other_flag +
            " file" + (other != path ? " '" + other + "'" : "") +
            "; refusing to overwrite it"));
      }
    }
    others.emplace_back(flag, path);
  }
  return 0;
}

// With an output on standard output ("-"), what the command prints (its
// summary) goes to stderr.
void SummariesOffStandardOutput(const Subcommand& command) {
  for (const auto& file : GivenFiles(command, kFileOutputFlags)) {
    if (file.second == "-") std::cout.rdbuf(std::cerr.rdbuf());
  }
}

void PrintUsage() {
  std::cout << "fieldcal: joint magnetometer and accelerometer calibration\n\n"
               "usage: fieldcal SUBCOMMAND [--flag value ...]\n\n"
               "subcommands:\n";
  for (const Subcommand& s : Subcommands()) {
    std::cout << "  " << s.name << "\n      " << s.summary << "\n";
  }
  std::cout << "\n'fieldcal SUBCOMMAND --help' lists a subcommand's flags.\n";
}

void PrintSubcommandHelp(const Subcommand& s) {
  std::cout << "fieldcal " << s.name << ": " << s.summary << "\n\nflags:\n";
  for (const std::string& name : s.flags) {
    gflags::CommandLineFlagInfo info;
    CHECK(gflags::GetCommandLineFlagInfo(name.c_str(), &info)) << name;
    std::cout << "  --" << name << " (" << info.description << ")\n"
              << "      default: '" << info.default_value << "'\n";
  }
}

}  // namespace

std::string FileIdentity(const std::string& path) {
  struct stat info;
  if (stat(path.c_str(), &info) == 0) {
    return "inode " + std::to_string(info.st_dev) + ":" +
           std::to_string(info.st_ino);
  }
  std::error_code e;
  namespace fs = std::filesystem;
  const fs::path canonical = fs::weakly_canonical(fs::absolute(path, e), e);
  return e ? "unresolved " + path : "path " + canonical.string();
}

const std::vector<std::string>& FileInputFlags() { return kFileInputFlags; }

const std::vector<std::string>& SubcommandFlags(const std::string& name) {
  static const std::vector<std::string> kNone;
  for (const Subcommand& s : Subcommands()) {
    if (s.name == name) return s.flags;
  }
  return kNone;
}

}  // namespace fieldcal::apps

int main(int argc, char** argv) {
  fieldcal::apps::SetAllocatorPolicy();
  using fieldcal::apps::Subcommands;
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 ||
      std::strcmp(argv[1], "-h") == 0 || std::strcmp(argv[1], "help") == 0) {
    fieldcal::apps::PrintUsage();
    return argc < 2 ? fieldcal::apps::kExitUsage : 0;
  }
  const fieldcal::apps::Subcommand* command = nullptr;
  for (const auto& s : Subcommands()) {
    if (s.name == std::string(argv[1])) command = &s;
  }
  if (command == nullptr) {
    std::cerr << "fieldcal: unknown subcommand '" << argv[1]
              << "'; 'fieldcal --help' lists them\n";
    return fieldcal::apps::kExitUsage;
  }
  for (int i = 2; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      fieldcal::apps::PrintSubcommandHelp(*command);
      return 0;
    }
  }
  // Parse the flags after the subcommand name.
  int sub_argc = argc - 1;
  char** sub_argv = argv + 1;
  gflags::SetUsageMessage("fieldcal SUBCOMMAND [--flag value ...]");
  gflags::ParseCommandLineFlags(&sub_argc, &sub_argv, /*remove_flags=*/true);
  if (sub_argc > 1) {
    std::cerr << "fieldcal: unexpected argument '" << sub_argv[1]
              << "'; flags are written --name value\n";
    return fieldcal::apps::kExitUsage;
  }
  // Another subcommand's flag would be ignored here without a word.
  for (const auto& s : Subcommands()) {
    for (const std::string& flag : s.flags) {
      gflags::CommandLineFlagInfo info;
      if (std::find(command->flags.begin(), command->flags.end(), flag) ==
              command->flags.end() &&
          gflags::GetCommandLineFlagInfo(flag.c_str(), &info) &&
          !info.is_default) {
        std::cerr << "fieldcal: --" << flag << " is not a flag of '"
                  << command->name << "'; 'fieldcal " << command->name
                  << " --help' lists them\n";
        return fieldcal::apps::kExitUsage;
      }
    }
  }
  if (int code = fieldcal::apps::CheckOutputsAreNotInputs(*command)) {
    return code;
  }
  fieldcal::apps::SummariesOffStandardOutput(*command);
  fieldcal::apps::InstallInterruptHandler();
  FLAGS_logtostderr = true;
  // Errors reach the user as one line through Fail(); Ceres' own warnings
  // (a non-finite evaluation, a rank-deficient step) would add noise. --v 1
  // shows the progress messages and everything else.
  if (FLAGS_v == 0) FLAGS_minloglevel = google::GLOG_FATAL;
  google::InitGoogleLogging(argv[0]);
  // The last resort: what the estimates' containers and threads throw.
  try {
    return command->run();
  } catch (const std::bad_alloc&) {
    std::cerr << "fieldcal: out of memory (physical memory or ulimit -v)\n";
  } catch (const std::system_error& e) {
    std::cerr << "fieldcal: " << e.what() << "\n";
  }
  return fieldcal::apps::kExitIoError;
}
