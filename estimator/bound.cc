#include "estimator/bound.h"

#include <array>
#include <cmath>
#include <numeric>
#include <string>

#include <ceres/ceres.h>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "estimator/parameters.h"
#include "estimator/simulate.h"
#include "residuals/latent_attitude.h"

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

// Derivative slots of each sensor's Jets: delta, then the sensor's own free
// blocks (matrix in its form, bias, and for the magnetometer the angle).
constexpr int kMagWidth = kTangent + 9 + 3 + 1;
constexpr int kAccWidth = kTangent + 9 + 3;
using MagJet = ceres::Jet<double, kMagWidth>;
using AccJet = ceres::Jet<double, kAccWidth>;

// Rows (r_m, r_a); columns delta, then the free parameters.
using PoseJacobian = Eigen::Matrix<double, kResiduals, Eigen::Dynamic, 0,
                                   kResiduals, kTangent + kMaxFree>;
using FreeJacobian =
    Eigen::Matrix<double, kResiduals, Eigen::Dynamic, 0, kResiduals, kMaxFree>;
// (derivative slot of a sensor's Jets, column of the pose Jacobian).
using SlotColumns = std::vector<std::pair<int, int>>;

// Jets of one block: a held block as constants, a free one in consecutive
// slots from *slot, recorded against its columns from `column`.
template <typename JetT>
void SeedBlock(const double* values, int size, bool held, int column, int* slot,
               SlotColumns* columns, JetT* jets) {
  for (int k = 0; k < size; ++k) {
    if (held) {
      jets[k] = JetT(values[k]);
      continue;
    }
    jets[k] = JetT(values[k], *slot);
    columns->emplace_back((*slot)++, column + k);
  }
}

// R = Exp(delta) R_i to first order, R_i + (delta / 2, 0) R_i, as Jets with
// delta in slots 0-2: all a Jacobian at delta = 0 needs.
template <typename JetT>
std::array<JetT, 4> PerturbedAttitude(const Eigen::Quaterniond& attitude) {
  std::array<JetT, 4> q;
  for (int c = 0; c < 4; ++c) q[c] = JetT(attitude.coeffs()[c]);
  for (int k = 0; k < kTangent; ++k) {
    Eigen::Quaterniond half_axis(0.0, 0.0, 0.0, 0.0);
    half_axis.vec()[k] = 0.5;
    const Eigen::Quaterniond derivative = half_axis * attitude;
    for (int c = 0; c < 4; ++c) q[c].v[k] = derivative.coeffs()[c];
  }
  return q;
}

// Jacobian of one sample's latent residuals with respect to (delta, the free
// parameters in CalibrationBlocks order), at R = Exp(delta) R_i, delta = 0.
// Each sensor's Jets carry only the parameters it depends on. The readings
// do not enter the Jacobian, so the residuals hold zeros.
class LatentJacobian {
 public:
  LatentJacobian(const Calibration& calibration, double mag_noise,
                 double acc_noise)
      : field_(Eigen::Vector3d::Zero(), calibration.field_norm, mag_noise),
        gravity_(Eigen::Vector3d::Zero(), calibration.gravity_norm, acc_noise) {
    const CalibrationBlocks blocks =
        CalibrationBlocks::FromCalibration(calibration);
    num_free_ = blocks.NumFree();
    CHECK_LE(num_free_, kMaxFree);
    const std::vector<int> sizes = blocks.Sizes();
    std::array<int, kNumBlocks> column;  // of each block's first parameter
    for (int b = 0, c = kTangent; b < kNumBlocks; ++b) {
      column[b] = c;
      if (!blocks.constant[b]) c += sizes[b];
    }
    const auto seed = [&](BlockIndex b, const double* values, int* slot,
                          SlotColumns* columns, auto* jets) {
      SeedBlock(values, sizes[b], blocks.constant[b], column[b], slot, columns,
                jets);
    };
    int slot = kTangent;
    MagJet mag_block[9];
    seed(kMagMatrix, blocks.mag_matrix.data(), &slot, &mag_columns_, mag_block);
    mag_matrix_ = ExpandMatrix(blocks.mag_form, mag_block);
    seed(kMagBias, blocks.mag_bias.data(), &slot, &mag_columns_,
         mag_bias_.data());
    seed(kAngle, blocks.angle.data(), &slot, &mag_columns_, &angle_);
    slot = kTangent;
    AccJet acc_block[9];
    seed(kAccMatrix, blocks.acc_matrix.data(), &slot, &acc_columns_, acc_block);
    acc_matrix_ = ExpandMatrix(blocks.acc_form, acc_block);
    seed(kAccBias, blocks.acc_bias.data(), &slot, &acc_columns_,
         acc_bias_.data());
  }

  int num_free() const { return num_free_; }

