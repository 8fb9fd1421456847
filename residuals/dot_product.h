// Angle residual of a magnetometer-accelerometer pair, normalised by its own
// first-order standard deviation in raw-measurement space:
//
//   v_m = K_m (u_m - b_m),  n_m = unit(v_m),  likewise v_a, n_a
//   r = (n_m . n_a - cos(theta)) / s
//   s² = sigma_m² |K_m^T w_m|² + sigma_a² |K_a^T w_a|²
//   w_m = P_m n_a / |v_m|,  w_a = P_a n_m / |v_a|
//
// with P_m = I - n_m n_m^T (d n_m / d v_m = P_m / |v_m|), likewise P_a, and
// |K^T w|² = w^T M w with the metric M = K K^T (metric.h). The functor takes
// the calibrated vectors and the metrics, through which the joint cost
// chains the derivatives to the matrices and biases.
// Units: raw readings and sigmas in each sensor's raw units; theta radians.
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "residuals/metric.h"

namespace fieldcal {

class DotProductResidual {
 public:
  DotProductResidual(double mag_sigma, double acc_sigma)
      : mag_variance_(mag_sigma * mag_sigma),
        acc_variance_(acc_sigma * acc_sigma) {}

  /// Calibrated vectors v_m, v_a (3), metrics M_m, M_a packed (6), angle
  /// theta (1).
  template <typename T>
  bool operator()(const T* mag_vector, const T* acc_vector,
                  const T* mag_metric, const T* acc_metric, const T* angle,
                  T* residual) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    using std::cos;
    using std::sqrt;
    const Eigen::Map<const Vec3> v_m(mag_vector);
    const Eigen::Map<const Vec3> v_a(acc_vector);
    const T length_m = v_m.norm();
    const T length_a = v_a.norm();
    const Vec3 n_m = v_m / length_m;
    const Vec3 n_a = v_a / length_a;
    const T cosine = n_m.dot(n_a);
    const Vec3 w_m = (n_a - cosine * n_m) / length_m;
    const Vec3 w_a = (n_m - cosine * n_a) / length_a;
    const T s = sqrt(mag_variance_ * QuadraticForm(mag_metric, w_m) +
                     acc_variance_ * QuadraticForm(acc_metric, w_a));
    residual[0] = (cosine - cos(angle[0])) / s;
    return true;
  }

 private:
  const double mag_variance_;
  const double acc_variance_;
};

}  // namespace fieldcal
