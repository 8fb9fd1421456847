// Which samples of a recording feed which residuals: static intervals and
// clipped readings (estimator/selection.h), from the --static_*,
// --gyro_*, --select_static, --average_static and --saturation_repeats flags.
// Shared by calibrate, report and compare so they agree on "still".
#pragma once

#include <string>
#include <vector>

#include "fieldcal/io/recording.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/selection.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal::apps {

/// The flag names, for the subcommand table.
const std::vector<std::string>& SelectionFlagNames();

struct SampleSelection {
  /// Per recording sample.
  std::vector<bool> still;  ///< still and not clipped
  std::vector<bool> mag_saturated;
  std::vector<bool> acc_saturated;
  std::vector<StaticInterval> intervals;  ///< on the recording's samples
  int num_still = 0;
  int num_saturated = 0;  ///< samples with a clipped reading, either sensor
  /// --select_static was on but found too few still samples, so every
  /// unclipped sample carries the accelerometer residuals.
  bool fell_back = false;
  bool averaged = false;  ///< static intervals averaged into poses
  /// What the selection did, for the summary ("" when nothing to say).
  std::string note;
  /// The columns of the fit.
  SelectedSamples fit;
};

/// Detects still samples on the accelerometer's own stream (its own rate
/// when it is a separate file, carried to the recording's times) and clipped
/// readings on both sensors, then picks the fit's columns: clipped
/// magnetometer samples are left out, clipped or moving accelerometer samples
/// keep only their field-norm residual.
StatusOr<SampleSelection> SelectFromFlags(const io::InputOptions& input,
                                          const io::Recording& recording);

/// Diagnose() on the selection's fit columns, with a concern added when the
/// selection fell back to every sample. `uncertainty` may be null.
Diagnosis DiagnoseSelection(const SampleSelection& selection,
                            const Calibration& calibration,
                            const Uncertainty* uncertainty, int num_rejected);

}  // namespace fieldcal::apps
