#include "fieldcal/estimator/simulate.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "fieldcal/estimator/survey.h"

namespace fieldcal {

Status SimulationOptions::Check() const {
  if (samples < 1 || samples > 100000000) {
    return InvalidInput("--samples must be between 1 and 1e8");
  }
  if (!(field_norm > 0) || !(gravity_norm > 0) || !std::isfinite(field_norm) ||
      !std::isfinite(gravity_norm)) {
    return InvalidInput("--field_norm and --gravity_norm must be positive "
                        "and finite");
  }
  if (!(angle_deg >= 0 && angle_deg <= 180)) {
    return InvalidInput("--angle_deg must be within [0, 180]");
  }
  if (!(tilt_limit_deg >= 0 && tilt_limit_deg <= 180)) {
    return InvalidInput("--tilt_limit_deg must be within [0, 180]");
  }
  if (static_poses < 0) return InvalidInput("--static_poses must be >= 0");
  if (survey_groups < 0 || survey_groups > 10000 || shots_per_group < 2 ||
      shots_per_group > 10000) {
    return InvalidInput("survey groups: 0 to 1e4 groups of 2 to 1e4 shots");
  }
  if (!(survey_aiming_deg >= 0 && survey_aiming_deg <= 10)) {
    return InvalidInput("the survey shots' aiming error must be within "
                        "[0, 10] degrees");
  }
  if (!(survey_roll_deg >= 0 && survey_roll_deg <= 360)) {
    return InvalidInput("the survey groups' roll must be within [0, 360]");
  }
  if (!pointing_tilt_deg.allFinite() ||
      pointing_tilt_deg.cwiseAbs().maxCoeff() > 30) {
    return InvalidInput("the pointing axis's tilt must be within 30 degrees");
  }
  if (survey_groups > 0 && static_poses > 0) {
    return InvalidInput("survey groups and static poses do not combine");
  }
  if (trajectory == Trajectory::kHandheld &&
      (survey_groups > 0 || static_poses > 0 || disturbance_fraction > 0 ||
       motion_fraction > 0 || tilt_limit_deg < 180)) {
    return InvalidInput("the hand-held trajectory does not combine with "
                        "static poses, survey groups, outlier fractions or a "
                        "tilt limit");
  }
  if (!(held_fraction > 0 && held_fraction < 1) ||
      !(linear_acceleration >= 0 && linear_acceleration <= 10) ||
      !(gyro_noise >= 0 && gyro_noise <= 10) ||
      !(gyro_bias >= 0 && gyro_bias <= 10) || !gyro_matrix.allFinite() ||
      !(std::abs(gyro_matrix.determinant()) > 1e-6)) {
    return InvalidInput("the hand-held motion needs a held fraction within "
                        "(0, 1), linear acceleration, gyroscope noise and "
                        "bias within [0, 10] and an invertible gyroscope "
                        "matrix");
  }
  for (double f : {disturbance_fraction, motion_fraction}) {
    if (!(f >= 0 && f <= 1)) {
      return InvalidInput("outlier fractions must be within [0, 1]");
    }
  }
  if (!std::isfinite(mag_noise) || !std::isfinite(acc_noise)) {
    return InvalidInput("noise levels must be finite");
  }
  if (!(acc_scale_error.array() > -1).all() ||
      !acc_scale_error.allFinite()) {
    return InvalidInput("--acc_scale_error must be finite and above -1 on "
                        "every axis");
  }
  return Status::Ok();
}

Calibration DefaultTruth(double field_norm, double gravity_norm,
                         double angle_rad) {
  Calibration truth;
  // Magnetometer: soft iron and scale as an upper-triangular K, hard iron of
  // a third of the field.
  truth.mag.K << 1.10, 0.06, -0.04,  //
      0.0, 0.93, 0.05,               //
      0.0, 0.0, 1.04;
  truth.mag.b = field_norm * Eigen::Vector3d(0.30, -0.20, 0.15);
  // Accelerometer: scale, non-orthogonality and a misalignment of a degree or
  // two with respect to the magnetometer.
  truth.acc.K << 0.98, 0.03, -0.02,  //
      -0.02, 1.02, 0.03,             //
      0.015, -0.025, 0.97;
  truth.acc.b = gravity_norm * Eigen::Vector3d(0.05, -0.03, 0.04);
  truth.field_norm = field_norm;
  truth.gravity_norm = gravity_norm;
  truth.angle_rad = angle_rad;
  truth.gauge = Gauge::kMagUpper;
  return truth;
}

Eigen::Vector3d WorldField(const Calibration& c) {
  return c.field_norm *
         Eigen::Vector3d(std::sin(c.angle_rad), 0.0, std::cos(c.angle_rad));
}

Eigen::Vector3d WorldGravity(const Calibration& c) {
  return Eigen::Vector3d(0.0, 0.0, c.gravity_norm);
}

namespace {

Eigen::Vector3d RandomUnit(std::mt19937_64* rng) {
  std::normal_distribution<double> normal;
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(normal(*rng), normal(*rng), normal(*rng));
  } while (v.norm() < 1e-9);
  return v.normalized();
}

// Uniform over attitudes whose z axis is within tilt_limit of vertical.
Eigen::Quaterniond RandomAttitude(double tilt_limit_rad, std::mt19937_64* rng) {
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const double cos_tilt =
      1.0 - uniform(*rng) * (1.0 - std::cos(std::min(tilt_limit_rad, M_PI)));
  const double azimuth = 2.0 * M_PI * uniform(*rng);
  const double yaw = 2.0 * M_PI * uniform(*rng);
  const Eigen::Vector3d tilt_axis(std::cos(azimuth), std::sin(azimuth), 0.0);
  return Eigen::Quaterniond(
      Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
      Eigen::AngleAxisd(std::acos(cos_tilt), tilt_axis));
}

void RandomizeTruth(Calibration* truth, std::mt19937_64* rng) {
  std::normal_distribution<double> normal;
  for (SensorCalibration* s : {&truth->mag, &truth->acc}) {
    const double norm = s == &truth->mag ? truth->field_norm : truth->gravity_norm;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        s->K(r, c) = (r == c ? 1.0 : 0.0) + 0.05 * normal(*rng);
      }
      s->b[r] = norm * 0.2 * normal(*rng);
    }
  }
  *truth = ToGauge(*truth, Gauge::kMagUpper);
}

