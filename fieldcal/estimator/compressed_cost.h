// A cost function compressed to the rows Levenberg-Marquardt needs.
//
// With J the cost's Jacobian over all its parameter blocks (p columns),
// R^T R = J^T J (R from a pivoted Cholesky) and R^T z = J^T r, the
// compressed residuals are (z, sqrt(|r|² - |z|²)) and the Jacobian (R; 0):
// the cost ½|r|², the gradient J^T r, the normal equations J^T J and the
// model cost |J d + r|² of any step d are exactly the cost's, so the solver
// takes the same steps and the covariance is the same, while it stores
// p + 1 rows instead of the cost's. The joint problem compresses each batch
// of 3 x kSamplesPerBatch rows to 23 (22 parameters): at 10^6 samples a
// 32 MB Jacobian rather than 528 MB, and a normal-equation product 17 times
// smaller.
// Evaluated without Jacobians it gives (|r|, 0, ...): the same cost.
// The rows are no longer residuals of their own: read those from the
// wrapped cost.
// The last evaluation with Jacobians is kept: at the solver's last step it
// is the covariance's (EvaluateAgain), which then costs no Jacobian.
#pragma once

#include <memory>
#include <vector>

#include <Eigen/Core>
#include <ceres/ceres.h>

namespace fieldcal {

class CompressedCost : public ceres::CostFunction {
 public:
  explicit CompressedCost(std::unique_ptr<ceres::CostFunction> cost);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

  /// What Evaluate with Jacobians gives, from the last such evaluation, when
  /// it was at these parameter values (bitwise); false (nothing written)
  /// otherwise.
  bool EvaluateAgain(double const* const* parameters, double* residuals,
                     double** jacobians) const;

 private:
  using RowMajorMatrix =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  /// Writes the rows (z, |e|) and the Jacobian (R; 0) of the last evaluation.
  void Write(double* residuals, double** jacobians) const;

  const std::unique_ptr<ceres::CostFunction> cost_;
  // The last evaluation with Jacobians: its parameters, z and |e|, and R.
  // Ceres evaluates a residual block on one thread at a time.
  mutable std::vector<double> last_parameters_;
  mutable Eigen::VectorXd last_rows_;
  mutable RowMajorMatrix last_R_;
};

}  // namespace fieldcal
