// fieldcal batch: many devices in one run. Each device's calibrate and
// report run as child processes of this binary, --jobs at a time, so one
// device's failure (or crash) stops no other; then the table of all.
#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <map>
#include <set>
#include <thread>

#include "apps/batch_summary.h"
#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/io/manifest.h"

extern char** environ;

namespace fieldcal::apps {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// The flags batch sets for each device itself.
const std::set<std::string> kPerDeviceFlags = {"input", "acc_input", "output",
                                               "rejected_output"};

bool Has(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

// "--name=value" for each of calibrate's flags given to batch.
std::vector<std::string> BatchWideFlags() {
  std::vector<std::string> flags;
  for (const std::string& name : SubcommandFlags("batch")) {
    gflags::CommandLineFlagInfo info;
    if (Has(SubcommandFlags("calibrate"), name) &&
        gflags::GetCommandLineFlagInfo(name.c_str(), &info) &&
        !info.is_default) {
      flags.push_back("--" + name + "=" + info.current_value);
    }
  }
  return flags;
}

// A device's `flags` cell as "--name=value" words: each a calibrate flag
// batch does not set itself; "--name value", "--name" and "--noname" for a
// boolean are accepted too.
StatusOr<std::vector<std::string>> DeviceFlags(
    const io::ManifestDevice& device, const std::string& manifest) {
  const std::string where =
      manifest + ":" + std::to_string(device.line) + ": device '" +
      device.name + "': ";
  std::vector<std::string> flags;
  for (size_t i = 0; i < device.flags.size(); ++i) {
    const std::string& word = device.flags[i];
    if (word.rfind("--", 0) != 0) {
      return InvalidInput(where + "'" + word + "' is not a --flag");
    }
    const size_t equals = word.find('=');
    std::string name = word.substr(2, equals - 2);
    std::string value =
        equals == std::string::npos ? "" : word.substr(equals + 1);
    gflags::CommandLineFlagInfo info;
    const bool negated = equals == std::string::npos &&
                         name.rfind("no", 0) == 0 &&
                         gflags::GetCommandLineFlagInfo(name.c_str() + 2, &info) &&
                         info.type == "bool";
    if (negated) name = name.substr(2);
    if (!Has(SubcommandFlags("calibrate"), name)) {
      return InvalidInput(where + "--" + name + " is not a flag of calibrate");
    }
    if (kPerDeviceFlags.count(name)) {
      return InvalidInput(where + "--" + name +
                          " is set by batch (the manifest's columns and "
                          "--output_dir)");
    }
    gflags::GetCommandLineFlagInfo(name.c_str(), &info);
    if (equals == std::string::npos) {
      if (info.type == "bool") {
        value = negated ? "false" : "true";
      } else if (i + 1 < device.flags.size()) {
        value = device.flags[++i];
      } else {
        return InvalidInput(where + "--" + name + " has no value");
      }
    }
    flags.push_back("--" + name + "=" + value);
  }
  return flags;
}

// Those of `flags` ("--name=value") that are flags of `subcommand`.
std::vector<std::string> FlagsOf(const std::string& subcommand,
                                 const std::vector<std::string>& flags) {
  std::vector<std::string> kept;
  for (const std::string& flag : flags) {
    if (Has(SubcommandFlags(subcommand), flag.substr(2, flag.find('=') - 2))) {
      kept.push_back(flag);
    }
  }
  return kept;
}

std::string Output(const std::string& name, const char* extension) {
  return (fs::path(FLAGS_output_dir) / (name + extension)).string();
}

// One device to calibrate, then report on.
struct Device {
  io::ManifestDevice row;
  std::vector<std::string> flags;  // batch-wide, then its own
  std::vector<std::string> Arguments(bool report) const {
    std::vector<std::string> args = {report ? "report" : "calibrate",
                                     "--input=" + row.input};
    if (!row.acc_input.empty()) args.push_back("--acc_input=" + row.acc_input);
    if (report) {
      args.push_back("--calibration=" + Output(row.name, ".json"));
      args.push_back("--output=" + Output(row.name, ".html"));
    } else {
      args.push_back("--output=" + Output(row.name, ".json"));
      // One core each: the batch's jobs use the others.
      args.push_back("--num_threads=1");
    }
    for (const std::string& f : FlagsOf(args[0], flags)) args.push_back(f);
    return args;
  }
  bool Done() const {
    std::error_code e;
    return fs::exists(Output(row.name, ".json"), e) &&
           fs::exists(Output(row.name, ".html"), e);
  }
};

// A running step: its process and where its stderr goes.
struct Job {
  size_t device = 0;
  bool report = false;
  pid_t pid = 0;
  std::FILE* err = nullptr;  // an unnamed temporary file
  Clock::time_point start;
};

// Starts this binary with `args`, stdin and stdout /dev/null, stderr to
// `err`, no signal blocked; -1 if it cannot.
pid_t Spawn(const std::string& binary, const std::vector<std::string>& args,
            std::FILE* err) {
  std::vector<std::string> strings = {binary};
  strings.insert(strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : strings) argv.push_back(s.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, fileno(err), 2);
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attributes, &none);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETSIGMASK);
  pid_t pid = -1;
  if (posix_spawn(&pid, binary.c_str(), &actions, &attributes, argv.data(),
                  environ) != 0) {
    pid = -1;
  }
  posix_spawnattr_destroy(&attributes);
  posix_spawn_file_actions_destroy(&actions);
  return pid;
}

