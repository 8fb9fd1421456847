// The gyroscope's residuals (docs/DESIGN.md §4, "With the gyroscope"): the
// link of two consecutive attitudes by the rotation the gyroscope measures
// between them, and the random walk of its bias between two knots.
//
//   r = Log(dR(b, d)^T R_from^T R_to) / sigma,
//   dR(b, d) = Exp(K (w_a - b) d) prod_k Exp(K (w_k - b) dt_k) Exp(-K (w_b - b) d)
//
// over the readings w_k of the interval, each held for dt_k (R: sensor ->
// world). d is the time to add to the gyroscope's stamps to put them on the
// samples' clock: the interval [a, b] of the samples' clock is [a - d, b - d]
// of the gyroscope's, whose rotation is dR to first order in d, with w_a,
// w_b the readings at the interval's ends. K is the gyroscope's matrix
// (scale, non-orthogonality and the rotation from its axes to the frame of
// the attitudes R), or the identity. Units: w, b in rad/s; dt, d in
// seconds; sigma in radians; r dimensionless (unit variance). Quaternions are
// stored (x, y, z, w), as ceres::EigenQuaternionManifold expects.
#pragma once

#include <utility>

#include <ceres/rotation.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fieldcal {

/// Exp(phi) as a quaternion, for autodiff.
template <typename T>
Eigen::Quaternion<T> RotationExp(const Eigen::Matrix<T, 3, 1>& phi) {
  T q[4];  // w, x, y, z
  ceres::AngleAxisToQuaternion(phi.data(), q);
  return Eigen::Quaternion<T>(q[0], q[1], q[2], q[3]);
}

/// The link r above; parameters: the earlier attitude (4), the later one
/// (4), the gyroscope's bias (3), the time offset d (1) and K (9, row by
/// row).
struct GyroLinkCost {
  /// `rate`: the interval's readings (3 x k, at least one), `dt` each one's
  /// hold (seconds).
  GyroLinkCost(Eigen::Matrix<double, 3, Eigen::Dynamic> rate,
               Eigen::VectorXd dt, double sigma)
      : rate(std::move(rate)), dt(std::move(dt)), inverse_sigma(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* from, const T* to, const T* bias,
                  const T* time_offset, const T* matrix, T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> R_from(from), R_to(to);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> b(bias);
    const Eigen::Map<const Eigen::Matrix<T, 3, 3, Eigen::RowMajor>> K(matrix);
    const T offset = *time_offset;
    const auto corrected = [&](Eigen::Index k) -> Eigen::Matrix<T, 3, 1> {
      return K * (rate.col(k).template cast<T>() - b);
    };
    Eigen::Quaternion<T> delta = RotationExp<T>(corrected(0) * offset);
    for (Eigen::Index k = 0; k < rate.cols(); ++k) {
      delta = delta * RotationExp<T>(corrected(k) * T(dt[k]));
    }
    delta = delta * RotationExp<T>(corrected(rate.cols() - 1) * -offset);
    const Eigen::Quaternion<T> e = delta.conjugate() * R_from.conjugate() * R_to;
    const T q[4] = {e.w(), e.x(), e.y(), e.z()};
    ceres::QuaternionToAngleAxis(q, residual);
    for (int k = 0; k < 3; ++k) residual[k] *= T(inverse_sigma);
    return true;
  }

  Eigen::Matrix<double, 3, Eigen::Dynamic> rate;
  Eigen::VectorXd dt;
  double inverse_sigma;
};

/// GyroLinkCost with K the identity (no matrix block: a smaller Jet).
struct GyroBiasLinkCost {
  template <typename T>
  bool operator()(const T* from, const T* to, const T* bias,
                  const T* time_offset, T* residual) const {
    const T identity[9] = {T(1), T(0), T(0), T(0), T(1), T(0), T(0), T(0), T(1)};
    return link(from, to, bias, time_offset, identity, residual);
  }
  GyroLinkCost link;
};

/// The bias's random walk between consecutive knots: (b_to - b_from) /
/// sigma, sigma = walk * sqrt(spacing) (rad/s); parameters: the two biases.
struct BiasWalkCost {
  template <typename T>
  bool operator()(const T* from, const T* to, T* residual) const {
    for (int k = 0; k < 3; ++k) {
      residual[k] = (to[k] - from[k]) * T(inverse_sigma);
    }
    return true;
  }
  double inverse_sigma;
};

}  // namespace fieldcal
