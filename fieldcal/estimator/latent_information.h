// The Fisher information of the latent-attitude model (docs/DESIGN.md §5), shared
// by the Cramer-Rao bound (estimator/bound.h) and the latent ML estimator
// (estimator/ml.h), whose covariance is the bound at the estimated
// parameters, attitudes and noise.
//
// Per sample (or static pose) the residuals r = (u - u_predicted) / sigma of
// residuals/latent_attitude.h are differentiated analytically
// (LatentReadingCost; the quaternion derivative along dq/ddelta =
// (delta / 2, 0) R_i) with respect to the attitude's tangent
// (R = Exp(delta) R_i at delta = 0) and the free parameters: J = [J_q J_c].
// The Fisher information is J^T J; the attitude of pose p is eliminated by
// its Schur complement,
//
//   I = sum_p (J_c^T J_c - J_c^T J_q (J_q^T J_q)^-1 J_q^T J_c)
//     = sum_p E_p^T E_p,        E_p = (1 - P_q) J_c,
//
// with J's magnetometer rows scaled by sqrt(n_m,p) and its accelerometer
// rows by sqrt(n_a,p), the pose's readings of each sensor, and
// P_q the projector onto J_q's columns (a 6 x 3 QR per pose, no
// subtraction of large terms). The raw readings do not enter: the
// information depends on the calibration, the attitudes and the noise only.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/status.h"
#include "fieldcal/residuals/latent_attitude.h"

namespace fieldcal {

/// The calibration blocks a sensor's latent parameter block gathers, in its
/// order: the matrix, the bias and, for the magnetometer, the angle.
std::vector<BlockIndex> LatentSensorParts(bool magnetometer);

/// The description of a sensor's latent residuals for blocks' matrix form;
/// norm: H for the magnetometer, G for the accelerometer.
LatentSensor LatentSensorOf(const CalibrationBlocks& blocks, bool magnetometer,
                            double norm, double sigma);

/// Fisher information of the latent model with the attitudes eliminated,
/// over the free parameters in CalibrationBlocks order, and its split by
/// sensor for variance
/// components: reduced = mag_reduced + acc_reduced (each sum_i E_i,s^T E_i,s
/// over that sensor's rows), and the traces of the attitude part of the hat
/// matrix over each sensor's rows (they add up to the determined attitude
/// parameters: 3 per attitude seen by both sensors, 2 by one).
struct LatentInformation {
  Eigen::MatrixXd reduced;
  /// b with reduced^-1 b the latent ML's first-order bias, E[estimate] -
  /// truth, from fitting an attitude per pose (the incidental-parameter
  /// bias, O(sigma^2), which more poses do not shrink). Per pose, with A =
  /// -J_q, S = (A^T A)^+ the attitude's error covariance and q_j = sum_kl
  /// S_kl d^2 F_j / d delta_k d delta_l (F = -r + const, the scaled
  /// prediction), the residual at the fitted attitude has mean -(1 - P_q) q / 2 to second
  /// order in the noise; the profiled score at the truth has mean
  /// -E_p^T q_p / 2, so b = sum_p E_p^T q_p / 2.
  Eigen::VectorXd attitude_bias;
  Eigen::MatrixXd mag_reduced;
  Eigen::MatrixXd acc_reduced;
  double mag_attitude_share = 0.0;
  double acc_attitude_share = 0.0;
};

/// Readings held at each attitude that enter: mag[p] magnetometer and
/// acc[p] accelerometer readings at attitudes[p] (both sizes
/// attitudes.size()).
struct PoseCounts {
  std::vector<int> mag;
  std::vector<int> acc;
};

/// The readings of sample i at attitude of_sample[i] (all in range) that
/// enter, per sensor: those flagged in mag_used / acc_used.
PoseCounts CountReadings(int num_attitudes, const std::vector<int>& of_sample,
                         const std::vector<bool>& mag_used,
                         const std::vector<bool>& acc_used);

/// One reading of each sensor per attitude (pose null), or sample i at
/// attitudes[pose[i]]; InvalidInput for a pose index outside the attitudes.
StatusOr<PoseCounts> CountPoses(int num_attitudes,
                                const std::vector<int>* pose);

/// The information of the readings `counts` places at `attitudes` for
/// `calibration` in its own gauge and models (held blocks are not
/// parameters). An attitude seen by one sensor only is determined up to the
/// rotation about that sensor's vector, which no residual depends on: only
/// its two determined directions are eliminated. InvalidInput for bad noise
/// levels or a singular matrix; Degenerate when an attitude seen by both sensors is not
/// determined (field parallel to gravity). The same result on any number of
/// threads.
StatusOr<LatentInformation> ComputeLatentInformation(
    const Calibration& calibration,
    const std::vector<Eigen::Quaterniond>& attitudes, const PoseCounts& counts,
    double mag_noise, double acc_noise, int num_threads);

/// The information of survey shots (docs/DESIGN.md §12), one reading of
/// each sensor at each of `attitudes` (R_i, sensor -> world). The shots of a
/// group (group[i] = g >= 0; -1: a free shot) share the world direction d_g
/// of the pointing axis p = TiltedAxis(named_axis, tilt), which is
/// estimated too. Keeping R_i p = d_g, a shot's attitude perturbation is
///   delta_i = alpha_i w_i + w_i x (T_g eps_g - R_i B dtilt),  w_i = R_i p,
/// with alpha_i its roll, eps_g the group direction's change in a basis T_g
/// of its tangent plane and B = dp / dtilt: a group's (eps_g, alpha_i) are
/// eliminated together, a free shot's attitude alone. Over the free
/// parameters in CalibrationBlocks order, then the tilt's two. InvalidInput
/// as ComputeLatentInformation; Degenerate where a shot's or a group's
/// attitudes are not determined.
StatusOr<Eigen::MatrixXd> ComputeSurveyInformation(
    const Calibration& calibration,
    const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<int>& group, const Eigen::Vector3d& named_axis,
    const Eigen::Vector2d& tilt, double mag_noise, double acc_noise);

/// The inverse of a reduced information of `calibration`'s free parameters,
/// named. Calls CovarianceFromInformation (the eigen-decomposition of the
/// unit-diagonal information that ComputeCovariance also uses), so singular
/// information is judged and reported exactly as for the joint estimator.
StatusOr<Uncertainty> InvertInformation(const Eigen::MatrixXd& information,
                                        const Calibration& calibration);

}  // namespace fieldcal