// What a failed step said: its last "fieldcal: " line, without the prefix.
std::string ErrorLine(std::FILE* err, const std::string& step, int code) {
  std::rewind(err);
  std::string line, last;
  for (int c; (c = std::fgetc(err)) != EOF;) {
    if (c != '\n') {
      line += static_cast<char>(c);
      continue;
    }
    if (line.rfind("fieldcal: ", 0) == 0) last = line.substr(10);
    line.clear();
  }
  if (!last.empty()) return step + ": " + last;
  return step + (code > 128 ? " ended by signal " + std::to_string(code - 128)
                            : " exited " + std::to_string(code));
}

std::string Seconds(Clock::duration d) {
  char text[32];
  std::snprintf(text, sizeof text, "%.2f s",
                std::chrono::duration<double>(d).count());
  return text;
}

class Batch {
 public:
  Batch(std::vector<Device> devices, std::string binary, int jobs)
      : devices_(std::move(devices)),
        binary_(std::move(binary)),
        jobs_(jobs),
        outcomes_(devices_.size()) {}

  // Runs every device; their outcomes in manifest order.
  StatusOr<std::vector<DeviceOutcome>> Run(bool resume) {
    std::vector<size_t> queue;
    for (size_t d = 0; d < devices_.size(); ++d) {
      outcomes_[d].name = devices_[d].row.name;
      if (resume && devices_[d].Done()) {
        Progress(d, "done before, skipped");
      } else {
        queue.push_back(d);
      }
    }
    std::vector<Job> running(std::min<size_t>(jobs_, queue.size()));
    size_t next = 0;
    for (size_t slot = 0; slot < running.size(); ++slot) {
      if (Status s = Start(slot, queue[next++], false, &running); !s.ok()) {
        return Abandon(s, &running);
      }
    }
    for (size_t active = running.size(); active > 0;) {
      int wait_status = 0;
      const pid_t pid = waitpid(-1, &wait_status, 0);
      if (pid < 0) return IoError(std::string("waitpid: ") + std::strerror(errno));
      const auto job = std::find_if(running.begin(), running.end(),
                                    [&](const Job& j) { return j.pid == pid; });
      if (job == running.end()) continue;
      const size_t slot = job - running.begin();
      SetChild(static_cast<int>(slot), 0);
      const int code = WIFEXITED(wait_status)
                           ? WEXITSTATUS(wait_status)
                           : 128 + WTERMSIG(wait_status);
      const size_t d = job->device;
      const bool report = job->report;
      if (code != 0) {
        outcomes_[d].exit_code = code;
        outcomes_[d].error =
            ErrorLine(job->err, report ? "report" : "calibrate", code);
      }
      std::fclose(job->err);
      *job = Job();
      Status s;
      if (code == 0 && !report) {
        s = Start(slot, d, true, &running);
      } else {
        Progress(d, (code == 0 ? "ok, " : "failed: " + outcomes_[d].error +
                                              ", ") +
                        Seconds(Clock::now() - start_[d]));
        if (next < queue.size()) {
          s = Start(slot, queue[next++], false, &running);
        } else {
          --active;
        }
      }
      if (!s.ok()) return Abandon(s, &running);
    }
    return outcomes_;
  }

