// A recording in memory: what the calibration pipeline (pipeline.h) takes.
// The estimator knows no files; fieldcal/io/recording.h reads one.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "fieldcal/estimator/calibration.h"

namespace fieldcal {

/// The accelerometer (and a gyroscope) at their own rate, for the still
/// test when they were read from a file of their own or with a gyroscope.
struct InertialStream {
  Samples3 acc;
  Eigen::VectorXd time;  ///< seconds; empty without times
  Samples3 gyro;         ///< empty without a gyroscope
};

struct Recording {
  /// Column i of mag and acc is one simultaneous pair of raw readings.
  Samples3 mag;
  Samples3 acc;
  /// Time of each pair in seconds, strictly increasing; empty if unknown.
  Eigen::VectorXd time;
  /// Empty `inertial.acc`: the still test runs on `acc` and `time` above.
  InertialStream inertial;
  /// Survey shots: per pair, the index into group_names of the group of
  /// shots pointed in one direction it belongs to, -1 for none; empty: not
  /// a survey. Each pair is then a still shot.
  std::vector<int> group;
  std::vector<std::string> group_names;
};

}  // namespace fieldcal
