#include "fieldcal/estimator/robust.h"

#include <algorithm>
#include <cmath>

namespace fieldcal {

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

double Median(Eigen::VectorXd v) {
  const Eigen::Index n = v.size();
  if (n == 0) return NAN;
  std::nth_element(v.data(), v.data() + n / 2, v.data() + n);
  return v[n / 2];
}

double MadSigma(Eigen::VectorXd r) {
  if (r.size() == 0) return 0.0;
  return kMadToSigma * Median(r.cwiseAbs());
}

}  // namespace fieldcal
