// The Cramer-Rao bound of the latent-attitude model (docs/DESIGN.md §5): the
// inverse of its information with the attitudes eliminated
// (estimator/latent_information.h), and the TRIAD attitudes that stand in
// for recorded ones.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/latent_information.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/status.h"
#include "fieldcal/residuals/latent_attitude.h"

namespace fieldcal {

/// Lower bound on the covariance of any unbiased estimate of the free
/// parameters in `gauge` (22 in a rotation gauge), for one sample at each of
/// `attitudes` (R_i, sensor -> world, the attitudes of `truth` as given, in
/// whatever gauge it is in) with raw-noise stddev mag_noise and acc_noise
/// per axis (raw units). For a rotation gauge the truth is moved into it by
/// ToGauge (full models) and the attitudes with it; a frame gauge
/// (restricted models) needs the truth in that gauge, and gives the bound
/// of its models' free parameters. Degenerate, naming the weak parameters,
/// when the attitudes cannot determine the calibration.
StatusOr<Uncertainty> CramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    double mag_noise, double acc_noise, Gauge gauge);

/// Static poses: sample i is held at attitudes[pose[i]], and the samples of
/// a pose share its one attitude (n samples at a pose carry the information
/// of one sample with noise sigma / sqrt(n)). Poses without samples are
/// ignored.
StatusOr<Uncertainty> CramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<int>& pose, double mag_noise, double acc_noise,
    Gauge gauge);

/// Every magnetometer reading at its attitude, the accelerometer's only
/// where acc_used (hand-held motion: the samples held still; a moving
/// sample's attitude is then seen by the field alone).
StatusOr<Uncertainty> CramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<bool>& acc_used, double mag_noise, double acc_noise,
    Gauge gauge);
/// The bound of survey shots (ComputeSurveyInformation, one sample at each
/// of `attitudes`, group[i] its group or -1): `truth` in the acc_upper
/// gauge, whose frame holds the pointing axis, `named_axis` tilted by `tilt`
/// (radians) and estimated with the calibration. The calibration's bound
/// with the tilt eliminated, and the tilt's.
struct SurveyBound {
  Uncertainty calibration;
  Eigen::Matrix2d tilt;
};
StatusOr<SurveyBound> SurveyCramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<int>& group, const Eigen::Vector3d& named_axis,
    const Eigen::Vector2d& tilt, double mag_noise, double acc_noise);

/// Attitudes R_i (sensor -> world, world frame of simulate.h) by TRIAD from
/// the readings calibrated with `calibration`: gravity is the primary
/// direction (matched exactly), the field fixes the rotation about it.
std::vector<Eigen::Quaterniond> TriadAttitudes(const Calibration& calibration,
                                               const Samples3& mag,
                                               const Samples3& acc);

}  // namespace fieldcal
