// A sensor's metric M = K K^T, packed as its upper triangle
// (M00 M01 M02 M11 M12 M22), and the quadratic form x^T M x = |K^T x|².
//
// The Sampson weights of the residuals (vector_norm.h, dot_product.h) are
// such forms, with x a direction of the sample. The residuals take M rather
// than K: M is the same for every sample, so the joint cost differentiates
// it once per batch and chains through it (estimator/joint_cost.cc).
#pragma once

#include <Eigen/Core>

namespace fieldcal {

constexpr int kMetricSize = 6;

/// metric = K K^T, packed.
template <typename T>
void SensorMetric(const Eigen::Matrix<T, 3, 3>& K, T* metric) {
  const Eigen::Matrix<T, 3, 3> M = K * K.transpose();
  metric[0] = M(0, 0);
  metric[1] = M(0, 1);
  metric[2] = M(0, 2);
  metric[3] = M(1, 1);
  metric[4] = M(1, 2);
  metric[5] = M(2, 2);
}

/// M x for a packed metric.
template <typename T>
Eigen::Matrix<T, 3, 1> MetricTimes(const T* metric, const T* x) {
  return Eigen::Matrix<T, 3, 1>(
      metric[0] * x[0] + metric[1] * x[1] + metric[2] * x[2],
      metric[1] * x[0] + metric[3] * x[1] + metric[4] * x[2],
      metric[2] * x[0] + metric[4] * x[1] + metric[5] * x[2]);
}

/// tr M for a packed metric.
template <typename T>
T MetricTrace(const T* metric) {
  return metric[0] + metric[3] + metric[5];
}

/// x^T M x for a packed metric.
template <typename T>
T QuadraticForm(const T* metric, const T* x) {
  const T y0 = metric[0] * x[0] + 2.0 * (metric[1] * x[1] + metric[2] * x[2]);
  const T y1 = metric[3] * x[1] + 2.0 * (metric[4] * x[2]);
  return x[0] * y0 + x[1] * y1 + x[2] * (metric[5] * x[2]);
}

}  // namespace fieldcal
