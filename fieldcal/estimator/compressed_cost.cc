#include "fieldcal/estimator/compressed_cost.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>

#include "fieldcal/estimator/parallel.h"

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

namespace {

// Whether `stored` holds the values of `parameters` (blocks of `sizes`).
bool SameValues(double const* const* parameters,
                const std::vector<int32_t>& sizes,
                const std::vector<double>& stored) {
  if (stored.empty()) return false;
  for (size_t b = 0, k = 0; b < sizes.size(); k += sizes[b++]) {
    if (!std::equal(parameters[b], parameters[b] + sizes[b],
                    stored.begin() + k)) {
      return false;
    }
  }
  return true;
}

std::vector<double> Flatten(double const* const* parameters,
                            const std::vector<int32_t>& sizes) {
  std::vector<double> values;
  for (size_t b = 0; b < sizes.size(); ++b) {
    values.insert(values.end(), parameters[b], parameters[b] + sizes[b]);
  }
  return values;
}

}  // namespace

std::vector<bool> CompressedCost::AskedBlocks(double** jacobians) const {
  std::vector<bool> asked(parameter_block_sizes().size());
  for (size_t b = 0; b < asked.size(); ++b) asked[b] = jacobians[b] != nullptr;
  return asked;
}

bool CompressedCost::Evaluate(double const* const* parameters,
                              double* residuals, double** jacobians) const {
  if (jacobians == nullptr) {
    if (!Prepare(parameters, {})) return false;
    std::fill_n(residuals, num_residuals(), 0.0);
    residuals[0] = last_norm_;
    return true;
  }
  if (!Prepare(parameters, AskedBlocks(jacobians))) return false;
  Write(residuals, jacobians);
  return true;
}

bool CompressedCost::EvaluateAgain(double const* const* parameters,
                                   double* residuals,
                                   double** jacobians) const {
  if (!Holds(parameters, AskedBlocks(jacobians))) return false;
  Write(residuals, jacobians);
  return true;
}

bool CompressedCost::Holds(double const* const* parameters,
                           const std::vector<bool>& jacobian_blocks) const {
  if (last_blocks_.size() != jacobian_blocks.size()) return false;
  for (size_t b = 0; b < jacobian_blocks.size(); ++b) {
    if (jacobian_blocks[b] && !last_blocks_[b]) return false;
  }
  return SameValues(parameters, parameter_block_sizes(), last_parameters_);
}

