// Robust losses and robust scale, shared by the estimators.
#pragma once

#include <memory>
#include <string>

#include <ceres/loss_function.h>
#include <Eigen/Core>

namespace fieldcal {

enum class LossType { kNone, kHuber, kCauchy, kSoftL1, kArctan };
const char* LossName(LossType loss);
/// "none", "huber", "cauchy", "soft_l1", "arctan"; false if unknown.
bool ParseLoss(const std::string& name, LossType* loss);

/// The Ceres loss with `scale` in units of the residual (null for kNone).
std::unique_ptr<ceres::LossFunction> MakeLoss(LossType type, double scale);

/// Consistency factor of the median absolute deviation for a Gaussian.
constexpr double kMadToSigma = 1.482602218505602;

/// The median of `values`: the element of rank n / 2 (the upper one of the
/// two middle elements for an even count); NaN when there are none.
double Median(Eigen::VectorXd values);

/// sigma of zero-mean Gaussian residuals from their median absolute value
/// (0 when there are none).
double MadSigma(Eigen::VectorXd residuals);

}  // namespace fieldcal
