// Attitude from one pair of calibrated readings (TRIAD) and the constant
// rotations that relate it to a reference attitude, for evaluating a
// calibration against motion capture.
//
// TRIAD: with the calibrated specific force a (up, at rest) and field m in
// the sensor frame, the world axes are z = unit(a), x = unit(m - (m.z) z)
// (magnetic north, horizontal), y = z x x; R = [x y z]^T maps sensor vectors
// to that world.
//
// A reference R_ref (sensor-as-defined-by-the-reference -> reference world)
// relates to TRIAD by two constant rotations: the calibration's frame (its
// gauge) against the reference body frame, and magnetic north-up against the
// reference world:  R_ref_i = W R_triad_i C.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace fieldcal {

/// The TRIAD frame of two vectors, its axes as columns: t1 along `primary`,
/// t2 along primary x secondary (any unit vector orthogonal to t1 when they
/// are parallel), t3 = t1 x t2. For any frame, R = F_world F_sensor^T (the
/// frames of the same two vectors in the world and in the sensor) maps
/// sensor vectors to that world.
Eigen::Matrix3d TriadFrame(const Eigen::Vector3d& primary,
                           const Eigen::Vector3d& secondary);

/// TRIAD attitude (sensor -> north-up world: TriadFrame of the specific
/// force and field in the world z up, x north against theirs in the sensor);
/// false when a or m is zero or they are parallel.
bool Triad(const Eigen::Vector3d& specific_force, const Eigen::Vector3d& field,
           Eigen::Matrix3d* attitude);

/// The rotation nearest to M, det +1 even when det M <= 0 (the Procrustes
/// solution; calibration.h's NearestRotation needs det M > 0, which a sum of
/// badly disagreeing rotations need not have).
Eigen::Matrix3d NearestProperRotation(const Eigen::Matrix3d& M);

/// Rotation angle of R, degrees.
double RotationAngleDeg(const Eigen::Matrix3d& R);

struct FrameAlignment {
  Eigen::Matrix3d world = Eigen::Matrix3d::Identity();  ///< W
  Eigen::Matrix3d body = Eigen::Matrix3d::Identity();   ///< C
  std::vector<double> error_deg;  ///< per pair: angle of R_ref^T W R C
};

/// W and C minimising sum |R_ref_i - W R_i C|^2 (alternating Procrustes,
/// `iterations` rounds), and the residual attitude errors. Needs at least
/// one pair; sizes equal (CHECK).
FrameAlignment AlignFrames(const std::vector<Eigen::Matrix3d>& reference,
                           const std::vector<Eigen::Matrix3d>& estimate,
                           int iterations = 100);

}  // namespace fieldcal