  void Evaluate(const Eigen::Quaterniond& attitude, PoseJacobian* J) const {
    J->setZero(kResiduals, kTangent + num_free_);
    MagJet r_m[3];
    field_(PerturbedAttitude<MagJet>(attitude).data(), mag_matrix_.data(),
           mag_bias_.data(), &angle_, r_m);
    AccJet r_a[3];
    gravity_(PerturbedAttitude<AccJet>(attitude).data(), acc_matrix_.data(),
             acc_bias_.data(), r_a);
    for (int j = 0; j < 3; ++j) {
      for (int k = 0; k < kTangent; ++k) {
        (*J)(j, k) = r_m[j].v[k];
        (*J)(3 + j, k) = r_a[j].v[k];
      }
      for (const auto& [slot, column] : mag_columns_) {
        (*J)(j, column) = r_m[j].v[slot];
      }
      for (const auto& [slot, column] : acc_columns_) {
        (*J)(3 + j, column) = r_a[j].v[slot];
      }
    }
  }

 private:
  const LatentFieldResidual field_;
  const LatentGravityResidual gravity_;
  int num_free_ = 0;
  SlotColumns mag_columns_;
  SlotColumns acc_columns_;
  Eigen::Matrix<MagJet, 3, 3, Eigen::RowMajor> mag_matrix_;
  std::array<MagJet, 3> mag_bias_;
  MagJet angle_;
  Eigen::Matrix<AccJet, 3, 3, Eigen::RowMajor> acc_matrix_;
  std::array<AccJet, 3> acc_bias_;
};

// The attitudes of the same readings after the calibration's matrices are
// multiplied by Q (K -> Q K): R_i -> R_i Q^T. A reflection Q (det K < 0) is
// completed to a rotation by the mirror y -> -y, which leaves g_w and h_w
// (both in the x-z plane) unchanged.
std::vector<Eigen::Quaterniond> MoveAttitudes(
    const std::vector<Eigen::Quaterniond>& attitudes,
    const Eigen::Matrix3d& Q) {
  Eigen::Matrix3d mirror = Eigen::Matrix3d::Identity();
  if (Q.determinant() < 0) mirror(1, 1) = -1.0;
  std::vector<Eigen::Quaterniond> moved;
  moved.reserve(attitudes.size());
  for (const Eigen::Quaterniond& q : attitudes) {
    moved.emplace_back(mirror * q.toRotationMatrix() * Q.transpose());
  }
  return moved;
}

// Orthonormal frame [t1 t2 t3]: t1 along `primary`, t2 along
// primary x secondary.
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

