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

/// How the attitudes follow one another.
enum class Trajectory {
  /// Each sample (or static pose) its own random attitude, no time.
  kIndependent,
  /// A hand-held recording (docs/DESIGN.md §5, "Hand-held motion"): one
  /// smooth random rotation, the magnetometer at kHandheldMagRateHz and the
  /// accelerometer and gyroscope at kHandheldInertialPerMag times that,
  /// short holds between motions with linear acceleration.
  kHandheld,
};
constexpr double kHandheldMagRateHz = 50.0;
constexpr int kHandheldInertialPerMag = 4;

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

  Trajectory trajectory = Trajectory::kIndependent;
  /// kHandheld: the fraction of the time held still, in holds of 0.5 s on
  /// average; the stddev per axis of the linear acceleration while moving
  /// (world frame, relative to G; 0.06 is 0.6 m/s^2); the gyroscope's noise
  /// per reading and its initial bias per axis (stddev, rad/s; the bias
  /// then walks by 1e-4 rad/s per root second).
  double held_fraction = 0.13;
  double linear_acceleration = 0.06;
  double gyro_noise = 0.005;
  double gyro_bias = 0.01;
  /// The gyroscope's matrix K_g (GyroOptions::gyro_model): its readings
  /// less the bias are K_g^-1 times the rate in the accelerometer's frame.
  Eigen::Matrix3d gyro_matrix = Eigen::Matrix3d::Identity();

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
  /// kHandheld: each pair's time (seconds), whether the board was held
  /// still then (its accelerometer reading is gravity and noise only), and
  /// the accelerometer and the gyroscope at their own rate (the pairs'
  /// accelerometer readings are every kHandheldInertialPerMag-th of them).
  /// The gyroscope, on the accelerometer's chip, reads the body's rate in
  /// the accelerometer's frame (the calibrated frame of the gauge
  /// acc_upper), plus its bias and noise.
  Eigen::VectorXd time;
  std::vector<bool> still;
  InertialStream inertial;
  /// kHandheld: the gyroscope's bias (it walks) averaged over the recording.
  Eigen::Vector3d mean_gyro_bias = Eigen::Vector3d::Zero();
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
/// group_0, group_1, ...) and its times and inertial stream; the gyroscope's
/// readings only `with_gyro`.
Recording RecordingOf(const Simulation& simulation, bool with_gyro = false);

/// World-frame field and specific force of a calibration's geometry.
Eigen::Vector3d WorldField(const Calibration& calibration);
Eigen::Vector3d WorldGravity(const Calibration& calibration);

}  // namespace fieldcal
