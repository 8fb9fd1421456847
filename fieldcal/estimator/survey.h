// Survey instruments (compass, clinometer and a pointing axis such as a
// laser): groups of shots known to point in one direction, and each shot's
// azimuth and inclination (docs/DESIGN.md §12).
//
// For calibrated readings v_m, v_a in one frame, the local frame is
//   up = ±v_a / |v_a|,  east = (v_m x up) / |v_m x up|,  north = up x east,
// and the pointing axis p (a unit vector in that frame) points in the world
// along w = (p.east, p.north, p.up): azimuth atan2(w_e, w_n) from magnetic
// north towards east, inclination asin(w_u) above the horizontal.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <ceres/cost_function.h>
#include <ceres/problem.h>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct SurveyOptions {
  /// The pointing axis, a unit vector in the accelerometer's frame; zero:
  /// none (a recording's groups are then refused).
  Eigen::Vector3d pointing_axis = Eigen::Vector3d::Zero();
  /// Whether the still accelerometer reads gravity itself (pointing down,
  /// as some survey instruments store it) rather than the specific force
  /// (up: phones, IMUs). Only the reported angles depend on it.
  bool reads_gravity = false;
  /// Whether the pointing axis is estimated from the groups: two small
  /// tilts t of `pointing_axis` a towards the unit vectors u1, u2 normal to
  /// it (TiltBasis), p = (a + t0 u1 + t1 u2) / |...|: the laser's
  /// misalignment, which survey users calibrate too.
  bool estimate_axis = true;
  /// false: the groups are scored, not fitted (the joint without them).
  bool fit_groups = true;
  /// Whether each group is also scored by a fit without its shots.
  bool hold_out = true;

  bool enabled() const { return pointing_axis.squaredNorm() > 0; }
};

/// An axis named "x", "y", "z", "-x", "-y" or "-z" as a unit vector; false
/// for any other name.
bool ParsePointingAxis(const std::string& name, Eigen::Vector3d* axis);

/// u1, u2 of SurveyOptions::estimate_axis: an orthonormal pair normal to
/// `axis`, u2 = axis x u1.
void TiltBasis(const Eigen::Vector3d& axis, Eigen::Vector3d* u1,
               Eigen::Vector3d* u2);

/// The pointing axis `axis` tilted by `tilt` (two values; T = double or a
/// ceres::Jet), unit length.
template <typename T>
Eigen::Matrix<T, 3, 1> TiltedAxis(const Eigen::Vector3d& axis, const T* tilt) {
  Eigen::Vector3d u1, u2;
  TiltBasis(axis, &u1, &u2);
  const Eigen::Matrix<T, 3, 1> p =
      axis.cast<T>() + tilt[0] * u1.cast<T>() + tilt[1] * u2.cast<T>();
  return p / p.norm();
}

/// The pointing axis's direction in the local (east, north, up) frame of
/// calibrated readings v_m, v_a (T = double or a ceres::Jet).
template <typename T, typename Axis>
Eigen::Matrix<T, 3, 1> WorldDirection(const Eigen::Matrix<T, 3, 1>& v_m,
                                      const Eigen::Matrix<T, 3, 1>& v_a,
                                      const Axis& axis, bool reads_gravity) {
  const Eigen::Matrix<T, 3, 1> up =
      (reads_gravity ? T(-1.0) : T(1.0)) * v_a / v_a.norm();
  Eigen::Matrix<T, 3, 1> east = v_m.cross(up);
  east /= east.norm();
  const Eigen::Matrix<T, 3, 1> north = up.cross(east);
  const Eigen::Matrix<T, 3, 1> p = axis.template cast<T>();
  return Eigen::Matrix<T, 3, 1>(p.dot(east), p.dot(north), p.dot(up));
}

/// The figure survey users quote for one group: the Euclidean norm of the
/// per-component sample standard deviation (n - 1) of its shots' world
/// directions, in degrees (small angles); NaN for fewer than two shots.
double GroupSpreadDeg(const std::vector<Eigen::Vector3d>& directions);

