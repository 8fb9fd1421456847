#include "fieldcal/estimator/covariance.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <sstream>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "fieldcal/estimator/compressed_cost.h"
#include "fieldcal/estimator/parallel.h"

namespace fieldcal {

namespace {

// Relative eigenvalue of the information matrix under which a direction
// counts as undetermined.
constexpr double kUndeterminedRatio = 1e-12;
// Share of an undetermined direction a parameter must carry to be named.
constexpr double kNamedLoading = 0.3;

using RowMajorMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Residual blocks per chunk of the information sum: a joint problem of up to
// 64 x 128 = 8192 samples is one chunk, summed in the order of its blocks.
constexpr int kResidualBlocksPerChunk = 64;


// Names the parameters of the eigenvectors (of the unit-diagonal
// information) whose eigenvalues are negligible.
std::string DescribeUndetermined(
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>& eig,
    const std::vector<std::string>& names) {
  const double largest = eig.eigenvalues().maxCoeff();
  std::set<std::string> weak;
  for (int k = 0; k < eig.eigenvalues().size(); ++k) {
    if (eig.eigenvalues()[k] > kUndeterminedRatio * largest) break;
    for (int i = 0; i < eig.eigenvectors().rows(); ++i) {
      if (std::abs(eig.eigenvectors()(i, k)) > kNamedLoading) {
        weak.insert(names[i]);
      }
    }
  }
  bool mag = false, acc = false;
  std::ostringstream m;
  m << "the data cannot determine";
  for (const std::string& name : weak) {
    m << " " << name;
    mag |= name.rfind("mag", 0) == 0;
    acc |= name.rfind("acc", 0) == 0 || name == "angle_rad";
  }
  m << ":";
  if (mag) m << " rotate the board about all three axes so the magnetometer "
                "sees the field from many directions;";
  if (acc) m << " tilt the board through many attitudes, far from level, "
                "so the accelerometer sees gravity from many directions;";
  return m.str();
}

}  // namespace

// Each residual block's Jacobian is evaluated and accumulated on its own, so
// the full Jacobian is never stored. The residual blocks are summed in fixed
// chunks (ParallelForChunks), the chunks' sums then added in chunk order: the
// result is the same on any number of threads.
Eigen::MatrixXd Information(ceres::Problem* problem, CalibrationBlocks* blocks,
                            int num_threads,
                            const std::vector<double*>& nuisance,
                            Eigen::MatrixXd* nuisance_information) {
  std::vector<double*> free = blocks->FreePointers();
  const int calibration_blocks = static_cast<int>(free.size());
  free.insert(free.end(), nuisance.begin(), nuisance.end());
  std::map<const double*, int> column;  // first column of each free block
  int columns = 0;
  for (double* block : free) {
    column[block] = columns;
    columns += problem->ParameterBlockSize(block);
  }
  std::vector<ceres::ResidualBlockId> residual_blocks;
  problem->GetResidualBlocks(&residual_blocks);
  const int count = static_cast<int>(residual_blocks.size());
  std::vector<Eigen::MatrixXd> partial(
      NumChunks(count, kResidualBlocksPerChunk),
      Eigen::MatrixXd::Zero(columns, columns));
  const auto accumulate = [&](int chunk, int begin, int end) {
    std::vector<double*> parameters;
    RowMajorMatrix jacobian;
    std::vector<RowMajorMatrix> block_jacobians;
    std::vector<double*> jacobian_blocks;
    Eigen::VectorXd residuals;
    for (int r = begin; r < end; ++r) {
      const ceres::ResidualBlockId id = residual_blocks[r];
      CHECK(problem->GetLossFunctionForResidualBlock(id) == nullptr)
          << "the covariance expects the loss inside the cost (joint_cost.h)";
      const ceres::CostFunction* cost =
          problem->GetCostFunctionForResidualBlock(id);
      problem->GetParameterBlocksForResidualBlock(id, &parameters);
      const int rows = cost->num_residuals();
      residuals.resize(rows);
      jacobian = RowMajorMatrix::Zero(rows, columns);
      block_jacobians.resize(parameters.size());
      jacobian_blocks.assign(parameters.size(), nullptr);
      for (size_t b = 0; b < parameters.size(); ++b) {
        if (column.count(parameters[b]) == 0) continue;  // held constant
        block_jacobians[b].resize(rows, cost->parameter_block_sizes()[b]);
        jacobian_blocks[b] = block_jacobians[b].data();
      }
      // A compressed batch keeps the solver's last Jacobian, usually here.
      const auto* compressed = dynamic_cast<const CompressedCost*>(cost);
      if (!(compressed != nullptr &&
            compressed->EvaluateAgain(parameters.data(), residuals.data(),
                                      jacobian_blocks.data())) &&
          !cost->Evaluate(parameters.data(), residuals.data(),
                          jacobian_blocks.data())) {
        partial[chunk].setConstant(NAN);  // reported as not finite
        return;
      }
      for (size_t b = 0; b < parameters.size(); ++b) {
        if (jacobian_blocks[b] == nullptr) continue;
        jacobian.middleCols(column.at(parameters[b]),
                            block_jacobians[b].cols()) += block_jacobians[b];
      }
      partial[chunk].selfadjointView<Eigen::Lower>().rankUpdate(
          jacobian.transpose());
    }
  };
  ParallelForChunks(count, num_threads, accumulate, kResidualBlocksPerChunk);
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(columns, columns);
  for (const Eigen::MatrixXd& p : partial) sum += p;
  const Eigen::MatrixXd information = sum.selfadjointView<Eigen::Lower>();
  int c = 0;
  for (int b = 0; b < calibration_blocks; ++b) {
    c += problem->ParameterBlockSize(free[b]);
  }
  const int n = columns - c;
  if (n == 0) return information;
  const Eigen::MatrixXd H_cc = information.topLeftCorner(c, c);
  const Eigen::MatrixXd H_cn = information.topRightCorner(c, n);
  const Eigen::MatrixXd H_nn = information.bottomRightCorner(n, n);
  // Nuisance parameters the data do not determine: no finite information.
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> nuisance_eigen(H_nn);
  if (!(nuisance_eigen.eigenvalues().minCoeff() >
        kUndeterminedRatio * information.diagonal().maxCoeff())) {
    if (nuisance_information != nullptr) {
      *nuisance_information = Eigen::MatrixXd::Constant(n, n, NAN);
    }
    return Eigen::MatrixXd::Constant(c, c, NAN);
  }
  if (nuisance_information != nullptr) {
    *nuisance_information =
        H_nn - H_cn.transpose() * H_cc.ldlt().solve(H_cn);
  }
  return H_cc - H_cn * H_nn.ldlt().solve(H_cn.transpose());
}

Uncertainty SandwichCovariance(const Uncertainty& weighted,
                               const Eigen::MatrixXd& actual) {
  Uncertainty out = weighted;
  out.covariance = weighted.covariance * actual * weighted.covariance;
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
  return out;
}

StatusOr<Uncertainty> CovarianceFromInformation(
    const Eigen::MatrixXd& information, std::vector<std::string> names) {
  CHECK_EQ(information.rows(), static_cast<int>(names.size()));
  if (!information.allFinite()) {
    return InvalidInput("the information matrix is not finite");
  }
  Uncertainty out;
  out.names = std::move(names);
  // Invert through the eigen-decomposition of the unit-diagonal information,
  // so parameters of different units compare and undetermined directions
  // are found rather than inverted.
  const Eigen::VectorXd d =
      information.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(
      d.asDiagonal() * information * d.asDiagonal());
  if (!(eig.eigenvalues().minCoeff() >
        kUndeterminedRatio * eig.eigenvalues().maxCoeff())) {
    return Degenerate(DescribeUndetermined(eig, out.names));
  }
  out.covariance = d.asDiagonal() * eig.eigenvectors() *
                   eig.eigenvalues().cwiseInverse().asDiagonal() *
                   eig.eigenvectors().transpose() * d.asDiagonal();
  return out;
}

StatusOr<Uncertainty> ComputeCovariance(ceres::Problem* problem,
                                        CalibrationBlocks* blocks,
                                        int num_threads) {
  return CovarianceFromInformation(Information(problem, blocks, num_threads),
                                   blocks->Names());
}

Eigen::MatrixXd NumericJacobian(
    const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f,
    const Eigen::VectorXd& x, const Eigen::VectorXd& step) {
  Eigen::MatrixXd J;
  for (int k = 0; k < x.size(); ++k) {
    CHECK_GT(step[k], 0.0) << "parameter " << k;
    Eigen::VectorXd plus = x, minus = x;
    plus[k] += step[k];
    minus[k] -= step[k];
    const Eigen::VectorXd difference = (f(plus) - f(minus)) / (2.0 * step[k]);
    if (k == 0) J.resize(difference.size(), x.size());
    J.col(k) = difference;
  }
  return J;
}

Eigen::MatrixXd PropagateCovariance(
    const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f,
    const Eigen::VectorXd& mean, const Eigen::MatrixXd& covariance) {
  const Eigen::VectorXd step =
      1e-6 * mean.cwiseAbs().cwiseMax(Eigen::VectorXd::Ones(mean.size()));
  const Eigen::MatrixXd J = NumericJacobian(f, mean, step);
  return J * covariance * J.transpose();
}

Uncertainty SecondOrderUncertainty(const Uncertainty& first_order,
                                   const Calibration& calibration) {
  CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(calibration);
  CHECK(first_order.names == blocks.Names());
  const int n = blocks.NumFree();
  // d(K^-1 parameters) / d(K parameters), and the Hessians H_i (empty:
  // zero). With E_k the pattern of parameter k in its matrix,
  //   dM/dk = -M E_k M,   d^2 K / dm_a dm_b = K E_a K E_b K + K E_b K E_a K,
  // each read at an entry the parameter sits in (inversion keeps a form).
  Eigen::MatrixXd to_inverse = Eigen::MatrixXd::Identity(n, n);
  std::vector<Eigen::MatrixXd> hessian(n);
  const std::vector<double*> pointers = blocks.Pointers();
  const std::array<int, kNumBlocks> offsets = blocks.FreeOffsets();
  for (BlockIndex block : {kMagMatrix, kAccMatrix}) {
    const int offset = offsets[block];
    if (offset < 0) continue;  // held
    const MatrixForm form =
        block == kMagMatrix ? blocks.mag_form : blocks.acc_form;
    const int size = FreeEntries(form);
    std::vector<Eigen::Matrix3d> pattern(size, Eigen::Matrix3d::Zero());
    std::vector<std::pair<int, int>> entry(size, {-1, -1});
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        const int k = EntryParameter(form, r, c);
        if (k < 0) continue;
        pattern[k](r, c) = 1.0;
        if (entry[k].first < 0) entry[k] = {r, c};
      }
    }
    const Eigen::Matrix3d K = ExpandMatrix(form, pointers[block]);
    const Eigen::Matrix3d M = K.inverse();
    for (int k = 0; k < size; ++k) {
      const Eigen::Matrix3d dM = -M * pattern[k] * M;
      for (int a = 0; a < size; ++a) {
        to_inverse(offset + a, offset + k) =
            dM(entry[a].first, entry[a].second);
      }
    }
    for (int a = 0; a < size; ++a) {
      hessian[offset + a] = Eigen::MatrixXd::Zero(n, n);
    }
    for (int b = 0; b < size; ++b) {
      for (int c = 0; c < size; ++c) {
        const Eigen::Matrix3d d2K =
            K * pattern[b] * K * pattern[c] * K +
            K * pattern[c] * K * pattern[b] * K;
        for (int a = 0; a < size; ++a) {
          hessian[offset + a](offset + b, offset + c) =
              d2K(entry[a].first, entry[a].second);
        }
      }
    }
  }
  const Eigen::MatrixXd inverse_covariance =
      to_inverse * first_order.covariance * to_inverse.transpose();
  std::vector<Eigen::MatrixXd> h_c(n);  // H_i C_M
  Eigen::VectorXd t = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) {
    if (hessian[i].size() == 0) continue;
    h_c[i] = hessian[i] * inverse_covariance;
    t[i] = h_c[i].trace();
  }
  Uncertainty out = first_order;
  out.covariance += 0.25 * t * t.transpose();
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j <= i; ++j) {
      if (h_c[i].size() == 0 || h_c[j].size() == 0) continue;
      const double s = 0.5 * h_c[i].cwiseProduct(h_c[j].transpose()).sum();
      out.covariance(i, j) += s;
      if (j != i) out.covariance(j, i) += s;
    }
  }
  return out;
}

