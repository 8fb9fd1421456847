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
// VectorNormOffset: the residual's second-order offset (second_order.h).
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "fieldcal/residuals/metric.h"
#include "fieldcal/residuals/second_order.h"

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

/// The offset of VectorNormResidual at v (3) and M (packed, 6): the Hessian
/// of |v| in u is K^T P K / |v| (P = I - n n^T), so with q = n^T M n
///   tr(S F) = sigma² (tr M - q) / |v|,
///   grad f^T S F S grad f = sigma⁴ (|M n|² - q²) / |v|,   s = sigma sqrt(q).
template <typename T>
T VectorNormOffset(const T* vector, const T* metric, double sigma) {
  using std::sqrt;
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> v(vector);
  const T length = v.norm();
  const Eigen::Matrix<T, 3, 1> n = v / length;
  const T q = QuadraticForm(metric, n.data());
  const T variance = sigma * sigma;
  const T trace = variance * (MetricTrace(metric) - q) / length;
  const T curvature = variance * variance *
                      (MetricTimes(metric, n.data()).squaredNorm() - q * q) /
                      length;
  return SecondOrderOffset(trace, curvature, sigma * sqrt(q));
}

}  // namespace fieldcal
