// The table of a batch: one row per device, from its calibration file
// (summary.csv and a sortable summary.html).
#pragma once

#include <string>
#include <vector>

#include "fieldcal/io/atomic_file.h"

namespace fieldcal::apps {

/// How one device of a batch ended.
struct DeviceOutcome {
  std::string name;
  /// Of the step that failed; 0: calibrated and reported; -1: failed, the
  /// code unknown (a step run elsewhere, --summarize).
  int exit_code = 0;
  std::string error;  ///< that step's error line, when exit_code != 0
};

/// DIR/summary.csv and DIR/summary.html for `outcomes`, in their order: the
/// verdict, the consistency figures and the key parameters with their one
/// sigma, read from each calibrated device's DIR/<name>.json. A file that
/// cannot be read makes its row a failure naming why.
std::vector<io::OutputFile> SummaryFiles(
    const std::string& dir, const std::vector<DeviceOutcome>& outcomes);

}  // namespace fieldcal::apps
