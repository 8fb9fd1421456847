#include "fieldcal/estimator/latent_information.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <string>

#include <ceres/jet.h>
#include <glog/logging.h>
#include <Eigen/QR>

#include "fieldcal/estimator/parallel.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/estimator/survey.h"

namespace fieldcal {
namespace {

constexpr int kTangent = 3;    // attitude perturbation delta
constexpr int kMaxFree = 22;   // free calibration parameters, full models
constexpr int kResiduals = 6;  // (r_m, r_a)
// Smallest ratio of the attitude Jacobian's R-factor diagonal under which
// the rotation about the field (then parallel to gravity) is undetermined.
constexpr double kAttitudeRankTolerance = 1e-8;
// Poses whose rows are buffered before one matrix product adds them to the
// information.
constexpr int kPosesPerFlush = 256;

// Rows (r_m, r_a); columns delta, then the free parameters.
using PoseJacobian = Eigen::Matrix<double, kResiduals, Eigen::Dynamic, 0,
                                   kResiduals, kTangent + kMaxFree>;
using FreeJacobian =
    Eigen::Matrix<double, kResiduals, Eigen::Dynamic, 0, kResiduals, kMaxFree>;

// Jacobian of one sample's latent residuals with respect to (delta, the free
// parameters in CalibrationBlocks order), at R = Exp(delta) R_i, delta = 0:
// the readings' costs (residuals/latent_attitude.h), their quaternion
// derivative taken along dq/ddelta = (delta / 2, 0) R_i. The readings do not
// enter the Jacobian, so they are taken as zero.
class LatentJacobian {
 public:
  LatentJacobian(const Calibration& calibration, double mag_noise,
                 double acc_noise) {
    CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(calibration);
    num_free_ = blocks.NumFree();
    CHECK_LE(num_free_, kMaxFree);
    const std::vector<int> sizes = blocks.Sizes();
    const std::array<int, kNumBlocks> offset = blocks.FreeOffsets();
    const std::vector<double*> pointers = blocks.Pointers();
    for (int s = 0; s < 2; ++s) {
      const bool magnetometer = s == 0;
      sensor_[s] = LatentSensorOf(
          blocks, magnetometer,
          magnetometer ? calibration.field_norm : calibration.gravity_norm,
          magnetometer ? mag_noise : acc_noise);
      for (BlockIndex b : LatentSensorParts(magnetometer)) {
        for (int k = 0; k < sizes[b]; ++k) {
          values_[s].push_back(pointers[b][k]);
          columns_[s].push_back(offset[b] < 0 ? -1 : kTangent + offset[b] + k);
        }
      }
    }
  }

  int num_free() const { return num_free_; }

  void Evaluate(const Eigen::Quaterniond& attitude, PoseJacobian* J) const {
    J->setZero(kResiduals, kTangent + num_free_);
    Eigen::Matrix<double, 4, kTangent> dq;
    for (int k = 0; k < kTangent; ++k) {
      Eigen::Quaterniond half_axis(0.0, 0.0, 0.0, 0.0);
      half_axis.vec()[k] = 0.5;
      dq.col(k) = (half_axis * attitude).coeffs();
    }
    for (int s = 0; s < 2; ++s) {
      const LatentReadingCost cost(&sensor_[s], Eigen::Vector3d::Zero());
      const int size = static_cast<int>(values_[s].size());
      double residual[3];
      Eigen::Matrix<double, 3, 4, Eigen::RowMajor> d_attitude;
      Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor, 3, 13> d_block(
          3, size);
      const double* parameters[] = {attitude.coeffs().data(),
                                    values_[s].data()};
      double* jacobians[] = {d_attitude.data(), d_block.data()};
      CHECK(cost.Evaluate(parameters, residual, jacobians));
      auto rows = J->middleRows<3>(3 * s);
      rows.leftCols<kTangent>() = d_attitude * dq;
      for (int k = 0; k < size; ++k) {
        if (columns_[s][k] >= 0) rows.col(columns_[s][k]) = d_block.col(k);
      }
    }
  }

