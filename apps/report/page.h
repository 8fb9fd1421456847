// The calibration report: one self-contained HTML page (inline SVG and CSS,
// no scripts, nothing fetched) showing how well a calibration fits a
// recording.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "fieldcal/io/recording.h"
#include "fieldcal/estimator/sample_selection.h"
#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/diagnosis.h"

namespace fieldcal::apps::report {

/// Everything the page shows.
struct ReportInput {
  std::string calibration_path;
  std::string input_path;
  nlohmann::json file;  ///< the calibration file as read
  Calibration calibration;
  std::optional<Uncertainty> uncertainty;
  /// Raw-noise stddev per axis used to normalise the residuals.
  double mag_noise = 0.0;
  double acc_noise = 0.0;
  bool noise_from_file = false;  ///< else estimated here from the residuals
  const io::Recording* recording = nullptr;
  const SampleSelection* selection = nullptr;
  Diagnosis diagnosis;
};

/// Section ids, in page order (the test checks each is present).
inline constexpr const char* kSectionIds[] = {
    "diagnosis", "points", "residuals", "time", "coverage", "parameters"};

std::string RenderReport(const ReportInput& input);

}  // namespace fieldcal::apps::report
