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

/// sigma of zero-mean Gaussian residuals from their median absolute value.
double MadSigma(Eigen::VectorXd residuals);

}  // namespace fieldcal