double CorrelationTime(const Eigen::VectorXd& row, double clip) {
  constexpr int kMaxLag = 200;
  Eigen::VectorXd r = row;
  for (double& x : r) {
    if (std::isfinite(x)) x = std::clamp(x, -clip, clip);
  }
  const double n = static_cast<double>(r.array().isFinite().count());
  if (n < 2) return 1.0;
  // The correlation at lag k times the share of the values that have a
  // partner k samples on: its weight in the variance of their sum.
  const auto weighted_rho = [&](int k) {
    double product = 0.0, square = 0.0;
    int pairs = 0;
    for (Eigen::Index i = 0; i + k < r.size(); ++i) {
      if (std::isfinite(r[i]) && std::isfinite(r[i + k])) {
        product += r[i] * r[i + k];
        square += 0.5 * (r[i] * r[i] + r[i + k] * r[i + k]);
        ++pairs;
      }
    }
    return square > 0 ? product / square * pairs / n : 0.0;
  };
  const double rho_1 = weighted_rho(1);
  const double rho_2 = weighted_rho(2);
  if (rho_1 + rho_2 < 3.0 * std::sqrt(2.0 / n)) return 1.0;
  double tau = 1.0 + 2.0 * rho_1;
  double pair = rho_2 + weighted_rho(3);
  for (int k = 4; pair > 0 && k + 1 < kMaxLag; k += 2) {
    tau += 2.0 * pair;
    pair = weighted_rho(k) + weighted_rho(k + 1);
  }
  return std::max(tau, 1.0);
}

}  // namespace fieldcal
