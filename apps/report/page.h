// The calibration report: one self-contained HTML page (inline SVG and CSS,
// no scripts, nothing fetched) showing how well a calibration fits a
// recording.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "fieldcal/estimator/sample_selection.h"
#include "fieldcal/estimator/status.h"
#include "fieldcal/io/recording.h"

namespace fieldcal::apps::report {

/// Section ids, in page order (the test checks each is present).
inline constexpr const char* kSectionIds[] = {
    "diagnosis", "points", "residuals", "time", "coverage", "parameters"};

/// The page for the calibration file `file` (as parsed, read from
/// `calibration_path`) on `recording` (read from `input_path`), its samples
/// selected by `selection`. InvalidInput naming the file for a calibration
/// file or a recording the page cannot show; the paths are also shown on the
/// page.
StatusOr<std::string> BuildReport(const nlohmann::json& file,
                                  const std::string& calibration_path,
                                  const io::Recording& recording,
                                  const std::string& input_path,
                                  const SelectionOptions& selection);

}  // namespace fieldcal::apps::report