/// The shots of each group, from a recording's per-sample group indices
/// (-1: none), restricted to the samples flagged in `used` (empty: all).
std::vector<std::vector<int>> GroupMembers(const std::vector<int>& group,
                                           int num_groups,
                                           const std::vector<bool>& used);

/// One group's residuals over the calibration blocks (all five, in
/// BlockIndex order, then the pointing axis's tilt when it is estimated):
/// each shot's world direction less the group's mean,
///   r_i = W (w_i - mean_j w_j),
/// with W = diag(lambda)^-1/2 E^T from the two largest eigenpairs of the
/// shots' mean covariance of w, which the sensors' noise implies
/// (GroupWhitening). The mean stands for the group's unknown direction,
/// eliminated: the sum of squares is the profile likelihood, a chi-square
/// on 2 (n - 1) degrees of freedom.
class GroupResidual {
 public:
  GroupResidual(Samples3 mag, Samples3 acc, MatrixForm mag_form,
                MatrixForm acc_form, const SurveyOptions& options,
                Eigen::Matrix<double, 2, 3> whitening);

  int size() const { return 2 * static_cast<int>(mag_.cols()); }

  template <typename T>
  bool operator()(T const* const* blocks, T* residual) const {
    using Vector = Eigen::Matrix<T, 3, 1>;
    const Eigen::Matrix<T, 3, 3> K_m = ExpandMatrix(mag_form_, blocks[kMagMatrix]);
    const Eigen::Matrix<T, 3, 3> K_a = ExpandMatrix(acc_form_, blocks[kAccMatrix]);
    const Vector b_m(blocks[kMagBias][0], blocks[kMagBias][1], blocks[kMagBias][2]);
    const Vector b_a(blocks[kAccBias][0], blocks[kAccBias][1], blocks[kAccBias][2]);
    const T zero[2] = {T(0.0), T(0.0)};
    const Vector p = TiltedAxis<T>(
        options_.pointing_axis,
        options_.estimate_axis ? blocks[kNumBlocks] : zero);
    const int n = static_cast<int>(mag_.cols());
    std::vector<Vector> w(n);
    Vector mean = Vector::Zero();
    for (int i = 0; i < n; ++i) {
      w[i] = WorldDirection<T>(K_m * (mag_.col(i).cast<T>() - b_m),
                               K_a * (acc_.col(i).cast<T>() - b_a), p,
                               options_.reads_gravity);
      mean += w[i] / T(n);
    }
    for (int i = 0; i < n; ++i) {
      const Eigen::Matrix<T, 2, 1> r = whitening_.cast<T>() * (w[i] - mean);
      residual[2 * i] = r[0];
      residual[2 * i + 1] = r[1];
    }
    return true;
  }

 private:
  Samples3 mag_;
  Samples3 acc_;
  MatrixForm mag_form_;
  MatrixForm acc_form_;
  SurveyOptions options_;
  Eigen::Matrix<double, 2, 3> whitening_;
};

/// The covariance of a shot's world direction w that raw noise of sigma_m
/// and sigma_a per axis implies through the calibration (first order). Here
/// and below `options.pointing_axis` is the axis in use (tilted where
/// estimated).
Eigen::Matrix3d DirectionCovariance(const Calibration& calibration,
                                    const Eigen::Vector3d& mag,
                                    const Eigen::Vector3d& acc, double sigma_m,
                                    double sigma_a,
                                    const SurveyOptions& options);

/// W of GroupResidual for the shots `members` of (mag, acc); false where the
/// covariance has not two positive eigenvalues.
bool GroupWhitening(const Calibration& calibration, const Samples3& mag,
                    const Samples3& acc, const std::vector<int>& members,
                    double sigma_m, double sigma_a,
                    const SurveyOptions& options,
                    Eigen::Matrix<double, 2, 3>* whitening);

