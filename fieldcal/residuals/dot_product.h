// Angle residual of a magnetometer-accelerometer pair, normalised by its own
// first-order standard deviation in raw-measurement space:
//
//   v_m = K_m (u_m - b_m),  n_m = unit(v_m),  likewise v_a, n_a
//   r = (c - cos(theta)) / s,   c = n_m . n_a
//   s² = sigma_m² |K_m^T w_m|² + sigma_a² |K_a^T w_a|²
//   w_m = P_m n_a / |v_m|,  w_a = P_a n_m / |v_a|
//
// with P_m = I - n_m n_m^T (d n_m / d v_m = P_m / |v_m|), likewise P_a, and
// |K^T w|² = w^T M w with the metric M = K K^T (metric.h).
// In two stages, so that each is differentiated with Jets only as wide as
// its inputs (estimator/joint_cost.cc): the geometry (c, w_m, w_a) of the
// pair from the calibrated vectors, then the residual from c, the quadratic
// forms q_m = w_m^T M_m w_m, q_a = w_a^T M_a w_a and theta.
// DotProductOffset: the residual's second-order offset (second_order.h).
// Units: raw readings and sigmas in each sensor's raw units; theta radians.
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "fieldcal/residuals/metric.h"
#include "fieldcal/residuals/second_order.h"

namespace fieldcal {

/// c, w_m, w_a (7, in that order) from the calibrated vectors v_m, v_a.
struct DotProductGeometry {
  static constexpr int kSize = 7;

  template <typename T>
  bool operator()(const T* mag_vector, const T* acc_vector, T* geometry) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Vec3> v_m(mag_vector);
    const Eigen::Map<const Vec3> v_a(acc_vector);
    const T length_m = v_m.norm();
    const T length_a = v_a.norm();
    const Vec3 n_m = v_m / length_m;
    const Vec3 n_a = v_a / length_a;
    const T cosine = n_m.dot(n_a);
    geometry[0] = cosine;
    Eigen::Map<Vec3>(geometry + 1) = (n_a - cosine * n_m) / length_m;
    Eigen::Map<Vec3>(geometry + 4) = (n_m - cosine * n_a) / length_a;
    return true;
  }
};

class DotProductResidual {
 public:
  DotProductResidual(double mag_sigma, double acc_sigma)
      : mag_variance_(mag_sigma * mag_sigma),
        acc_variance_(acc_sigma * acc_sigma) {}

  /// c, the quadratic forms q_m and q_a, theta (one each).
  template <typename T>
  bool operator()(const T* cosine, const T* mag_form, const T* acc_form,
                  const T* angle, T* residual) const {
    using std::cos;
    using std::sqrt;
    const T s = sqrt(mag_variance_ * mag_form[0] + acc_variance_ * acc_form[0]);
    residual[0] = (cosine[0] - cos(angle[0])) / s;
    return true;
  }

 private:
  const double mag_variance_;
  const double acc_variance_;
};

/// The offset of DotProductResidual at v_m, v_a and the packed metrics, for
/// raw noise sigma_m I and sigma_a I. The Hessian of c in v_m is
///   A_m = -(n_m w_m^T + w_m n_m^T) / |v_m| - c P_m / |v_m|²
/// (in u_m: K_m^T A_m K_m), likewise A_a, and in (v_m, v_a) the cross block
/// P_m P_a / (|v_m| |v_a|). With y_m = sigma_m² M_m w_m, y_a likewise:
///   tr(S F) = sum over sensors of sigma² tr(M A),
///   tr(M A_m) = -2 n_m^T M_m w_m / |v_m| - c (tr M_m - n_m^T M_m n_m) / |v_m|²
///   grad f^T S F S grad f = y_m^T A_m y_m + y_a^T A_a y_a
///                           + 2 (P_m y_m) . (P_a y_a) / (|v_m| |v_a|).
class DotProductOffset {
 public:
  DotProductOffset(double mag_sigma, double acc_sigma)
      : variance_{mag_sigma * mag_sigma, acc_sigma * acc_sigma} {}

  template <typename T>
  T operator()(const T* mag_vector, const T* acc_vector, const T* mag_metric,
               const T* acc_metric) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    using std::sqrt;
    const T* vectors[2] = {mag_vector, acc_vector};
    const T* metrics[2] = {mag_metric, acc_metric};
    T length[2];
    Vec3 n[2];
    for (int s = 0; s < 2; ++s) {
      const Eigen::Map<const Vec3> v(vectors[s]);
      length[s] = v.norm();
      n[s] = v / length[s];
    }
    const T c = n[0].dot(n[1]);
    T variance = T(0.0), trace = T(0.0), curvature = T(0.0);
    Vec3 projected[2];  // P y
    for (int s = 0; s < 2; ++s) {
      const Vec3 w = (n[1 - s] - c * n[s]) / length[s];
      const Vec3 Mw = MetricTimes(metrics[s], w.data());
      variance += variance_[s] * w.dot(Mw);
      const T unseen = MetricTrace(metrics[s]) -
                       QuadraticForm(metrics[s], n[s].data());  // tr(M P)
      trace += variance_[s] * (-2.0 * n[s].dot(Mw) / length[s] -
                               c * unseen / (length[s] * length[s]));
      const Vec3 y = variance_[s] * Mw;
      const T ny = n[s].dot(y);
      curvature += -2.0 * ny * w.dot(y) / length[s] -
                   c * (y.squaredNorm() - ny * ny) / (length[s] * length[s]);
      projected[s] = y - ny * n[s];
    }
    curvature += 2.0 * projected[0].dot(projected[1]) / (length[0] * length[1]);
    return SecondOrderOffset(trace, curvature, sqrt(variance));
  }

 private:
  const double variance_[2];
};

}  // namespace fieldcal