bool CompressedCost::Prepare(double const* const* parameters,
                             const std::vector<bool>& jacobian_blocks) const {
  const int rows = cost_->num_residuals();
  const std::vector<int32_t>& sizes = parameter_block_sizes();
  if (jacobian_blocks.empty()) {
    if (SameValues(parameters, sizes, last_cost_parameters_)) return true;
    Eigen::VectorXd r(rows);
    if (!cost_->Evaluate(parameters, r.data(), nullptr)) return false;
    last_norm_ = r.norm();
    last_cost_parameters_ = Flatten(parameters, sizes);
    return true;
  }
  if (Holds(parameters, jacobian_blocks)) return true;
  Eigen::VectorXd r(rows);
  // Only the blocks asked for (the solver asks none of a held block): the
  // compression's cost grows with the square of its columns.
  std::vector<RowMajorMatrix> blocks(sizes.size());
  std::vector<double*> block_pointers(sizes.size(), nullptr);
  int columns = 0;
  for (size_t b = 0; b < sizes.size(); ++b) {
    if (!jacobian_blocks[b]) continue;
    blocks[b].resize(rows, sizes[b]);
    block_pointers[b] = blocks[b].data();
    columns += sizes[b];
  }
  if (!cost_->Evaluate(parameters, r.data(), block_pointers.data())) {
    return false;
  }
  Eigen::MatrixXd J(rows, columns);
  for (size_t b = 0, column = 0; b < sizes.size(); ++b) {
    if (block_pointers[b] == nullptr) continue;
    J.middleCols(column, sizes[b]) = blocks[b];
    column += sizes[b];
  }
  // J^T J = P^T L D L^T P (pivoted, semidefinite): R = D^½ L^T P, and
  // R^T z = J^T r gives z = D^-½ L^-1 P J^T r; pivots negligible against the
  // largest (directions the cost does not see) give zero rows.
  Eigen::MatrixXd information = Eigen::MatrixXd::Zero(columns, columns);
  information.selfadjointView<Eigen::Lower>().rankUpdate(J.transpose());
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(information);
  const Eigen::VectorXd d = ldlt.vectorD();
  const double threshold =
      columns > 0 ? kNegligiblePivot * d.cwiseAbs().maxCoeff() : 0.0;
  Eigen::VectorXd y = ldlt.transpositionsP() * (J.transpose() * r);
  ldlt.matrixL().solveInPlace(y);
  Eigen::MatrixXd R = ldlt.matrixU();
  R = R * ldlt.transpositionsP().transpose();  // L^T P
  last_rows_.setZero(num_residuals());
  for (int i = 0; i < columns; ++i) {
    const double root = d[i] > threshold ? std::sqrt(d[i]) : 0.0;
    last_rows_[i] = root > 0.0 ? y[i] / root : 0.0;
    R.row(i) *= root;
  }
  const double squared = r.squaredNorm();
  const double kept = last_rows_.head(columns).squaredNorm();
  last_rows_[columns] = std::sqrt(std::max(0.0, squared - kept));
  last_R_ = R;
  last_blocks_ = jacobian_blocks;
  last_parameters_ = Flatten(parameters, sizes);
  return true;
}

// R's columns of a subset of the blocks compressed are a compression of
// those blocks' Jacobian with the same rows: R_s^T R_s = J_s^T J_s and
// R_s^T z = J_s^T r.
void CompressedCost::Write(double* residuals, double** jacobians) const {
  const std::vector<int32_t>& sizes = parameter_block_sizes();
  const int columns = static_cast<int>(last_R_.cols());
  std::copy_n(last_rows_.data(), num_residuals(), residuals);
  for (size_t b = 0, column = 0; b < sizes.size(); ++b) {
    if (!last_blocks_[b]) continue;
    if (jacobians[b] != nullptr) {
      Eigen::Map<RowMajorMatrix> out(jacobians[b], num_residuals(), sizes[b]);
      out.setZero();
      out.topRows(columns) = last_R_.middleCols(column, sizes[b]);
    }
    column += sizes[b];
  }
}

void CompressedCostPreparer::PrepareForEvaluation(
    bool evaluate_jacobians, bool /*new_evaluation_point*/) {
  if (problem_ == nullptr) return;
  struct Batch {
    const CompressedCost* cost;
    std::vector<double*> parameters;
    std::vector<bool> jacobian_blocks;  // the free blocks; empty: cost only
  };
  std::vector<ceres::ResidualBlockId> ids;
  problem_->GetResidualBlocks(&ids);
  std::vector<Batch> batches;
  for (ceres::ResidualBlockId id : ids) {
    const auto* cost = dynamic_cast<const CompressedCost*>(
        problem_->GetCostFunctionForResidualBlock(id));
    if (cost == nullptr) continue;
    Batch batch{cost, {}, {}};
    problem_->GetParameterBlocksForResidualBlock(id, &batch.parameters);
    if (evaluate_jacobians) {
      for (const double* block : batch.parameters) {
        batch.jacobian_blocks.push_back(
            !problem_->IsParameterBlockConstant(block));
      }
    }
    batches.push_back(std::move(batch));
  }
  // A batch that fails is evaluated again by the solver, which reports it.
  ParallelFor(static_cast<int>(batches.size()), num_threads_, [&](int i) {
    batches[i].cost->Prepare(batches[i].parameters.data(),
                             batches[i].jacobian_blocks);
  });
}

}  // namespace fieldcal
