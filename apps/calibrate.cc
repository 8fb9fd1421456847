// fieldcal calibrate: recording in, calibration file and summary out.
#include <iostream>
#include <sstream>

#include "apps/commands.h"
#include "apps/flags.h"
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

// What the reader left out, beside the selection's counts.
void AddReadingNotes(const io::Recording& recording, nlohmann::json* samples) {
  (*samples)["dropped_outside_overlap"] = recording.dropped_outside_overlap;
  (*samples)["dropped_time_order"] = recording.dropped_time_order;
  if (!recording.time_order_note.empty()) {
    (*samples)["time_order_note"] = recording.time_order_note;
  }
}

}  // namespace

int RunCalibrate() {
  StatusOr<CalibrationOptions> options = CalibrationOptionsFromFlags();
  if (!options.ok()) return Fail(options.status());
  if (FLAGS_input.empty()) return Fail(InvalidInput("--input is required"));
  StatusOr<io::Recording> recording = io::LoadRecording(InputOptionsFromFlags());
  if (!recording.ok()) return Fail(recording.status());
  StatusOr<CalibrationResult> result = Calibrate(*recording, *options);
  if (!result.ok()) return Fail(result.status());

  std::vector<io::OutputFile> outputs;  // written together at the end
  if (!FLAGS_output.empty()) {
    nlohmann::json file = io::ResultToJson(*result, *options);
    AddReadingNotes(*recording, &file["samples"]);
    outputs.push_back({FLAGS_output, file.dump(2) + "\n"});
  }
  if (!FLAGS_rejected_output.empty() && result->refinement()) {
    outputs.push_back(
        {FLAGS_rejected_output, RejectedCsv(*recording, result->rejected)});
  }
  if (Status s = io::WriteFilesAtomically(outputs); !s.ok()) return Fail(s);
  if (!recording->time_order_note.empty()) {
    std::cout << "input: " << recording->time_order_note << "\n";
  }
  PrintSummary(*result, *options, std::cout);
  return 0;
}

}  // namespace fieldcal::apps
