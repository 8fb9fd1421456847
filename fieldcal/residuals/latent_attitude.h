// Latent-attitude residuals (docs/DESIGN.md §4): the attitude of each sample is a
// parameter, and the raw readings are fitted directly.
//
//   u_m = K_m^-1 R^T h_w + b_m,   h_w = H (sin theta, 0, cos theta)
//   u_a = K_a^-1 R^T g_w + b_a,   g_w = (0, 0, G)
//   r   = (u - u_predicted) / sigma        3 residuals per reading
//
// R: sensor -> world, a unit quaternion stored (x, y, z, w) as
// ceres::EigenQuaternionManifold expects. The derivatives are analytic;
// with x = R^T w the calibrated reading and y = K^-1 x,
//
//   dr/dx    = -K^-1 / sigma
//   dr/dK_jk =  K^-1 e_j y_k / sigma          (d K^-1 = -K^-1 dK K^-1)
//   dr/db    = -1 / sigma
//
// and for the unit quaternion (v, s), x = w - 2 s v x w + 2 v x (v x w):
//
//   dx/dv = 2 s [w]x + 2 ((v . w) 1 + v w^T - 2 w v^T),   dx/ds = 2 w x v.
//
// Units: u, b, sigma in each sensor's raw units; H, G in output units; K in
// output per raw unit; theta in radians; r dimensionless (unit variance).
#pragma once

#include <array>
#include <cmath>

#include <ceres/ceres.h>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>

namespace fieldcal {

/// Derivatives of one reading's residual r (3).
struct LatentReadingJacobian {
  Eigen::Matrix3d position;            ///< dr/dx, x = R^T w
  Eigen::Matrix<double, 3, 9> matrix;  ///< dr/dK_jk in column 3 j + k
  double bias = 0.0;                   ///< dr/db = bias * identity
};

/// r = (raw - K^-1 x - b) / sigma of a reading whose calibrated value is
/// predicted to be x (= R^T w); J (may be null) receives its derivatives.
/// K must be invertible.
inline Eigen::Vector3d LatentReadingResidual(const Eigen::Vector3d& raw,
                                             double sigma,
                                             const Eigen::Vector3d& x,
                                             const Eigen::Matrix3d& K,
                                             const Eigen::Vector3d& b,
                                             LatentReadingJacobian* J) {
  const Eigen::Matrix3d K_inverse = K.inverse();
  const Eigen::Vector3d y = K_inverse * x;
  if (J != nullptr) {
    J->position = -K_inverse / sigma;
    for (int j = 0; j < 3; ++j) {
      for (int k = 0; k < 3; ++k) {
        J->matrix.col(3 * j + k) = K_inverse.col(j) * (y[k] / sigma);
      }
    }
    J->bias = -1.0 / sigma;
  }
  return (raw - y - b) / sigma;
}

/// [w]x, the matrix of w x (.).
inline Eigen::Matrix3d CrossMatrix(const Eigen::Vector3d& w) {
  Eigen::Matrix3d w_cross;
  w_cross << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  return w_cross;
}

/// d(R^T w) / d(x, y, z, w) for the unit quaternion R (row-major, as Ceres
/// takes a block's Jacobian).
inline Eigen::Matrix<double, 3, 4, Eigen::RowMajor> RotatedBackJacobian(
    const Eigen::Quaterniond& R, const Eigen::Vector3d& w) {
  const Eigen::Vector3d v = R.vec();
  const double s = R.w();
  Eigen::Matrix<double, 3, 4, Eigen::RowMajor> J;
  J.leftCols<3>() = 2.0 * s * CrossMatrix(w) +
                    2.0 * (v.dot(w) * Eigen::Matrix3d::Identity() +
                           v * w.transpose() - 2.0 * w * v.transpose());
  J.col(3) = 2.0 * w.cross(v);
  return J;
}

/// What the residuals of one sensor's readings share. The sensor's block
/// holds the matrix's free entries, then the bias (3), then for the
/// magnetometer the angle theta (1). layout[3 j + k] is the index in the
/// block of K_jk, or -1 where K_jk is held at zero; entries may share an
/// index (a symmetric matrix's mirrored pairs, a sphere's diagonal).
struct LatentSensor {
  std::array<int, 9> layout;
  int matrix_entries = 9;
  /// The magnetometer: world vector H (sin theta, 0, cos theta), norm = H;
  /// otherwise the accelerometer: (0, 0, G), norm = G.
  bool with_angle = false;
  double norm = 1.0;
  double sigma = 1.0;  ///< raw units; may change between evaluations

  int BlockSize() const { return matrix_entries + 3 + (with_angle ? 1 : 0); }
};

/// One reading's latent residual for Ceres, over the attitude (4, x y z w)
/// and its sensor's block.
class LatentReadingCost final : public ceres::CostFunction {
 public:
  LatentReadingCost(const LatentSensor* sensor, const Eigen::Vector3d& raw)
      : sensor_(*sensor), raw_(raw) {
    set_num_residuals(3);
    mutable_parameter_block_sizes()->assign({4, sensor->BlockSize()});
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const Eigen::Map<const Eigen::Quaterniond> R(parameters[0]);
    const double* block = parameters[1];
    Eigen::Matrix3d K = Eigen::Matrix3d::Zero();
    for (int e = 0; e < 9; ++e) {
      if (sensor_.layout[e] >= 0) K(e / 3, e % 3) = block[sensor_.layout[e]];
    }
    if (!(std::abs(K.determinant()) > 0.0)) return false;
    const int entries = sensor_.matrix_entries;
    const Eigen::Map<const Eigen::Vector3d> b(block + entries);
    const double theta = sensor_.with_angle ? block[entries + 3] : 0.0;
    const Eigen::Vector3d w =
        sensor_.with_angle ? Eigen::Vector3d(sensor_.norm * std::sin(theta),
                                             0.0, sensor_.norm * std::cos(theta))
                           : Eigen::Vector3d(0.0, 0.0, sensor_.norm);
    const bool derivatives = jacobians != nullptr;
    LatentReadingJacobian J;
    Eigen::Map<Eigen::Vector3d> r(residuals);
    r = LatentReadingResidual(raw_, sensor_.sigma, R.conjugate() * w, K, b,
                              derivatives ? &J : nullptr);
    if (!derivatives) return true;
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, 4, Eigen::RowMajor>> d_attitude(
          jacobians[0]);
      d_attitude = J.position * RotatedBackJacobian(R, w);
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>>
          d_block(jacobians[1], 3, sensor_.BlockSize());
      d_block.setZero();
      for (int e = 0; e < 9; ++e) {
        if (sensor_.layout[e] >= 0) {
          d_block.col(sensor_.layout[e]) += J.matrix.col(e);
        }
      }
      d_block.middleCols<3>(entries).diagonal().setConstant(J.bias);
      if (sensor_.with_angle) {
        const Eigen::Vector3d dw(sensor_.norm * std::cos(theta), 0.0,
                                 -sensor_.norm * std::sin(theta));
        d_block.col(entries + 3) = J.position * (R.conjugate() * dw);
      }
    }
    return true;
  }

 private:
  const LatentSensor& sensor_;  // not owned; outlives the cost
  const Eigen::Vector3d raw_;
};

}  // namespace fieldcal
