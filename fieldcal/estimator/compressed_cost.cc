#include "fieldcal/estimator/compressed_cost.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>

namespace fieldcal {
namespace {

// Pivot of J^T J, relative to the largest, below which a direction counts as
// not seen by the cost (its row of R is zero).
constexpr double kNegligiblePivot = 1e-13;

}  // namespace

CompressedCost::CompressedCost(std::unique_ptr<ceres::CostFunction> cost)
    : cost_(std::move(cost)) {
  *mutable_parameter_block_sizes() = cost_->parameter_block_sizes();
  int columns = 0;
  for (int size : parameter_block_sizes()) columns += size;
  set_num_residuals(columns + 1);
}

bool CompressedCost::Evaluate(double const* const* parameters,
                              double* residuals, double** jacobians) const {
  const int rows = cost_->num_residuals();
  const std::vector<int32_t>& sizes = parameter_block_sizes();
  Eigen::VectorXd r(rows);
  const int columns = num_residuals() - 1;
  if (jacobians == nullptr) {
    std::fill_n(residuals, num_residuals(), 0.0);
    if (!cost_->Evaluate(parameters, r.data(), nullptr)) return false;
    residuals[0] = r.norm();
    return true;
  }
  std::vector<RowMajorMatrix> blocks(sizes.size());
  std::vector<double*> block_pointers(sizes.size());
  for (size_t b = 0; b < sizes.size(); ++b) {
    blocks[b].resize(rows, sizes[b]);
    block_pointers[b] = blocks[b].data();
  }
  if (!cost_->Evaluate(parameters, r.data(), block_pointers.data())) {
    return false;
  }
  Eigen::MatrixXd J(rows, columns);
  for (size_t b = 0, column = 0; b < sizes.size(); column += sizes[b++]) {
    J.middleCols(column, sizes[b]) = blocks[b];
  }
  // J^T J = P^T L D L^T P (pivoted, semidefinite): R = D^½ L^T P, and
  // R^T z = J^T r gives z = D^-½ L^-1 P J^T r; pivots negligible against the
  // largest (directions the cost does not see) give zero rows.
  Eigen::MatrixXd information = Eigen::MatrixXd::Zero(columns, columns);
  information.selfadjointView<Eigen::Lower>().rankUpdate(J.transpose());
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(information);
  const Eigen::VectorXd d = ldlt.vectorD();
  const double threshold = kNegligiblePivot * d.cwiseAbs().maxCoeff();
  Eigen::VectorXd y = ldlt.transpositionsP() * (J.transpose() * r);
  ldlt.matrixL().solveInPlace(y);
  Eigen::MatrixXd R = ldlt.matrixU();
  R = R * ldlt.transpositionsP().transpose();  // L^T P
  last_rows_.resize(num_residuals());
  for (int i = 0; i < columns; ++i) {
    const double root = d[i] > threshold ? std::sqrt(d[i]) : 0.0;
    last_rows_[i] = root > 0.0 ? y[i] / root : 0.0;
    R.row(i) *= root;
  }
  const double squared = r.squaredNorm();
  const double kept = last_rows_.head(columns).squaredNorm();
  last_rows_[columns] = std::sqrt(std::max(0.0, squared - kept));
  last_R_ = R;
  last_parameters_.clear();
  for (size_t b = 0; b < sizes.size(); ++b) {
    last_parameters_.insert(last_parameters_.end(), parameters[b],
                            parameters[b] + sizes[b]);
  }
  Write(residuals, jacobians);
  return true;
}

bool CompressedCost::EvaluateAgain(double const* const* parameters,
                                   double* residuals,
                                   double** jacobians) const {
  if (last_parameters_.empty()) return false;
  const std::vector<int32_t>& sizes = parameter_block_sizes();
  for (size_t b = 0, k = 0; b < sizes.size(); k += sizes[b++]) {
    if (!std::equal(parameters[b], parameters[b] + sizes[b],
                    last_parameters_.begin() + k)) {
      return false;
    }
  }
  Write(residuals, jacobians);
  return true;
}

void CompressedCost::Write(double* residuals, double** jacobians) const {
  const std::vector<int32_t>& sizes = parameter_block_sizes();
  const int columns = num_residuals() - 1;
  std::copy_n(last_rows_.data(), num_residuals(), residuals);
  for (size_t b = 0, column = 0; b < sizes.size(); column += sizes[b++]) {
    if (jacobians[b] == nullptr) continue;
    Eigen::Map<RowMajorMatrix> out(jacobians[b], num_residuals(), sizes[b]);
    out.setZero();
    out.topRows(columns) = last_R_.middleCols(column, sizes[b]);
  }
}

}  // namespace fieldcal