// The attitudes of SimulationOptions::survey_groups, in order; sets the
// simulation's groups (the free shots first), its pointing axis and its
// truth's gauge.
std::vector<Eigen::Quaterniond> SurveyGroups(const SimulationOptions& options,
                                             Simulation* sim,
                                             std::mt19937_64* rng) {
  std::vector<Eigen::Quaterniond> attitudes;
  if (options.survey_groups == 0) return attitudes;
  sim->truth = ToGauge(sim->truth, Gauge::kAccUpper);
  sim->named_axis = -Eigen::Vector3d::UnitX();
  sim->pointing_tilt = options.pointing_tilt_deg / kRadToDeg;
  const Eigen::Vector3d p =
      TiltedAxis<double>(sim->named_axis, sim->pointing_tilt.data());
  sim->group.assign(options.samples, -1);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal;
  const double aiming = options.survey_aiming_deg / kRadToDeg;
  const int n = options.shots_per_group;
  for (int g = 0; g < options.survey_groups; ++g) {
    const double azimuth = 2 * M_PI * uniform(*rng);
    const double inclination = (uniform(*rng) - 0.5) * M_PI / 2;
    const Eigen::Vector3d d(std::cos(inclination) * std::cos(azimuth),
                            std::cos(inclination) * std::sin(azimuth),
                            std::sin(inclination));
    // R p = d (sensor -> world), then rolled about d.
    const Eigen::Quaterniond aimed = Eigen::Quaterniond::FromTwoVectors(p, d);
    const double roll = 2 * M_PI * uniform(*rng);
    Eigen::Vector3d across_1, across_2;
    TiltBasis(d, &across_1, &across_2);
    for (int i = 0; i < n; ++i) {
      // Turned by a small rotation e normal to d, the shot points along
      // d + e x d. (No draws without an aiming error, so that the other
      // shots of a seed do not depend on it.)
      Eigen::Quaterniond miss = Eigen::Quaterniond::Identity();
      if (aiming > 0) {
        const Eigen::Vector3d e =
            aiming * (normal(*rng) * across_1 + normal(*rng) * across_2);
        miss = Eigen::AngleAxisd(e.norm(), e.normalized());
      }
      attitudes.push_back(
          miss *
          Eigen::AngleAxisd(roll + options.survey_roll_deg / kRadToDeg * i / n,
                            d) *
          aimed);
      sim->group.push_back(g);
    }
  }
  return attitudes;
}

// An Ornstein-Uhlenbeck process's step of dt with correlation time tau,
// stationary stddev sigma per axis.
Eigen::Vector3d SmoothStep(const Eigen::Vector3d& x, double dt, double tau,
                           double sigma, std::mt19937_64* rng) {
  std::normal_distribution<double> normal;
  const double a = std::exp(-dt / tau);
  return a * x + sigma * std::sqrt(1 - a * a) *
                     Eigen::Vector3d(normal(*rng), normal(*rng), normal(*rng));
}