 private:
  // A step that cannot start ends the batch: the running ones are waited for
  // (each writes its files or none), then `error` is returned.
  static Status Abandon(const Status& error, std::vector<Job>* running) {
    for (size_t slot = 0; slot < running->size(); ++slot) {
      Job& job = (*running)[slot];
      if (job.pid > 0) waitpid(job.pid, nullptr, 0);
      SetChild(static_cast<int>(slot), 0);
      if (job.err) std::fclose(job.err);
      job = Job();
    }
    return error;
  }

  Status Start(size_t slot, size_t d, bool report, std::vector<Job>* running) {
    if (!report) start_[d] = Clock::now();
    Job& job = (*running)[slot];
    job = {d, report, 0, std::tmpfile(), Clock::now()};
    if (job.err == nullptr) return IoError("cannot create a temporary file");
    // SIGINT and SIGTERM wait while the child starts and is registered:
    // arriving in between, the handler would not know it, and it would
    // run on after the batch.
    sigset_t stop, before;
    sigemptyset(&stop);
    sigaddset(&stop, SIGINT);
    sigaddset(&stop, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &stop, &before);
    job.pid = Spawn(binary_, devices_[d].Arguments(report), job.err);
    if (job.pid > 0) SetChild(static_cast<int>(slot), job.pid);
    pthread_sigmask(SIG_SETMASK, &before, nullptr);
    if (job.pid < 0) return IoError("cannot start " + binary_);
    return Status::Ok();
  }

  void Progress(size_t d, const std::string& what) {
    ++finished_;
    std::cerr << "batch " << finished_ << "/" << devices_.size() << ": "
              << devices_[d].row.name << " " << what << "\n";
  }

  std::vector<Device> devices_;
  std::string binary_;
  int jobs_;
  std::vector<DeviceOutcome> outcomes_;
  std::map<size_t, Clock::time_point> start_;
  size_t finished_ = 0;
};

// The devices of --manifest with their flags; InvalidInput for a bad row.
StatusOr<std::vector<Device>> ManifestDevices() {
  StatusOr<std::vector<io::ManifestDevice>> rows =
      io::ReadManifest(FLAGS_manifest);
  if (!rows.ok()) return rows.status();
  const std::vector<std::string> batch_wide = BatchWideFlags();
  std::vector<Device> devices;
  for (const io::ManifestDevice& row : *rows) {
    StatusOr<std::vector<std::string>> own = DeviceFlags(row, FLAGS_manifest);
    if (!own.ok()) return own.status();
    Device device{row, batch_wide};
    device.flags.insert(device.flags.end(), own->begin(), own->end());
    devices.push_back(std::move(device));
  }
  return devices;
}

// Refuses a batch that would write over one of its inputs: the manifest, a
// device's recordings or a calibration file one of its flags names.
Status CheckOutputsAreNotInputs(const std::vector<Device>& devices) {
  std::map<std::string, std::string> outputs;  // FileIdentity -> path
  for (const Device& d : devices) {
    for (const char* extension : {".json", ".html"}) {
      const std::string path = Output(d.row.name, extension);
      outputs.emplace(FileIdentity(path), path);
    }
  }
  for (const char* extension : {".csv", ".html"}) {
    const std::string path = Output("summary", extension);
    outputs.emplace(FileIdentity(path), path);
  }
  const auto check = [&](const std::string& input, const std::string& what) {
    const auto it = outputs.find(FileIdentity(input));
    if (it == outputs.end()) return Status::Ok();
    return InvalidInput("--output_dir " + FLAGS_output_dir + ": " +
                        it->second + " would be written, and it is " + what +
                        " '" + input + "'; refusing to overwrite it");
  };
  Status status = check(FLAGS_manifest, "the manifest");
  for (const Device& d : devices) {
    const std::string of = "device '" + d.row.name + "''s ";
    if (status.ok()) status = check(d.row.input, of + "input");
    if (status.ok() && !d.row.acc_input.empty()) {
      status = check(d.row.acc_input, of + "acc_input");
    }
    for (const std::string& flag : d.flags) {
      const std::string name = flag.substr(2, flag.find('=') - 2);
      if (status.ok() && Has(FileInputFlags(), name)) {
        status = check(flag.substr(flag.find('=') + 1), of + "--" + name);
      }
    }
  }
  return status;
}