/// Adds to `problem` a GroupResidual for each group of `members` (shots of
/// mag, acc) of two or more shots whose GroupWhitening exists at `blocks`'
/// calibration and noise sigma_m, sigma_a, its residuals multiplied by
/// `scale` (1 in a fit; their measured spread for the misfit covariance):
/// over the five blocks and, where `tilt` is not null, the pointing axis's
/// tilt (`options.pointing_axis` the named axis). Returns the costs added,
/// owned by the problem.
std::vector<const ceres::CostFunction*> AddGroupResiduals(
    const Samples3& mag, const Samples3& acc,
    const std::vector<std::vector<int>>& members, double sigma_m,
    double sigma_a, double scale, const SurveyOptions& options,
    CalibrationBlocks* blocks, double* tilt, ceres::Problem* problem);

struct SurveyShot {
  int sample = 0;  ///< in the recording
  int group = -1;  ///< index into Survey::groups, -1: none
  double azimuth_deg = 0.0;      ///< [0, 360)
  double inclination_deg = 0.0;  ///< above the horizontal
  /// One sigma: the sensors' noise and the calibration's uncertainty.
  double azimuth_sigma_deg = NAN;
  double inclination_sigma_deg = NAN;
};

struct SurveyGroup {
  std::string name;
  int shots = 0;
  double spread_deg = NAN;  ///< GroupSpreadDeg under the calibration
  /// The same under a fit without this group's shots; NaN: not computed.
  double held_out_spread_deg = NAN;
};

struct Survey {
  /// The named axis, and the one used (tilted by `tilt_deg` where
  /// estimated, `tilt_sigma_deg` its one sigma; NaN: not estimated).
  Eigen::Vector3d named_axis = Eigen::Vector3d::Zero();
  Eigen::Vector3d pointing_axis = Eigen::Vector3d::Zero();
  Eigen::Vector2d tilt_deg{NAN, NAN};
  Eigen::Vector2d tilt_sigma_deg{NAN, NAN};
  bool reads_gravity = false;
  bool groups_fitted = false;
  std::vector<SurveyShot> shots;
  std::vector<SurveyGroup> groups;
  /// Means over the groups (NaN where none has the figure).
  double spread_deg = NAN;
  double held_out_spread_deg = NAN;
  /// The fitted groups' residuals' sum of squares per degree of freedom:
  /// 1 where the sensors' noise explains their spread; NaN unfitted.
  double group_misfit = NAN;
};

/// Why the pointing axis cannot be estimated.
inline constexpr char kAxisUndetermined[] =
    "the groups do not determine the pointing axis: roll the instrument "
    "about it between the shots of a group (or give "
    "--estimate_pointing_axis=false)";

/// The pointing axis's tilt (SurveyOptions::estimate_axis, radians) that
/// best fits the groups `members` of (mag, acc) under a calibration held as
/// it is, and its covariance (raw noise sigma_m, sigma_a; NaN where not
/// finite). Degenerate where no group of two or more shots determines it.
struct AxisTilt {
  Eigen::Vector2d tilt = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Constant(NAN);
};
StatusOr<AxisTilt> FitAxisTilt(const Calibration& calibration,
                               const Samples3& mag, const Samples3& acc,
                               const std::vector<std::vector<int>>& members,
                               double sigma_m, double sigma_a,
                               const SurveyOptions& options);

/// Azimuth and inclination, degrees, of a world direction.
void AzimuthInclinationDeg(const Eigen::Vector3d& w, double* azimuth,
                           double* inclination);

/// The world direction of a shot's raw readings under a calibration.
Eigen::Vector3d ShotDirection(const Calibration& calibration,
                              const Eigen::Vector3d& mag,
                              const Eigen::Vector3d& acc,
                              const SurveyOptions& options);

/// A shot's azimuth and inclination with one sigma: raw noise sigma_m,
/// sigma_a per axis and, when `uncertainty` is given (in the calibration's
/// gauge), the calibration's uncertainty, both to first order (central
/// differences).
SurveyShot MeasureShot(const Calibration& calibration,
                       const Uncertainty* uncertainty,
                       const Eigen::Vector3d& mag, const Eigen::Vector3d& acc,
                       double sigma_m, double sigma_a,
                       const SurveyOptions& options);

}  // namespace fieldcal
