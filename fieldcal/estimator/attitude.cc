#include "fieldcal/estimator/attitude.h"

#include <glog/logging.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace fieldcal {

bool Triad(const Eigen::Vector3d& specific_force, const Eigen::Vector3d& field,
           Eigen::Matrix3d* attitude) {
  if (specific_force.norm() == 0.0) return false;
  const Eigen::Vector3d z = specific_force.normalized();
  const Eigen::Vector3d horizontal = field - field.dot(z) * z;
  if (!(horizontal.norm() > 1e-9 * field.norm())) return false;
  const Eigen::Vector3d x = horizontal.normalized();
  attitude->row(0) = x.transpose();
  attitude->row(1) = z.cross(x).transpose();
  attitude->row(2) = z.transpose();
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
  return std::acos(c) * 180.0 / M_PI;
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
