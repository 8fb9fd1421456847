// Gaussian prior on some of the calibration parameters:
//
//   r = S (x - mean),   S^T S = covariance^-1
//
// x gathers the named parameters from the calibration blocks, so the
// prior's cost is ½ (x - mean)^T covariance^-1 (x - mean): a datasheet, an
// earlier calibration of the same device or a fleet average enters the same
// problem as the data and decides only what the data leaves undetermined.
// Units: those of each parameter; r dimensionless.
#pragma once

#include <utility>
#include <vector>

#include <Eigen/Core>

namespace fieldcal {

class GaussianPriorResidual {
 public:
  /// slots[k] = (block, index) of prior parameter k in the cost's parameter
  /// blocks; sqrt_information = S.
  GaussianPriorResidual(std::vector<std::pair<int, int>> slots,
                        Eigen::VectorXd mean, Eigen::MatrixXd sqrt_information)
      : slots_(std::move(slots)),
        mean_(std::move(mean)),
        sqrt_information_(std::move(sqrt_information)) {}

  int size() const { return static_cast<int>(slots_.size()); }

  template <typename T>
  bool operator()(T const* const* blocks, T* residual) const {
    for (int row = 0; row < size(); ++row) {
      T sum(0.0);
      for (int k = 0; k < size(); ++k) {
        const auto [block, index] = slots_[k];
        sum += sqrt_information_(row, k) * (blocks[block][index] - mean_[k]);
      }
      residual[row] = sum;
    }
    return true;
  }

 private:
  const std::vector<std::pair<int, int>> slots_;
  const Eigen::VectorXd mean_;
  const Eigen::MatrixXd sqrt_information_;
};

}  // namespace fieldcal
