#include "fieldcal/estimator/robust.h"

#include <algorithm>

namespace fieldcal {
namespace {

// Consistency factor of the median absolute deviation for a Gaussian.
constexpr double kMadToSigma = 1.482602218505602;

}  // namespace

const char* LossName(LossType loss) {
  switch (loss) {
    case LossType::kNone:
      return "none";
    case LossType::kHuber:
      return "huber";
    case LossType::kCauchy:
      return "cauchy";
    case LossType::kSoftL1:
      return "soft_l1";
    case LossType::kArctan:
      return "arctan";
  }
  return "unknown";
}

bool ParseLoss(const std::string& name, LossType* loss) {
  for (LossType l : {LossType::kNone, LossType::kHuber, LossType::kCauchy,
                     LossType::kSoftL1, LossType::kArctan}) {
    if (name == LossName(l)) {
      *loss = l;
      return true;
    }
  }
  return false;
}

std::unique_ptr<ceres::LossFunction> MakeLoss(LossType type, double scale) {
  switch (type) {
    case LossType::kNone:
      return nullptr;
    case LossType::kHuber:
      return std::make_unique<ceres::HuberLoss>(scale);
    case LossType::kCauchy:
      return std::make_unique<ceres::CauchyLoss>(scale);
    case LossType::kSoftL1:
      return std::make_unique<ceres::SoftLOneLoss>(scale);
    case LossType::kArctan:
      return std::make_unique<ceres::ArctanLoss>(scale);
  }
  return nullptr;
}

double MadSigma(Eigen::VectorXd r) {
  const int n = static_cast<int>(r.size());
  if (n == 0) return 0.0;
  r = r.cwiseAbs();
  std::nth_element(r.data(), r.data() + n / 2, r.data() + n);
  return kMadToSigma * r[n / 2];
}

}  // namespace fieldcal