// --summarize DIR: the table of what is in DIR, every device of --manifest
// (one without both files is a failure) or else every DIR/<name>.json.
int RunSummarize() {
  FLAGS_output_dir = FLAGS_summarize;
  std::vector<DeviceOutcome> outcomes;
  if (!FLAGS_manifest.empty()) {
    StatusOr<std::vector<Device>> devices = ManifestDevices();
    if (!devices.ok()) return Fail(devices.status());
    for (const Device& d : *devices) {
      outcomes.push_back({d.row.name, 0, ""});
      if (!d.Done()) {
        outcomes.back() = {d.row.name, -1,
                           "no " + Output(d.row.name, ".json") + " and " +
                               Output(d.row.name, ".html")};
      }
    }
  } else {
    std::error_code e;
    for (const auto& entry : fs::directory_iterator(FLAGS_summarize, e)) {
      const fs::path& p = entry.path();
      if (p.extension() == ".json" && p.stem() != "summary") {
        outcomes.push_back({p.stem().string(), 0, ""});
      }
    }
    if (e) {
      return Fail(IoError(FLAGS_summarize + ": cannot list: " + e.message()));
    }
    std::sort(outcomes.begin(), outcomes.end(),
              [](const auto& a, const auto& b) { return a.name < b.name; });
    if (outcomes.empty()) {
      return Fail(InvalidInput(FLAGS_summarize + ": no calibration files"));
    }
  }
  if (Status s = WriteOutputs(SummaryFiles(FLAGS_summarize, outcomes));
      !s.ok()) {
    return Fail(s);
  }
  const long failed = std::count_if(outcomes.begin(), outcomes.end(),
                                    [](const auto& o) { return o.exit_code; });
  std::cout << "batch: " << outcomes.size() << " devices, " << failed
            << " failed; summary in " << Output("summary", ".csv") << "\n";
  return failed ? kExitSomeFailed : 0;
}

}  // namespace

int RunBatch() {
  if (!FLAGS_summarize.empty()) {
    if (!FLAGS_output_dir.empty()) {
      return Fail(InvalidInput("--summarize DIR writes in DIR; drop --output_dir"));
    }
    return RunSummarize();
  }
  if (FLAGS_manifest.empty() || FLAGS_output_dir.empty()) {
    return Fail(InvalidInput(
        "batch needs --manifest and --output_dir (or --summarize DIR)"));
  }
  if (FLAGS_jobs < 0 || FLAGS_jobs > kMaxChildren) {
    return Fail(InvalidInput("--jobs must be 0 (all cores) to " +
                             std::to_string(kMaxChildren)));
  }
  // The batch-wide calibrate flags, checked once rather than per device.
  if (StatusOr<CalibrationOptions> o = CalibrationOptionsFromFlags(); !o.ok()) {
    return Fail(o.status());
  }
  StatusOr<std::vector<Device>> devices = ManifestDevices();
  if (!devices.ok()) return Fail(devices.status());
  if (Status s = CheckOutputsAreNotInputs(*devices); !s.ok()) return Fail(s);
  std::error_code e;
  fs::create_directories(FLAGS_output_dir, e);
  if (e || !fs::is_directory(FLAGS_output_dir)) {
    return Fail(IoError(FLAGS_output_dir + ": cannot make the folder" +
                        (e ? ": " + e.message() : ": a file is in the way")));
  }
  const std::string binary = fs::read_symlink("/proc/self/exe", e).string();
  if (e) return Fail(IoError("cannot find this program: " + e.message()));
  const int jobs = FLAGS_jobs > 0 ? FLAGS_jobs
                                  : std::max(1u, std::thread::hardware_concurrency());
  const Clock::time_point start = Clock::now();
  Batch batch(std::move(*devices), binary, std::min(jobs, kMaxChildren));
  StatusOr<std::vector<DeviceOutcome>> outcomes = batch.Run(FLAGS_resume);
  if (!outcomes.ok()) return Fail(outcomes.status());
  if (Status s = WriteOutputs(SummaryFiles(FLAGS_output_dir, *outcomes));
      !s.ok()) {
    return Fail(s);
  }
  const long failed = std::count_if(outcomes->begin(), outcomes->end(),
                                    [](const auto& o) { return o.exit_code; });
  std::cout << "batch: " << outcomes->size() << " devices in "
            << Seconds(Clock::now() - start) << ", " << failed
            << " failed; summary in " << Output("summary", ".csv") << " and "
            << Output("summary", ".html") << "\n";
  return failed ? kExitSomeFailed : 0;
}

}  // namespace fieldcal::apps
