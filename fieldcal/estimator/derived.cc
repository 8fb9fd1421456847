#include "fieldcal/estimator/derived.h"

#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "fieldcal/estimator/parameters.h"

namespace fieldcal {
namespace {


void AppendSensor(const std::string& prefix, const Eigen::Matrix3d& K,
                  std::vector<std::string>* names, std::vector<double>* values) {
  const Eigen::Matrix3d S = K.inverse();
  const char* axis = "xyz";
  for (int i = 0; i < 3; ++i) {
    names->push_back(prefix + ".scale_" + axis[i]);
    values->push_back(S.row(i).norm());
  }
  const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  for (const auto& p : pairs) {
    const double cosine =
        S.row(p[0]).normalized().dot(S.row(p[1]).normalized());
    names->push_back(prefix + ".non_orthogonality_" + axis[p[0]] + axis[p[1]] +
                     "_deg");
    values->push_back(90.0 - std::acos(cosine) * kRadToDeg);
  }
}

void Evaluate(const Calibration& c, std::vector<std::string>* names,
              std::vector<double>* values) {
  names->push_back("angle_deg");
  values->push_back(c.angle_rad * kRadToDeg);
  names->push_back("dip_deg");
  values->push_back(c.DipRad() * kRadToDeg);
  AppendSensor("mag", c.mag.K, names, values);
  AppendSensor("acc", c.acc.K, names, values);
  const Eigen::AngleAxisd misalignment(NearestRotation(c.mag.K).transpose() *
                                       NearestRotation(c.acc.K));
  const Eigen::Vector3d rotation =
      misalignment.angle() * misalignment.axis() * kRadToDeg;
  const char* axis = "xyz";
  for (int i = 0; i < 3; ++i) {
    names->push_back(std::string("misalignment_") + axis[i] + "_deg");
    values->push_back(rotation[i]);
  }
}

}  // namespace

std::vector<DerivedQuantity> DeriveQuantities(const Calibration& calibration,
                                              const Uncertainty* uncertainty) {
  std::vector<std::string> names;
  std::vector<double> values;
  Evaluate(calibration, &names, &values);
  Eigen::VectorXd stddev = Eigen::VectorXd::Constant(
      values.size(), std::numeric_limits<double>::quiet_NaN());
  if (uncertainty != nullptr && uncertainty->covariance.size() > 0) {
    CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(calibration);
    const auto f = [&](const Eigen::VectorXd& x) {
      blocks.Unpack(x);
      std::vector<std::string> unused;
      std::vector<double> y;
      Evaluate(blocks.ToCalibration(calibration), &unused, &y);
      return Eigen::VectorXd(Eigen::Map<Eigen::VectorXd>(y.data(), y.size()));
    };
    stddev = PropagateCovariance(f, blocks.Pack(), uncertainty->covariance)
                 .diagonal()
                 .cwiseSqrt();
  }
  std::vector<DerivedQuantity> out;
  for (size_t i = 0; i < values.size(); ++i) {
    out.push_back({names[i], values[i], stddev[i]});
  }
  return out;
}

}  // namespace fieldcal
