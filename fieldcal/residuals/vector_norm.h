// Norm residual of one sensor, normalised by its own first-order standard
// deviation in raw-measurement space (the Sampson distance):
//
//   v = K (u - b),  n = v / |v|,  M = K K^T (metric.h)
//   r = (|v| - norm) / s,   s = sigma |K^T n| = sigma sqrt(n^T M n)
//
// d|v|/du = n^T K, so with raw noise sigma I the residual's noise is
// sigma |K^T n| to first order. s depends on K and stays inside the
// differentiated cost (docs/DESIGN.md §3): holding it fixed biases K.
// The functor takes the calibrated vector v and the metric M, through which
// the joint cost chains the derivatives to K and b.
// Units: u, b, sigma in raw units; v, norm in output units; r dimensionless.
// Serves the magnetometer (norm = H) and the accelerometer (norm = G).
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "fieldcal/residuals/metric.h"

namespace fieldcal {

class VectorNormResidual {
 public:
  VectorNormResidual(double norm, double sigma) : norm_(norm), sigma_(sigma) {}

  /// vector: v (3); metric: M packed (6).
  template <typename T>
  bool operator()(const T* vector, const T* metric, T* residual) const {
    using std::sqrt;
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> v(vector);
    const T length = v.norm();
    const Eigen::Matrix<T, 3, 1> n = v / length;
    residual[0] =
        (length - norm_) / (sigma_ * sqrt(QuadraticForm(metric, n.data())));
    return true;
  }

 private:
  const double norm_;
  const double sigma_;
};

}  // namespace fieldcal
