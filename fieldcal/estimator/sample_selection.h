// Which samples of a recording feed which residuals: still samples and
// clipped readings (selection.h), then the fit's columns. The one selection
// of the pipeline, the report and compare, so they agree on "still".
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "fieldcal/estimator/recording.h"
#include "fieldcal/estimator/selection.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct SelectionOptions {
  /// Gravity-norm and dot-product residuals on still samples only (the
  /// field norm uses every unclipped sample); with too few still samples
  /// every sample is used, with a note.
  bool select_static = true;
  /// The still test. Its window is `window_seconds` when the recording has
  /// times, else `window_samples`.
  StaticDetectorOptions detector;
  /// Each static interval averaged into one pose (one column with all
  /// residuals).
  bool average_static = false;
  /// A reading is clipped when its axis' extreme value repeats at least this
  /// often (0: no saturation test).
  int saturation_repeats = 5;
  /// When set, the still test judges the accelerometer's readings through
  /// this calibration (their norms then in output units, so an uncalibrated
  /// accelerometer's scale errors do not fail the norm test): the
  /// pipeline's second selection.
  std::optional<SensorCalibration> acc_calibration;

  /// InvalidInput for a value out of range (the detector checks its own).
  Status Check() const;
};

struct SampleSelection {
  /// Per recording sample.
  std::vector<bool> still;  ///< still and not clipped
  std::vector<bool> mag_saturated;
  std::vector<bool> acc_saturated;
  /// Per reading of recording.inertial.gyro (empty without one).
  std::vector<bool> gyro_saturated;
  std::vector<StaticInterval> intervals;  ///< on the recording's samples
  int num_still = 0;
  int num_saturated = 0;  ///< samples with a clipped reading, either sensor
  /// select_static was on but found too few still samples, so every
  /// unclipped sample carries the accelerometer residuals.
  bool fell_back = false;
  bool averaged = false;  ///< static intervals averaged into poses
  /// What the selection did, for the summary ("" when nothing to say).
  std::string note;
  /// The columns of the fit.
  SelectedSamples fit;
  /// Unclipped magnetometer samples of the recording.
  int num_used() const;
};

/// Detects still samples on the accelerometer's own stream (carried to the
/// recording's times when it has its own rate) and clipped readings on both
/// sensors, then picks the fit's columns: clipped magnetometer samples are
/// left out, clipped or moving accelerometer samples keep only their
/// field-norm residual. Survey shots (a recording with groups) are each
/// still and none is clipped: neither test runs on them.
StatusOr<SampleSelection> SelectFromRecording(const Recording& recording,
                                              const SelectionOptions& options);

}  // namespace fieldcal
