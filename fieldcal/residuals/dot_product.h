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
// Units: raw readings and sigmas in each sensor's raw units; theta radians.
#pragma once

#include <cmath>

#include <Eigen/Core>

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

}  // namespace fieldcal