StatusOr<Uncertainty> BoundInGauge(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<int>* pose, double mag_noise, double acc_noise,
    Gauge gauge) {
  for (const Eigen::Matrix3d* K : {&truth.mag.K, &truth.acc.K}) {
    if (!K->allFinite() || K->determinant() == 0.0) {
      return InvalidInput("the calibration has a singular matrix");
    }
  }
  // A frame gauge is fixed by restricted sensor models, not reached by a
  // rotation: the truth must come in it.
  const bool frame = gauge == Gauge::kMagFrame || gauge == Gauge::kAccFrame;
  if (frame && (truth.gauge != gauge ||
                ModelGauge(Gauge::kMagUpper, truth.mag_model,
                           truth.acc_model) != gauge)) {
    return InvalidInput(std::string("the bound in ") + GaugeName(gauge) +
                        " needs a truth with that gauge's sensor models");
  }
  StatusOr<PoseCounts> counts =
      CountPoses(static_cast<int>(attitudes.size()), pose);
  if (!counts.ok()) return counts.status();
  const Calibration in_gauge = frame ? truth : ToGauge(truth, gauge);
  StatusOr<LatentInformation> information = ComputeLatentInformation(
      in_gauge,
      frame ? attitudes : MoveAttitudes(attitudes, GaugeRotation(truth, gauge)),
      *counts, mag_noise, acc_noise);
  if (!information.ok()) return information.status();
  return InvertInformation(information->reduced, in_gauge);
}

}  // namespace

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
    double mag_noise, double acc_noise) {
  if (!(mag_noise > 0.0) || !(acc_noise > 0.0) || !std::isfinite(mag_noise) ||
      !std::isfinite(acc_noise)) {
    return InvalidInput("the noise levels must be positive and finite");
  }
  const int num_poses = static_cast<int>(attitudes.size());
  CHECK_EQ(counts.mag.size(), attitudes.size());
  CHECK_EQ(counts.acc.size(), attitudes.size());
  const LatentJacobian latent(calibration, mag_noise, acc_noise);
  const int num_free = latent.num_free();
  Eigen::MatrixXd mag_rows(3 * kPosesPerFlush, num_free);
  Eigen::MatrixXd acc_rows(3 * kPosesPerFlush, num_free);
  LatentInformation information;
  information.attitude_bias = Eigen::VectorXd::Zero(num_free);
  const Eigen::Matrix3d mag_inverse = calibration.mag.K.inverse();
  const Eigen::Matrix3d acc_inverse = calibration.acc.K.inverse();
  const Eigen::Vector3d h_w = WorldField(calibration);
  const Eigen::Vector3d g_w = WorldGravity(calibration);
  information.mag_reduced = Eigen::MatrixXd::Zero(num_free, num_free);
  information.acc_reduced = Eigen::MatrixXd::Zero(num_free, num_free);
  int filled = 0;
  const auto flush = [&]() {
    const int rows = 3 * filled;
    information.mag_reduced.noalias() +=
        mag_rows.topRows(rows).transpose() * mag_rows.topRows(rows);
    information.acc_reduced.noalias() +=
        acc_rows.topRows(rows).transpose() * acc_rows.topRows(rows);
    filled = 0;
  };
  PoseJacobian J;
  for (int p = 0; p < num_poses; ++p) {
    const int n_m = counts.mag[p], n_a = counts.acc[p];
    if (n_m == 0 && n_a == 0) continue;
    if (!attitudes[p].coeffs().allFinite()) {
      return InvalidInput("attitude " + std::to_string(p) +
                          " is not finite");
    }
    // The readings at one attitude all have the same Jacobian (the readings
    // do not enter it): n of them weigh sqrt(n) times one.
    latent.Evaluate(attitudes[p], &J);
    J.topRows<3>() *= std::sqrt(static_cast<double>(n_m));
    J.bottomRows<3>() *= std::sqrt(static_cast<double>(n_a));
    Eigen::ColPivHouseholderQR<Eigen::Matrix<double, kResiduals, kTangent>> qr(
        J.leftCols<kTangent>());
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
    // The calibration Jacobian with the attitude eliminated: (1 - Q Q^T) J_c.
    const FreeJacobian E = J_c - Q * (Q.transpose() * J_c);
    // The second-order bias of eliminating the attitude (see bound.h):
    // S = E[delta delta^T] = (J_q^T J_q)^+, whose null direction, for a
    // pose seen by one sensor, is that sensor's world vector n;
    // q = the residuals' curvature in delta contracted with S, where
    // Exp(-delta) w = w - delta x w + (delta (delta . w) - w |delta|^2) / 2.
    const Eigen::Matrix3d JqTJq = J.leftCols<kTangent>().transpose() *
                                  J.leftCols<kTangent>();
    Eigen::Matrix3d S;
    if (rank == kTangent) {
      S = JqTJq.inverse();
    } else {
      const Eigen::Vector3d n = (n_m > 0 ? h_w : g_w).normalized();
      S = (JqTJq + n * n.transpose()).inverse() - n * n.transpose();
    }
    const Eigen::Matrix3d R_t = attitudes[p].toRotationMatrix().transpose();
    Eigen::Matrix<double, kResiduals, 1> q;
    q.head<3>() = std::sqrt(double(n_m)) / mag_noise * mag_inverse * R_t *
                  (S * h_w - S.trace() * h_w);
    q.tail<3>() = std::sqrt(double(n_a)) / acc_noise * acc_inverse * R_t *
                  (S * g_w - S.trace() * g_w);
    information.attitude_bias.noalias() += 0.5 * E.transpose() * q;
    mag_rows.middleRows<3>(3 * filled) = E.topRows<3>();
    acc_rows.middleRows<3>(3 * filled) = E.bottomRows<3>();
    // The pose's determined attitude parameters, split by the rows'
    // leverage.
    information.mag_attitude_share += Q.topRows<3>().squaredNorm();
    information.acc_attitude_share += Q.bottomRows<3>().squaredNorm();
    if (++filled == kPosesPerFlush) flush();
  }
  flush();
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

StatusOr<Uncertainty> CramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    double mag_noise, double acc_noise, Gauge gauge) {
  if (attitudes.empty()) return InvalidInput("no attitudes");
  return BoundInGauge(truth, attitudes, nullptr, mag_noise, acc_noise, gauge);
}

StatusOr<Uncertainty> CramerRaoBound(
    const Calibration& truth, const std::vector<Eigen::Quaterniond>& attitudes,
    const std::vector<int>& pose, double mag_noise, double acc_noise,
    Gauge gauge) {
  if (pose.empty()) return InvalidInput("no samples");
  return BoundInGauge(truth, attitudes, &pose, mag_noise, acc_noise, gauge);
}

std::vector<Eigen::Quaterniond> TriadAttitudes(const Calibration& calibration,
                                               const Samples3& mag,
                                               const Samples3& acc) {
  CHECK_EQ(mag.cols(), acc.cols());
  const Eigen::Matrix3d world =
      TriadFrame(WorldGravity(calibration), WorldField(calibration));
  const Samples3 v_m = calibration.mag.Apply(mag);
  const Samples3 v_a = calibration.acc.Apply(acc);
  std::vector<Eigen::Quaterniond> attitudes;
  attitudes.reserve(mag.cols());
  for (int i = 0; i < mag.cols(); ++i) {
    // R t_sensor = t_world for the three triad vectors.
    attitudes.emplace_back(world *
                           TriadFrame(v_a.col(i), v_m.col(i)).transpose());
  }
  return attitudes;
}

}  // namespace fieldcal
