// fieldcal calibrate: recording in, calibration file and summary out.
#include <cstdio>
#include <iostream>
#include <sstream>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "apps/memory.h"
#include "apps/summary.h"
#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/result_file.h"

namespace fieldcal::apps {
namespace {

std::string RejectedCsv(const io::Recording& recording,
                        const std::vector<int>& rejected) {
  std::ostringstream out;
  out.precision(17);
  out << "sample,line" << (recording.time.size() ? ",t" : "") << "\n";
  for (int i : rejected) {
    out << i << "," << recording.mag_lines[i];
    if (recording.time.size()) out << "," << recording.time[i];
    out << "\n";
  }
  return out.str();
}

// Refuses a recording whose calibration would not fit in memory, before
// the estimate allocates it.
Status CheckMemory(const io::Recording& recording, Method method) {
  const double per_sample =
      method == Method::kMl ? kMlBytesPerSample : kJointBytesPerSample;
  const double needed = per_sample * recording.mag.cols();
  const double limit = MemoryLimit();
  if (needed <= limit) return Status::Ok();
  const auto megabytes = [](double bytes) {
    return std::to_string(static_cast<long long>(bytes / 1e6)) + " MB";
  };
  return InvalidInput(
      FLAGS_input + ": " + std::to_string(recording.mag.cols()) +
      " samples need about " + megabytes(needed) + " for --method " +
      MethodName(method) + ", more than the " + megabytes(limit) +
      " this process may use (physical memory or ulimit -v); use fewer "
      "samples" + (method == Method::kMl ? " or --method joint" : ""));
}

nlohmann::json TimingsToJson(const std::vector<StageTime>& timings) {
  nlohmann::json out = nlohmann::json::array();
  for (const StageTime& t : timings) {
    out.push_back({{"stage", t.stage},
                   {"seconds", t.seconds},
                   {"cpu_seconds", t.cpu_seconds}});
  }
  return out;
}

// One row per stage and the total, milliseconds.
void PrintTimings(const std::vector<StageTime>& timings, std::ostream& out) {
  out << "stage                    wall ms    cpu ms\n";
  double wall = 0.0, cpu = 0.0;
  const auto row = [&](const std::string& stage, double w, double c) {
    char line[96];
    std::snprintf(line, sizeof line, "%-22s %9.2f %9.2f\n", stage.c_str(),
                  1e3 * w, 1e3 * c);
    out << line;
  };
  for (const StageTime& t : timings) {
    row(t.stage, t.seconds, t.cpu_seconds);
    wall += t.seconds;
    cpu += t.cpu_seconds;
  }
  row("total", wall, cpu);
}

}  // namespace

int RunCalibrate() {
  StatusOr<CalibrationOptions> options = CalibrationOptionsFromFlags();
  if (!options.ok()) return Fail(options.status());
  if (FLAGS_input.empty()) return Fail(InvalidInput("--input is required"));
  std::vector<StageTime> load_time;
  StatusOr<io::Recording> recording = [&] {
    StageTimer timer("load", &load_time);
    return io::LoadRecording(InputOptionsFromFlags());
  }();
  if (!recording.ok()) return Fail(recording.status());
  if (Status s = CheckMemory(*recording, options->method); !s.ok()) {
    return Fail(s);
  }
  StatusOr<CalibrationResult> result = Calibrate(*recording, *options);
  if (!result.ok()) return Fail(result.status());
  std::vector<StageTime>& timings = result->timings;
  timings.insert(timings.begin(), load_time.begin(), load_time.end());

  std::vector<io::OutputFile> outputs;  // written together at the end
  if (!FLAGS_output.empty()) {
    nlohmann::json file = io::ResultToJson(*result, *options);
    io::AddReadingNotes(*recording, &file);
    if (FLAGS_timings) file["timings"] = TimingsToJson(timings);
    outputs.push_back({FLAGS_output, file.dump(2) + "\n"});
  }
  if (!FLAGS_rejected_output.empty() && result->refinement()) {
    outputs.push_back(
        {FLAGS_rejected_output, RejectedCsv(*recording, result->rejected)});
  }
  {
    StageTimer timer("write", &timings);
    if (Status s = WriteOutputs(outputs); !s.ok()) return Fail(s);
  }
  if (FLAGS_timings) PrintTimings(timings, std::cerr);
  if (!recording->time_order_note.empty()) {
    std::cout << "input: " << recording->time_order_note << "\n";
  }
  PrintSummary(*result, *options, std::cout);
  return 0;
}

}  // namespace fieldcal::apps