 private:
  std::array<LatentSensor, 2> sensor_;          // mag, acc
  std::array<std::vector<double>, 2> values_;   // their parameter blocks
  std::array<std::vector<int>, 2> columns_;     // J's column of each, or -1
  int num_free_ = 0;
};

// The information of the poses in a range (ComputeLatentInformation).
class PoseInformation {
 public:
  PoseInformation(const Calibration& calibration,
                  const std::vector<Eigen::Quaterniond>& attitudes,
                  const PoseCounts& counts, double mag_noise, double acc_noise)
      : latent_(calibration, mag_noise, acc_noise),
        attitudes_(attitudes),
        counts_(counts),
        mag_noise_(mag_noise),
        acc_noise_(acc_noise),
        mag_inverse_(calibration.mag.K.inverse()),
        acc_inverse_(calibration.acc.K.inverse()),
        h_w_(WorldField(calibration)),
        g_w_(WorldGravity(calibration)) {}

  LatentInformation Zero() const {
    const int num_free = latent_.num_free();
    LatentInformation information;
    information.mag_reduced = Eigen::MatrixXd::Zero(num_free, num_free);
    information.acc_reduced = Eigen::MatrixXd::Zero(num_free, num_free);
    information.attitude_bias = Eigen::VectorXd::Zero(num_free);
    return information;
  }

  // The information of poses [begin, end) into *out (reduced left unset).
  Status Add(int begin, int end, LatentInformation* out) const {
    *out = Zero();
    const int num_free = latent_.num_free();
    Eigen::MatrixXd mag_rows(3 * kPosesPerFlush, num_free);
    Eigen::MatrixXd acc_rows(3 * kPosesPerFlush, num_free);
    int filled = 0;
    const auto flush = [&]() {
      const int rows = 3 * filled;
      out->mag_reduced.noalias() +=
          mag_rows.topRows(rows).transpose() * mag_rows.topRows(rows);
      out->acc_reduced.noalias() +=
          acc_rows.topRows(rows).transpose() * acc_rows.topRows(rows);
      filled = 0;
    };
    PoseJacobian J;
    for (int p = begin; p < end; ++p) {
      const int n_m = counts_.mag[p], n_a = counts_.acc[p];
      if (n_m == 0 && n_a == 0) continue;
      if (!attitudes_[p].coeffs().allFinite()) {
        return InvalidInput("attitude " + std::to_string(p) +
                            " is not finite");
      }
      // The readings at one attitude all have the same Jacobian (the
      // readings do not enter it): n of them weigh sqrt(n) times one.
      latent_.Evaluate(attitudes_[p], &J);
      J.topRows<3>() *= std::sqrt(static_cast<double>(n_m));
      J.bottomRows<3>() *= std::sqrt(static_cast<double>(n_a));
      Eigen::ColPivHouseholderQR<Eigen::Matrix<double, kResiduals, kTangent>>
          qr(J.leftCols<kTangent>());
      qr.setThreshold(kAttitudeRankTolerance);
      const int rank = n_m > 0 && n_a > 0 ? kTangent : kTangent - 1;
      if (qr.rank() < rank) {
        return Degenerate("attitude " + std::to_string(p) +
                          " is not determined: the field is parallel to "
                          "gravity, so the rotation about it is unobservable");
      }
      // Orthonormal basis of the determined attitude directions' columns.
      const Eigen::Matrix<double, kResiduals, Eigen::Dynamic, 0, kResiduals,
                          kTangent>
          Q = (qr.householderQ() *
               Eigen::Matrix<double, kResiduals, kTangent>::Identity())
                  .leftCols(rank);
      const FreeJacobian J_c = J.rightCols(num_free);
      // The calibration Jacobian with the attitude eliminated:
      // (1 - Q Q^T) J_c.
      const FreeJacobian E = J_c - Q * (Q.transpose() * J_c);
      // The second-order bias of eliminating the attitude (see
      // latent_information.h): S = E[delta delta^T] = (J_q^T J_q)^+, whose
      // null direction, for a pose seen by one sensor, is that sensor's world
      // vector n;
      // q = the residuals' curvature in delta contracted with S, where
      // Exp(-delta) w = w - delta x w + (delta (delta . w) - w |delta|^2) / 2.
      const Eigen::Matrix3d JqTJq =
          J.leftCols<kTangent>().transpose() * J.leftCols<kTangent>();
      Eigen::Matrix3d S;
      if (rank == kTangent) {
        S = JqTJq.inverse();
      } else {
        const Eigen::Vector3d n = (n_m > 0 ? h_w_ : g_w_).normalized();
        S = (JqTJq + n * n.transpose()).inverse() - n * n.transpose();
      }
      const Eigen::Matrix3d R_t = attitudes_[p].toRotationMatrix().transpose();
      Eigen::Matrix<double, kResiduals, 1> q;
      q.head<3>() = std::sqrt(double(n_m)) / mag_noise_ * mag_inverse_ * R_t *
                    (S * h_w_ - S.trace() * h_w_);
      q.tail<3>() = std::sqrt(double(n_a)) / acc_noise_ * acc_inverse_ * R_t *
                    (S * g_w_ - S.trace() * g_w_);
      out->attitude_bias.noalias() += 0.5 * E.transpose() * q;
      mag_rows.middleRows<3>(3 * filled) = E.topRows<3>();
      acc_rows.middleRows<3>(3 * filled) = E.bottomRows<3>();
      // The pose's determined attitude parameters, split by the rows'
      // leverage.
      out->mag_attitude_share += Q.topRows<3>().squaredNorm();
      out->acc_attitude_share += Q.bottomRows<3>().squaredNorm();
      if (++filled == kPosesPerFlush) flush();
    }
    flush();
    return Status::Ok();
  }