// How much the board moves at each of `steps` steps of dt, within [0, 1]:
// holds (0; exponential, mean 0.5 s, at least 0.2 s) alternate with motions
// (mean chosen for held_fraction), a hold first; a motion rises and falls as
// sin^2 over 0.25 s at each end, so that rate and acceleration are
// continuous.
Eigen::VectorXd MotionEnvelope(int steps, double dt, double held_fraction,
                               std::mt19937_64* rng) {
  constexpr double kMeanHold = 0.5, kMinHold = 0.2, kRamp = 0.25;
  std::exponential_distribution<double> hold(1 / (kMeanHold - kMinHold));
  std::exponential_distribution<double> motion(
      held_fraction / (kMeanHold * (1 - held_fraction)));
  Eigen::VectorXd envelope = Eigen::VectorXd::Zero(steps);
  // Lengths in steps, at most the recording's (a tiny held fraction draws
  // motions longer than an int counts).
  const auto in_steps = [&](double seconds) {
    return static_cast<int>(std::min(seconds / dt, double(steps)));
  };
  int k = 0;
  while (k < steps) {
    k += in_steps(kMinHold + hold(*rng));
    const int length = in_steps(motion(*rng));
    for (int j = 0; j < length && k + j < steps; ++j) {
      const double edge = std::min(j, length - j) * dt / kRamp;
      envelope[k + j] = std::pow(std::sin(M_PI / 2 * std::min(edge, 1.0)), 2);
    }
    k += length;
  }
  return envelope;
}

// The readings of SimulationOptions::trajectory kHandheld. The rate in the
// body frame and the world-frame linear acceleration are smooth random
// processes scaled by the motion's envelope; the attitude integrates the
// rate, held constant over each inertial step. The rate is an
// Ornstein-Uhlenbeck process low-passed at kRateSmoothing: a hand's angular
// rate has no white angular acceleration (which at 200 Hz would change it
// by 0.07 rad/s a step, more than a gyroscope's noise).
void SimulateHandheld(const SimulationOptions& o, Simulation* sim,
                      std::mt19937_64* rng) {
  constexpr double kRateStddev = 0.5;  // rad/s per axis: 0.87 rad/s RMS
  constexpr double kRateTau = 0.5, kAccelerationTau = 0.3;  // seconds
  constexpr double kRateSmoothing = 0.05;                    // seconds
  constexpr double kBiasWalk = 1e-4;  // rad/s per root second
  std::normal_distribution<double> normal;
  auto noise = [&] {
    return Eigen::Vector3d(normal(*rng), normal(*rng), normal(*rng));
  };
  const int n = o.samples;
  const int steps = n * kHandheldInertialPerMag;
  const double dt = 1 / (kHandheldMagRateHz * kHandheldInertialPerMag);
  const Eigen::VectorXd envelope =
      MotionEnvelope(steps, dt, o.held_fraction, rng);
  const Eigen::Vector3d h_w = WorldField(sim->truth);
  const Eigen::Vector3d g_w = WorldGravity(sim->truth);
  Eigen::Vector3d rough_rate = kRateStddev * noise();
  Eigen::Vector3d rate = rough_rate;
  Eigen::Vector3d acceleration = o.linear_acceleration * noise();
  Eigen::Vector3d bias = o.gyro_bias * noise();
  const Eigen::Matrix3d gyro_inverse = o.gyro_matrix.inverse();
  Eigen::Quaterniond q = RandomAttitude(M_PI, rng);
  // The body frame (the truth's gauge) to the accelerometer's.
  const Eigen::Matrix3d to_acc = GaugeRotation(sim->truth, Gauge::kAccUpper);
  InertialStream& inertial = sim->inertial;
  inertial.acc.resize(3, steps);
  inertial.gyro.resize(3, steps);
  inertial.time.resize(steps);
  sim->mag.resize(3, n);
  sim->acc.resize(3, n);
  sim->time.resize(n);
  sim->outlier.assign(n, false);
  for (int k = 0; k < steps; ++k) {
    const Eigen::Vector3d w = envelope[k] * rate;
    const Eigen::Vector3d f_w =
        g_w + envelope[k] * sim->truth.gravity_norm * acceleration;
    inertial.time[k] = k * dt;
    inertial.acc.col(k) =
        sim->truth.acc.Invert(q.conjugate() * f_w) + o.acc_noise * noise();
    inertial.gyro.col(k) =
        gyro_inverse * (to_acc * w) + bias + o.gyro_noise * noise();
    sim->mean_gyro_bias += bias / steps;
    if (k % kHandheldInertialPerMag == 0) {
      const int i = k / kHandheldInertialPerMag;
      sim->time[i] = inertial.time[k];
      sim->attitude.push_back(q);
      sim->still.push_back(envelope[k] == 0);
      sim->mag.col(i) =
          sim->truth.mag.Invert(q.conjugate() * h_w) + o.mag_noise * noise();
      sim->acc.col(i) = inertial.acc.col(k);
    }
    if (w.norm() > 0) {
      q = (q * Eigen::Quaterniond(Eigen::AngleAxisd(w.norm() * dt,
                                                    w.normalized())))
              .normalized();
    }
    rough_rate = SmoothStep(rough_rate, dt, kRateTau, kRateStddev, rng);
    rate += (rough_rate - rate) * (dt / kRateSmoothing);
    acceleration = SmoothStep(acceleration, dt, kAccelerationTau,
                              o.linear_acceleration, rng);
    bias += kBiasWalk * std::sqrt(dt) * noise();
  }
}

}  // namespace

