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
    outputs.push_back(
        {FLAGS_output, io::ResultToJson(*result, *options).dump(2) + "\n"});
  }
  if (!FLAGS_rejected_output.empty() && result->refinement()) {
    outputs.push_back(
        {FLAGS_rejected_output, RejectedCsv(*recording, result->rejected)});
  }
  if (Status s = io::WriteFilesAtomically(outputs); !s.ok()) return Fail(s);
  PrintSummary(*result, *options, std::cout);
  return 0;
}

}  // namespace fieldcal::apps
