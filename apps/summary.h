// What `calibrate` reports: the calibration file's JSON and the printed
// summary, from one struct so the two always agree.
#pragma once

#include <optional>
#include <ostream>
#include <string>

#include <nlohmann/json.hpp>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/models.h"
#include "fieldcal/estimator/sample_ranges.h"

namespace fieldcal::apps {

struct CalibrationReport {
  std::string method;
  Calibration calibration;
  int samples_used = 0;
  int samples_still = 0;      ///< found still (before any averaging)
  int samples_saturated = 0;  ///< with a clipped reading
  int static_intervals = 0;
  std::string selection_note;  ///< what the sample selection did, or ""
  std::optional<Diagnosis> diagnosis;
  std::optional<JointResult> joint;  ///< set for joint and ml
  std::string init_note;  ///< how the two-step started (plain or robust)
  int init_rejected = 0;  ///< magnetometer readings the robust start left out
  std::vector<SampleRange> init_rejected_ranges;  ///< where they lie
  std::vector<SampleRange> rejected_ranges;  ///< of the loss's rejections
  std::optional<ModelChoice> model_choice;   ///< set for --model auto
  ResidualRms before;  ///< of the two-step solution
  ResidualRms after;   ///< of the reported solution
  std::string loss;
  double loss_scale = 0.0;
};

nlohmann::json ReportToJson(const CalibrationReport& report);
void PrintSummary(const CalibrationReport& report, std::ostream& out);

/// --num_threads: 0 means all cores.
int ThreadCount(int flag);

}  // namespace fieldcal::apps
