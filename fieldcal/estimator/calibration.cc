#include "fieldcal/estimator/calibration.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <glog/logging.h>

namespace fieldcal {

double AngleRad(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(
      std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0));
}

Eigen::VectorXd ColumnAnglesRad(const Samples3& a, const Samples3& b) {
  CHECK_EQ(a.cols(), b.cols());
  Eigen::VectorXd angles(a.cols());
  for (Eigen::Index i = 0; i < a.cols(); ++i) {
    angles[i] = AngleRad(a.col(i), b.col(i));
  }
  return angles;
}

const char* GaugeName(Gauge gauge) {
  switch (gauge) {
    case Gauge::kMagUpper:
      return "mag_upper";
    case Gauge::kAccUpper:
      return "acc_upper";
    case Gauge::kMagSymmetric:
      return "mag_symmetric";
    case Gauge::kMagFrame:
      return "mag_frame";
    case Gauge::kAccFrame:
      return "acc_frame";
  }
  return "unknown";
}

bool ParseGauge(const std::string& name, Gauge* gauge) {
  for (Gauge g : {Gauge::kMagUpper, Gauge::kAccUpper, Gauge::kMagSymmetric,
                  Gauge::kMagFrame, Gauge::kAccFrame}) {
    if (name == GaugeName(g)) {
      *gauge = g;
      return true;
    }
  }
  return false;
}

const char* SensorModelName(SensorModel model) {
  switch (model) {
    case SensorModel::kFull:
      return "full";
    case SensorModel::kSymmetric:
      return "symmetric";
    case SensorModel::kDiagonal:
      return "diagonal";
    case SensorModel::kSphere:
      return "sphere";
    case SensorModel::kBias:
      return "bias";
    case SensorModel::kFixed:
      return "fixed";
  }
  return "unknown";
}

bool ParseSensorModel(const std::string& name, SensorModel* model) {
  for (SensorModel m : {SensorModel::kFull, SensorModel::kSymmetric,
                        SensorModel::kDiagonal, SensorModel::kSphere,
                        SensorModel::kBias, SensorModel::kFixed}) {
    if (name == SensorModelName(m)) {
      *model = m;
      return true;
    }
  }
  return false;
}

bool HasInvertibleMatrices(const Calibration& calibration) {
  for (const Eigen::Matrix3d* K : {&calibration.mag.K, &calibration.acc.K}) {
    if (!K->allFinite() || K->determinant() == 0.0) return false;
  }
  return true;
}

Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU |
                                               Eigen::ComputeFullV);
  return svd.matrixU() * svd.matrixV().transpose();
}

double Calibration::DipRad() const { return angle_rad - M_PI / 2.0; }

namespace {

// Upper-triangular U with positive diagonal and U^T U = K^T K (Cholesky).
Eigen::Matrix3d UpperFactor(const Eigen::Matrix3d& K) {
  Eigen::LLT<Eigen::Matrix3d> llt(K.transpose() * K);
  CHECK(llt.info() == Eigen::Success) << "singular calibration matrix";
  return llt.matrixU();
}

// Symmetric positive definite S with S^2 = K^T K.
Eigen::Matrix3d SymmetricFactor(const Eigen::Matrix3d& K) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(K.transpose() * K);
  CHECK(eig.eigenvalues().minCoeff() > 0.0) << "singular calibration matrix";
  return eig.eigenvectors() * eig.eigenvalues().cwiseSqrt().asDiagonal() *
         eig.eigenvectors().transpose();
}

}  // namespace

Eigen::Matrix3d GaugeRotation(const Calibration& calibration, Gauge gauge) {
  const Eigen::Matrix3d& K =
      gauge == Gauge::kAccUpper ? calibration.acc.K : calibration.mag.K;
  // R K = F  with F the gauge's form, so R = F K^-1 (orthogonal because
  // F^T F = K^T K).
  const Eigen::Matrix3d F =
      gauge == Gauge::kMagSymmetric ? SymmetricFactor(K) : UpperFactor(K);
  return F * K.inverse();
}

Calibration ToGauge(const Calibration& calibration, Gauge gauge) {
  CHECK(gauge != Gauge::kMagFrame && gauge != Gauge::kAccFrame)
      << "frame gauges come from a sensor model, not from a rotation";
  const Eigen::Matrix3d R = GaugeRotation(calibration, gauge);
  Calibration out = calibration;
  out.mag.K = R * calibration.mag.K;
  out.acc.K = R * calibration.acc.K;
  out.gauge = gauge;
  out.mag_model = out.acc_model = SensorModel::kFull;
  return out;
}

}  // namespace fieldcal
