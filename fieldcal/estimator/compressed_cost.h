// A cost function compressed to the rows Levenberg-Marquardt needs.
//
// With J the cost's Jacobian over its parameter blocks (p columns),
// R^T R = J^T J (R from a pivoted Cholesky) and R^T z = J^T r, the
// compressed residuals are (z, sqrt(|r|² - |z|²)) and the Jacobian (R; 0):
// the cost ½|r|², the gradient J^T r, the normal equations J^T J and the
// model cost |J d + r|² of any step d are exactly the cost's, so the solver
// takes the same steps and the covariance is the same, while it stores
// p + 1 rows instead of the cost's. The joint problem compresses each batch
// of 3 x kSamplesPerBatch rows to 23 (22 parameters): at 10^6 samples a
// 32 MB Jacobian rather than 528 MB, and a normal-equation product 17 times
// smaller.
// Only the blocks whose Jacobians are asked for are in J (the solver asks
// none of a block held constant; rows beyond p + 1 are then zero).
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
  /// it was at these parameter values (bitwise) and compressed every block
  /// asked for now; false (nothing written) otherwise.
  bool EvaluateAgain(double const* const* parameters, double* residuals,
                     double** jacobians) const;

  /// Makes what Evaluate gives at these parameters, with the Jacobians of
  /// the blocks flagged (none: the cost only), and keeps it for Evaluate;
  /// false where the wrapped cost fails.
  bool Prepare(double const* const* parameters,
               const std::vector<bool>& jacobian_blocks) const;

 private:
  using RowMajorMatrix =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  /// Per block, whether its Jacobian is asked for (not null).
  std::vector<bool> AskedBlocks(double** jacobians) const;
  /// Whether the last evaluation with Jacobians was at these parameters
  /// (bitwise) and compressed every block flagged.
  bool Holds(double const* const* parameters,
             const std::vector<bool>& jacobian_blocks) const;
  /// Writes the rows (z, |e|) and the Jacobian (R; 0) of the last evaluation.
  void Write(double* residuals, double** jacobians) const;

  const std::unique_ptr<ceres::CostFunction> cost_;
  // The last evaluation with Jacobians: its parameters, the blocks it
  // compressed, z and |e|, and R (a column per compressed parameter).
  // Ceres evaluates a residual block on one thread at a time.
  mutable std::vector<double> last_parameters_;
  mutable std::vector<bool> last_blocks_;
  mutable Eigen::VectorXd last_rows_;
  mutable RowMajorMatrix last_R_;
  // The last evaluation of the cost only: its parameters and |r|.
  mutable std::vector<double> last_cost_parameters_;
  mutable double last_norm_ = 0.0;
};

/// Evaluates a problem's compressed costs on `num_threads` threads before
/// each evaluation of the solver (ceres::Problem::Options::
/// evaluation_callback), which then finds each one made: their work, nearly
/// all of a solve's, is shared out, while the solver, on one thread, sums
/// cost and gradient in its one order, so that the solution is the same for
/// any thread count.
class CompressedCostPreparer : public ceres::EvaluationCallback {
 public:
  explicit CompressedCostPreparer(int num_threads)
      : num_threads_(num_threads) {}
  /// The problem whose CompressedCost blocks are prepared (null: none); it
  /// is read at each evaluation, so it may change between solves.
  void Attach(const ceres::Problem* problem) { problem_ = problem; }

  void PrepareForEvaluation(bool evaluate_jacobians,
                            bool new_evaluation_point) override;

 private:
  const int num_threads_;
  const ceres::Problem* problem_ = nullptr;
};

}  // namespace fieldcal
