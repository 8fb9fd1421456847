#include "fieldcal/estimator/attitude.h"

#include <glog/logging.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "fieldcal/estimator/calibration.h"

namespace fieldcal {

Eigen::Matrix3d TriadFrame(const Eigen::Vector3d& primary,
                           const Eigen::Vector3d& secondary) {
  Eigen::Matrix3d frame;
  frame.col(0) = primary.normalized();
  const Eigen::Vector3d normal = primary.cross(secondary);
  frame.col(1) = normal.norm() > 0 ? Eigen::Vector3d(normal.normalized())
                                   : frame.col(0).unitOrthogonal();
  frame.col(2) = frame.col(0).cross(frame.col(1));
  return frame;
}

bool Triad(const Eigen::Vector3d& specific_force, const Eigen::Vector3d& field,
           Eigen::Matrix3d* attitude) {
  if (specific_force.norm() == 0.0) return false;
  const Eigen::Vector3d z = specific_force.normalized();
  const Eigen::Vector3d horizontal = field - field.dot(z) * z;
  if (!(horizontal.norm() > 1e-9 * field.norm())) return false;
  // The north-up world: specific force along +z, the field in the x-z plane
  // towards +x.
  static const Eigen::Matrix3d kNorthUp =
      TriadFrame(Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitX());
  *attitude = kNorthUp * TriadFrame(specific_force, field).transpose();
  return true;
}

Eigen::Matrix3d NearestProperRotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) =
      (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

double RotationAngleDeg(const Eigen::Matrix3d& R) {
  const double c = std::clamp(0.5 * (R.trace() - 1.0), -1.0, 1.0);
  return std::acos(c) * kRadToDeg;
}

FrameAlignment AlignFrames(const std::vector<Eigen::Matrix3d>& reference,
                           const std::vector<Eigen::Matrix3d>& estimate,
                           int iterations) {
  CHECK_EQ(reference.size(), estimate.size());
  CHECK(!reference.empty());
  FrameAlignment a;
  for (int round = 0; round < iterations; ++round) {
    Eigen::Matrix3d world_sum = Eigen::Matrix3d::Zero();
    for (size_t i = 0; i < reference.size(); ++i) {
      world_sum += reference[i] * a.body.transpose() * estimate[i].transpose();
    }
    a.world = NearestProperRotation(world_sum);
    Eigen::Matrix3d body_sum = Eigen::Matrix3d::Zero();
    for (size_t i = 0; i < reference.size(); ++i) {
      body_sum += estimate[i].transpose() * a.world.transpose() * reference[i];
    }
    a.body = NearestProperRotation(body_sum);
  }
  for (size_t i = 0; i < reference.size(); ++i) {
    a.error_deg.push_back(RotationAngleDeg(reference[i].transpose() * a.world *
                                           estimate[i] * a.body));
  }
  return a;
}

}  // namespace fieldcal