Simulation Simulate(const SimulationOptions& options) {
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, 1.0);

  Simulation sim;
  sim.truth = DefaultTruth(options.field_norm, options.gravity_norm,
                           options.angle_deg / kRadToDeg);
  if (options.mag_bias_norm > 0.0) {
    sim.truth.mag.b *= options.mag_bias_norm / sim.truth.mag.b.norm();
  }
  if (options.random_truth) RandomizeTruth(&sim.truth, &rng);
  // u - b = diag(1 + e) K^-1 v: K times diag(1 + e)^-1.
  sim.truth.acc.K = sim.truth.acc.K *
                    (Eigen::Vector3d::Ones() + options.acc_scale_error)
                        .cwiseInverse()
                        .asDiagonal();
  sim.mag_noise = options.mag_noise;
  sim.acc_noise = options.acc_noise;
  if (options.trajectory == Trajectory::kHandheld) {
    SimulateHandheld(options, &sim, &rng);
    return sim;
  }
  const Eigen::Vector3d h_w = WorldField(sim.truth);
  const Eigen::Vector3d g_w = WorldGravity(sim.truth);
  const double tilt_limit = options.tilt_limit_deg / kRadToDeg;

  std::vector<Eigen::Quaterniond> poses;
  for (int p = 0; p < options.static_poses; ++p) {
    poses.push_back(RandomAttitude(tilt_limit, &rng));
  }
  const std::vector<Eigen::Quaterniond> grouped =
      SurveyGroups(options, &sim, &rng);
  const int n = options.samples;
  const int total = n + static_cast<int>(grouped.size());
  sim.mag.resize(3, total);
  sim.acc.resize(3, total);
  sim.outlier.assign(total, false);
  for (int i = 0; i < total; ++i) {
    Eigen::Quaterniond q;
    if (i >= n) {
      q = grouped[i - n];
    } else if (poses.empty()) {
      q = RandomAttitude(tilt_limit, &rng);
    } else {
      const int p = static_cast<int>((int64_t(i) * options.static_poses) / n);
      sim.pose.push_back(p);
      q = poses[p];
    }
    sim.attitude.push_back(q);
    Eigen::Vector3d v_m = q.conjugate() * h_w;
    Eigen::Vector3d v_a = q.conjugate() * g_w;
    if (uniform(rng) < options.disturbance_fraction) {
      v_m += options.outlier_magnitude * options.field_norm * RandomUnit(&rng);
      sim.outlier[i] = true;
    }
    if (uniform(rng) < options.motion_fraction) {
      v_a += options.outlier_magnitude * options.gravity_norm * RandomUnit(&rng);
      sim.outlier[i] = true;
    }
    const Eigen::Vector3d noise_m(normal(rng), normal(rng), normal(rng));
    const Eigen::Vector3d noise_a(normal(rng), normal(rng), normal(rng));
    sim.mag.col(i) = sim.truth.mag.Invert(v_m) + options.mag_noise * noise_m;
    sim.acc.col(i) = sim.truth.acc.Invert(v_a) + options.acc_noise * noise_a;
  }
  return sim;
}

Recording RecordingOf(const Simulation& simulation, bool with_gyro) {
  Recording recording;
  recording.mag = simulation.mag;
  recording.acc = simulation.acc;
  recording.time = simulation.time;
  recording.inertial = simulation.inertial;
  if (!with_gyro) recording.inertial.gyro.resize(3, 0);
  recording.group = simulation.group;
  for (int g : simulation.group) {
    while (g >= static_cast<int>(recording.group_names.size())) {
      recording.group_names.push_back(
          "group_" + std::to_string(recording.group_names.size()));
    }
  }
  return recording;
}

}  // namespace fieldcal
