// Synthetic recordings with known truth, made through the inverse model:
// u = K^-1 R^T w + b + noise, with w the world field or specific force.
//
// World frame: specific force along +z, g_w = (0, 0, G); the field in the x-z
// plane with a positive x component, h_w = H (sin theta, 0, cos theta).
// R takes sensor-frame vectors to the world frame (v = R^T w).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/recording.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct SimulationOptions {
  int samples = 300;             ///< sample pairs
  uint64_t seed = 1;             ///< random seed; same seed, same data
  double mag_noise = 0.01;       ///< raw-units stddev per magnetometer axis
  double acc_noise = 0.01;       ///< raw-units stddev per accelerometer axis
  double field_norm = 1.0;       ///< H
  double gravity_norm = 1.0;     ///< G
  double angle_deg = 53.130102;  ///< theta: h = (0.8, 0, 0.6) for g = +z
  /// Attitudes: the board's z axis within this many degrees of vertical
  /// (180: uniformly random attitudes).
  double tilt_limit_deg = 180.0;
  /// > 0: this many static poses, the samples spread evenly over them.
  int static_poses = 0;
  double disturbance_fraction = 0.0;  ///< magnetometer samples disturbed
  double motion_fraction = 0.0;       ///< accelerometer samples in motion
  /// Size of a disturbance / motion, relative to H / G.
  double outlier_magnitude = 0.3;
  /// > 0: the default truth's magnetometer bias (hard iron) rescaled to this
  /// length, raw units (e.g. 40 for 40 uT); 0: its own, 0.39 H.
  double mag_bias_norm = 0.0;
  /// true: random matrices and biases near the defaults (from `seed`)
  /// instead of the default truth.
  bool random_truth = false;
  /// Per-axis scale errors added to the truth's accelerometer: raw axis i
  /// reads (1 + e_i) times what it did (0.2: 20 % too much).
  Eigen::Vector3d acc_scale_error = Eigen::Vector3d::Zero();
  /// > 0: a survey instrument's protocol (docs/DESIGN.md §12): the
  /// `samples` free shots are followed by this many groups of
  /// `shots_per_group` shots, each group along one random world direction
  /// (inclination within 45 degrees of the horizontal) and rolled about
  /// it. The truth is then in the acc_upper gauge, whose frame holds
  /// the pointing axis: -x tilted by `pointing_tilt_deg` (TiltedAxis).
  int survey_groups = 0;
  int shots_per_group = 8;
  /// The roll a group's shots span evenly (0: one attitude repeated).
  double survey_roll_deg = 360.0;
  /// Aiming error: each grouped shot points off its group's direction by
  /// this stddev (degrees) per axis across the line of sight.
  double survey_aiming_deg = 0.0;
  Eigen::Vector2d pointing_tilt_deg{0.5, -1.0};

  /// Sample pairs simulated: `samples` and the survey groups' shots.
  int NumSamples() const { return samples + survey_groups * shots_per_group; }

  /// InvalidInput naming the first option out of range (samples 1..1e8,
  /// positive finite norms and noise, angles in degrees within [0, 180],
  /// fractions within [0, 1]).
  Status Check() const;
};

struct Simulation {
  Samples3 mag;  ///< raw magnetometer readings
  Samples3 acc;  ///< raw accelerometer readings
  std::vector<Eigen::Quaterniond> attitude;  ///< R_i, sensor -> world
  std::vector<int> pose;  ///< static pose index per sample, empty if none
  std::vector<bool> outlier;  ///< sample disturbed or moving
  /// Survey shots: the group of each sample (-1: free), empty without
  /// groups; the named pointing axis, and its true tilt (radians).
  std::vector<int> group;
  Eigen::Vector3d named_axis = Eigen::Vector3d::Zero();
  Eigen::Vector2d pointing_tilt = Eigen::Vector2d::Zero();
  Calibration truth;
  double mag_noise = 0.0;
  double acc_noise = 0.0;
};

/// The default truth: matrices and biases of the size the seed paper's
/// simulation uses (scale errors of a few percent, cross-axis terms of a few
/// hundredths, biases of a few tenths of the field), in the mag_upper gauge.
Calibration DefaultTruth(double field_norm, double gravity_norm,
                         double angle_rad);

Simulation Simulate(const SimulationOptions& options);

/// The simulation's readings as a recording, with its survey groups (named
/// group_0, group_1, ...).
Recording RecordingOf(const Simulation& simulation);

/// World-frame field and specific force of a calibration's geometry.
Eigen::Vector3d WorldField(const Calibration& calibration);
Eigen::Vector3d WorldGravity(const Calibration& calibration);

}  // namespace fieldcal