 private:
  const LatentJacobian latent_;
  const std::vector<Eigen::Quaterniond>& attitudes_;
  const PoseCounts& counts_;
  const double mag_noise_;
  const double acc_noise_;
  const Eigen::Matrix3d mag_inverse_;
  const Eigen::Matrix3d acc_inverse_;
  const Eigen::Vector3d h_w_;
  const Eigen::Vector3d g_w_;
};

Status CheckModel(const Calibration& calibration, double mag_noise,
                  double acc_noise) {
  if (!(mag_noise > 0.0) || !(acc_noise > 0.0) || !std::isfinite(mag_noise) ||
      !std::isfinite(acc_noise)) {
    return InvalidInput("the noise levels must be positive and finite");
  }
  if (!HasInvertibleMatrices(calibration)) {
    return InvalidInput("the calibration has a singular matrix");
  }
  return Status::Ok();
}

// Adds to *information the global columns' information with the local
// columns' eliminated, (1 - P_local) global; Degenerate when the local
// columns are not of full rank.
Status EliminateLocal(const Eigen::MatrixXd& local,
                      const Eigen::MatrixXd& global,
                      Eigen::MatrixXd* information) {
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(local);
  qr.setThreshold(kAttitudeRankTolerance);
  if (qr.rank() < local.cols()) {
    return Degenerate("the shots' attitudes are not determined");
  }
  const Eigen::MatrixXd Q =
      qr.householderQ() * Eigen::MatrixXd::Identity(local.rows(), local.cols());
  const Eigen::MatrixXd E = global - Q * (Q.transpose() * global);
  information->noalias() += E.transpose() * E;
  return Status::Ok();
}

}  // namespace

StatusOr<Eigen::MatrixXd> ComputeSurveyInformation(
    const Calibration& calibration,
    const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<int>& group, const Eigen::Vector3d& named_axis,
    const Eigen::Vector2d& tilt, double mag_noise, double acc_noise) {
  CHECK_EQ(group.size(), attitudes.size());
  if (Status s = CheckModel(calibration, mag_noise, acc_noise); !s.ok()) {
    return s;
  }
  using Jet2 = ceres::Jet<double, 2>;
  const Jet2 t[2] = {Jet2(tilt[0], 0), Jet2(tilt[1], 1)};
  const Eigen::Matrix<Jet2, 3, 1> p_jet = TiltedAxis<Jet2>(named_axis, t);
  Eigen::Vector3d p;
  Eigen::Matrix<double, 3, 2> B;
  for (int k = 0; k < 3; ++k) {
    p[k] = p_jet[k].a;
    B.row(k) = p_jet[k].v.transpose();
  }
  const LatentJacobian latent(calibration, mag_noise, acc_noise);
  const int num_free = latent.num_free();
  Eigen::MatrixXd information =
      Eigen::MatrixXd::Zero(num_free + 2, num_free + 2);
  int num_groups = 0;
  for (int g : group) num_groups = std::max(num_groups, g + 1);
  const std::vector<std::vector<int>> members =
      GroupMembers(group, num_groups, {});
  // The tilt's information were the attitudes known, to judge whether
  // eliminating them leaves any.
  Eigen::Matrix2d tilt_known = Eigen::Matrix2d::Zero();
  PoseJacobian J;
  for (size_t i = 0; i < attitudes.size(); ++i) {
    if (group[i] >= 0) continue;
    latent.Evaluate(attitudes[i], &J);
    Eigen::MatrixXd global = Eigen::MatrixXd::Zero(kResiduals, num_free + 2);
    global.leftCols(num_free) = J.rightCols(num_free);
    if (Status s = EliminateLocal(J.leftCols<kTangent>(), global, &information);
        !s.ok()) {
      return s;
    }
  }
  for (const std::vector<int>& shots : members) {
    const int n = static_cast<int>(shots.size());
    if (n == 0) continue;
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    for (int i : shots) d += attitudes[i] * p;
    d.normalize();
    Eigen::Vector3d u1, u2;
    TiltBasis(d, &u1, &u2);
    Eigen::Matrix<double, 3, 2> T;
    T << u1, u2;
    Eigen::MatrixXd local = Eigen::MatrixXd::Zero(kResiduals * n, 2 + n);
    Eigen::MatrixXd global =
        Eigen::MatrixXd::Zero(kResiduals * n, num_free + 2);
    for (int k = 0; k < n; ++k) {
      const Eigen::Matrix3d R = attitudes[shots[k]].toRotationMatrix();
      const Eigen::Vector3d w = R * p;
      latent.Evaluate(attitudes[shots[k]], &J);
      const auto J_q = J.leftCols<kTangent>();
      local.block(kResiduals * k, 0, kResiduals, 2) = J_q * CrossMatrix(w) * T;
      local.block(kResiduals * k, 2 + k, kResiduals, 1) = J_q * w;
      global.block(kResiduals * k, 0, kResiduals, num_free) =
          J.rightCols(num_free);
      global.block(kResiduals * k, num_free, kResiduals, 2) =
          -J_q * CrossMatrix(w) * R * B;
    }
    tilt_known += global.rightCols<2>().transpose() * global.rightCols<2>();
    if (Status s = EliminateLocal(local, global, &information); !s.ok()) {
      return s;
    }
  }
  const Eigen::Matrix2d tilt_left = information.bottomRightCorner<2, 2>();
  if (!(tilt_left.determinant() >
        kAttitudeRankTolerance * tilt_known.determinant())) {
    return Degenerate(
        "the groups do not determine the pointing axis (pointing_tilt_1, "
        "pointing_tilt_2): their shots are not rolled about it");
  }
  return information;
}

std::vector<BlockIndex> LatentSensorParts(bool magnetometer) {
  if (magnetometer) return {kMagMatrix, kMagBias, kAngle};
  return {kAccMatrix, kAccBias};
}

LatentSensor LatentSensorOf(const CalibrationBlocks& blocks, bool magnetometer,
                            double norm, double sigma) {
  const MatrixForm form = magnetometer ? blocks.mag_form : blocks.acc_form;
  LatentSensor sensor;
  for (int e = 0; e < 9; ++e) {
    sensor.layout[e] = EntryParameter(form, e / 3, e % 3);
  }
  sensor.matrix_entries = FreeEntries(form);
  sensor.with_angle = magnetometer;
  sensor.norm = norm;
  sensor.sigma = sigma;
  return sensor;
}

PoseCounts CountReadings(int num_attitudes, const std::vector<int>& of_sample,
                         const std::vector<bool>& mag_used,
                         const std::vector<bool>& acc_used) {
  PoseCounts counts;
  counts.mag.assign(num_attitudes, 0);
  counts.acc.assign(num_attitudes, 0);
  for (size_t i = 0; i < of_sample.size(); ++i) {
    counts.mag[of_sample[i]] += mag_used[i];
    counts.acc[of_sample[i]] += acc_used[i];
  }
  return counts;
}

StatusOr<PoseCounts> CountPoses(int num_attitudes,
                                const std::vector<int>* pose) {
  std::vector<int> of_sample(num_attitudes);
  if (pose == nullptr) {
    std::iota(of_sample.begin(), of_sample.end(), 0);
  } else {
    for (int p : *pose) {
      if (p < 0 || p >= num_attitudes) {
        return InvalidInput("pose index " + std::to_string(p) +
                            " outside the " + std::to_string(num_attitudes) +
                            " attitudes");
      }
    }
    of_sample = *pose;
  }
  const std::vector<bool> all(of_sample.size(), true);
  return CountReadings(num_attitudes, of_sample, all, all);
}

StatusOr<LatentInformation> ComputeLatentInformation(
    const Calibration& calibration,
    const std::vector<Eigen::Quaterniond>& attitudes, const PoseCounts& counts,
    double mag_noise, double acc_noise, int num_threads) {
  if (Status s = CheckModel(calibration, mag_noise, acc_noise); !s.ok()) {
    return s;
  }
  const int num_poses = static_cast<int>(attitudes.size());
  CHECK_EQ(counts.mag.size(), attitudes.size());
  CHECK_EQ(counts.acc.size(), attitudes.size());
  const PoseInformation poses(calibration, attitudes, counts, mag_noise,
                              acc_noise);
  // Chunks added up in their order: the same sums on any number of threads.
  const int chunks = NumChunks(num_poses);
  std::vector<LatentInformation> partial(chunks);
  std::vector<Status> status(chunks);
  ParallelForChunks(num_poses, num_threads, [&](int c, int begin, int end) {
    status[c] = poses.Add(begin, end, &partial[c]);
  });
  LatentInformation information = poses.Zero();
  for (int c = 0; c < chunks; ++c) {
    if (!status[c].ok()) return status[c];
    information.mag_reduced += partial[c].mag_reduced;
    information.acc_reduced += partial[c].acc_reduced;
    information.attitude_bias += partial[c].attitude_bias;
    information.mag_attitude_share += partial[c].mag_attitude_share;
    information.acc_attitude_share += partial[c].acc_attitude_share;
  }
  information.reduced = information.mag_reduced + information.acc_reduced;
  return information;
}

StatusOr<Uncertainty> InvertInformation(const Eigen::MatrixXd& information,
                                        const Calibration& calibration) {
  CalibrationBlocks blocks = CalibrationBlocks::FromCalibration(calibration);
  CHECK_EQ(information.rows(), blocks.NumFree());
  CHECK_EQ(information.cols(), blocks.NumFree());
  return CovarianceFromInformation(information, blocks.Names());
}

}  // namespace fieldcal
