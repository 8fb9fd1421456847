// Covariance of the free calibration parameters of a solved problem.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <ceres/ceres.h>
#include <Eigen/Core>

#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

struct Uncertainty {
  std::vector<std::string> names;  ///< as CalibrationBlocks::Names()
  Eigen::MatrixXd covariance;
  Eigen::VectorXd Stddev() const { return covariance.diagonal().cwiseSqrt(); }
};

/// Covariance of the five calibration blocks of a problem whose residuals are
/// normalised to unit variance: the inverse of the 22 x 22 information J^T J
/// at the solution, accumulated residual block by residual block on
/// num_threads threads (the robust loss must be inside the costs, as in
/// joint_cost.h). Equal to ceres::Covariance's result (tested) at a fraction
/// of its time. When the data cannot determine some parameter, returns Degenerate
/// naming the parameters of the undetermined directions and the motion that
/// would determine them.
StatusOr<Uncertainty> ComputeCovariance(ceres::Problem* problem,
                                        CalibrationBlocks* blocks,
                                        int num_threads);

/// The information J^T J over the free blocks of such a problem, in the
/// blocks' parameter order (ComputeCovariance inverts it), with the
/// `nuisance` blocks (further parameter blocks estimated with the
/// calibration: a survey's pointing axis) eliminated: H_cc - H_cn H_nn^-1 H_nc, the information
/// of the calibration with them estimated too (`nuisance_information`, when
/// not null, receives H_nn - H_nc H_cc^-1 H_cn, theirs). NaN where the
/// nuisance blocks are undetermined.
Eigen::MatrixXd Information(ceres::Problem* problem, CalibrationBlocks* blocks,
                            int num_threads,
                            const std::vector<double*>& nuisance = {},
                            Eigen::MatrixXd* nuisance_information = nullptr);

/// The covariance of an estimate weighted with the information H whose
/// inverse is `weighted`, when its residuals' actual information is
/// `actual` (the residuals rescaled by their measured spread): the sandwich
/// H^-1 actual H^-1, which is `weighted` when the noise model holds.
Uncertainty SandwichCovariance(const Uncertainty& weighted,
                               const Eigen::MatrixXd& actual);

/// The inverse of an information matrix over the named parameters, or
/// Degenerate naming the parameters of its undetermined directions.
StatusOr<Uncertainty> CovarianceFromInformation(
    const Eigen::MatrixXd& information, std::vector<std::string> names);

/// d f / d x at x by central differences, step[k] > 0 for x[k].
Eigen::MatrixXd NumericJacobian(
    const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f,
    const Eigen::VectorXd& x, const Eigen::VectorXd& step);

/// Covariance of y = f(x) for x ~ (mean, covariance): J C J^T with J by
/// central differences (f smooth; step relative to |x|).
Eigen::MatrixXd PropagateCovariance(
    const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f,
    const Eigen::VectorXd& mean, const Eigen::MatrixXd& covariance);

/// The uncertainty of a calibration's free parameters (in its gauge's
/// form) carried to second order. `first_order` (C, the inverse
/// information) is moved to first order into the parameters with each
/// matrix K replaced by M = K^-1 (same form), where the sensor model
/// u = M v + b is linear and the estimate's error nearly Gaussian
/// (covariance C_M there), and carried back to K's to second order:
/// C + t t^T / 4 + S / 2, with H_i the Hessian of K's parameter i in M's,
/// t_i = tr(H_i C_M) (t / 2 is K's bias) and S_ij = tr(H_i C_M H_j C_M).
/// The result is the second moment of the error about the truth. Where a
/// direction is weakly determined, K's error is curved and C alone, too
/// narrow across the curve, gave a NEES of 10 per dof at 20 degrees of tilt
/// (benchmarks/RESULTS.md, item 2).
Uncertainty SecondOrderUncertainty(const Uncertainty& first_order,
                                   const Calibration& calibration);

/// How many residuals of `row` (in sample order; NaN: not used), each
/// clipped to +-clip, count as one independent residual: the factor by
/// which their correlation from sample to sample multiplies the variance of
/// their sum, 1 + 2 sum_k w_k rho_k, rho_k the correlation of used
/// residuals k samples apart and w_k the share of used residuals with a
/// used partner k samples on. Summed over pairs of lags while the pair is
/// positive (Geyer's initial positive sequence), up to lag 200. 1 where
/// rho_1 + rho_2 is within three standard errors of 0: independent
/// residuals, as in every simulation with independent attitudes. Residuals
/// that follow a motion changing slowly from sample to sample (a hand's
/// acceleration) give more than 1, and a covariance computed as if they
/// were independent is then too small by about that factor (docs/DESIGN.md
/// §3, "Misfit").
double CorrelationTime(const Eigen::VectorXd& row, double clip);

}  // namespace fieldcal
