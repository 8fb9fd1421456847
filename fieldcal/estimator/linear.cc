#include "fieldcal/estimator/linear.h"

#include "fieldcal/estimator/robust.h"
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <sstream>

#include <glog/logging.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "fieldcal/estimator/robust.h"
#include "fieldcal/estimator/samples.h"

namespace fieldcal {
namespace {

// Smallest eigenvector of the scatter of the rows of D (homogeneous least
// squares), and the two smallest eigenvalues relative to the largest.
template <int kCols>
Eigen::Matrix<double, kCols, 1> SmallestSingularVector(
    const Eigen::Matrix<double, kCols, kCols>& scatter,
    double* second_smallest_ratio) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, kCols, kCols>> eig(
      scatter);
  const auto& values = eig.eigenvalues();
  *second_smallest_ratio = std::sqrt(std::max(values[1], 0.0) /
                                     values[kCols - 1]);
  return eig.eigenvectors().col(0);
}

// Relative size of the smallest singular value of the design under which the
// second-smallest is taken as zero: the fit is then not unique.
constexpr double kNullSpaceRatio = 1e-9;

// Homogeneous least squares over n design rows row(i) (each a kCols-vector):
// the smallest singular vector of the design, or Degenerate with `why` when
// it is not unique (kNullSpaceRatio).
template <int kCols, typename Row>
StatusOr<Eigen::Matrix<double, kCols, 1>> HomogeneousFit(int n, const Row& row,
                                                        const char* why) {
  Eigen::Matrix<double, kCols, kCols> scatter =
      Eigen::Matrix<double, kCols, kCols>::Zero();
  for (int i = 0; i < n; ++i) {
    const Eigen::Matrix<double, kCols, 1> r = row(i);
    scatter.noalias() += r * r.transpose();
  }
  double ratio = 0.0;
  const Eigen::Matrix<double, kCols, 1> v =
      SmallestSingularVector(scatter, &ratio);
  if (ratio < kNullSpaceRatio) return Degenerate(why);
  return v;
}
// |cos(theta)| above which field and gravity count as parallel (2 degrees).
const double kParallelCos = std::cos(2.0 / kRadToDeg);

}  // namespace

StatusOr<SensorCalibration> FitEllipsoid(const Samples3& mag,
                                         double field_norm) {
  const int n = static_cast<int>(mag.cols());
  // Centre and scale (docs/DESIGN.md §2): x = (u - mean) / rms_radius.
  const Eigen::Vector3d mean = mag.rowwise().mean();
  const Samples3 centred = mag.colwise() - mean;
  const double scale = std::sqrt(centred.squaredNorm() / n);
  if (!(scale > 0.0)) return Degenerate("magnetometer readings are constant");
  // Quadric x^T A x + p^T x + c = 0, coefficients
  // (a00 a11 a22 a01 a02 a12 p0 p1 p2 c), row [x² y² z² 2xy 2xz 2yz x y z 1].
  StatusOr<Eigen::Matrix<double, 10, 1>> fit = HomogeneousFit<10>(
      n,
      [&](int i) {
        const Eigen::Vector3d x = centred.col(i) / scale;
        Eigen::Matrix<double, 10, 1> row;
        row << x[0] * x[0], x[1] * x[1], x[2] * x[2], 2 * x[0] * x[1],
            2 * x[0] * x[2], 2 * x[1] * x[2], x[0], x[1], x[2], 1.0;
        return row;
      },
      "the magnetometer readings do not determine a unique ellipsoid: "
      "rotate the board through more attitudes (about all three axes)");
  if (!fit.ok()) return fit.status();
  const Eigen::Matrix<double, 10, 1>& q = *fit;
  Eigen::Matrix3d A;
  A << q[0], q[3], q[4], q[3], q[1], q[5], q[4], q[5], q[2];
  Eigen::Vector3d p(q[6], q[7], q[8]);
  double c = q[9];
  if (A.trace() < 0) {
    A = -A;
    p = -p;
    c = -c;
  }
  const Eigen::Vector3d eigenvalues =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A).eigenvalues();
  if (!(eigenvalues[0] > 0.0)) {
    return FitFailed(
        "the magnetometer readings do not fit an ellipsoid (the fitted "
        "quadric is a hyperboloid or degenerate): the field changed during "
        "the recording (a magnetic disturbance, a magnet or iron near the "
        "board), or too few directions were covered");
  }
  const Eigen::Vector3d centre = -0.5 * A.ldlt().solve(p);
  const double denominator = centre.dot(A * centre) - c;
  if (!(denominator > 0.0)) {
    return FitFailed("the fitted ellipsoid is empty (imaginary): the "
                     "magnetometer readings are not from a constant field");
  }
  // (x - centre)^T Q (x - centre) = 1 with Q = A / denominator; in raw units
  // (u - b)^T (Q / scale²) (u - b) = 1, and K^T K = H² Q / scale².
  SensorCalibration out;
  out.b = mean + scale * centre;
  const Eigen::Matrix3d M =
      (field_norm * field_norm / (scale * scale * denominator)) * A;
  out.K = Eigen::LLT<Eigen::Matrix3d>(M).matrixU();
  return out;
}

StatusOr<Calibration> FitProjection(const Samples3& mag, const Samples3& acc,
                                    const SensorCalibration& mag_calibration,
                                    const TwoStepOptions& options) {
  const int n = static_cast<int>(acc.cols());
  const double G = options.gravity_norm;
  const Eigen::Vector3d mean = acc.rowwise().mean();
  const Samples3 centred = acc.colwise() - mean;
  const double scale = std::sqrt(centred.squaredNorm() / n);
  if (!(scale > 0.0)) {
    return Degenerate("accelerometer readings are constant: tilt the board "
                      "through many attitudes");
  }
  // In scaled coordinates x = (u_a - mean) / scale, K_a (u_a - b_a) = K' x - c'
  // with K' = scale K_a and c' = K_a (b_a - mean). Unknowns z = (vec K' row
  // major, c', d): w^T K' x - w^T c' - d = 0, d = G cos(theta).
  const Samples3 w = mag_calibration.Apply(mag).colwise().normalized();
  StatusOr<Eigen::Matrix<double, 13, 1>> fit = HomogeneousFit<13>(
      n,
      [&](int i) {
        const Eigen::Vector3d x = centred.col(i) / scale;
        Eigen::Matrix<double, 13, 1> row;
        for (int r = 0; r < 3; ++r) {
          for (int col = 0; col < 3; ++col) row[3 * r + col] = w(r, i) * x[col];
        }
        row.segment<3>(9) = -w.col(i);
        row[12] = -1.0;
        return row;
      },
      "the accelerometer readings do not determine its calibration against "
      "the magnetometer: tilt the board through more attitudes");
  if (!fit.ok()) return fit.status();
  const Eigen::Matrix<double, 13, 1>& z = *fit;
  Eigen::Matrix3d K_scaled;
  K_scaled << z[0], z[1], z[2], z[3], z[4], z[5], z[6], z[7], z[8];
  const double det = K_scaled.determinant();
  if (!(std::abs(det) > 0.0)) {
    return FitFailed("the accelerometer fit gave a singular matrix");
  }
  const Eigen::Vector3d c_scaled = z.segment<3>(9);
  // Scale: mean |K' x - c'| = G; sign: det K_a > 0.
  double mean_norm = 0.0;
  for (int i = 0; i < n; ++i) {
    mean_norm += (K_scaled * (centred.col(i) / scale) - c_scaled).norm();
  }
  mean_norm /= n;
  const double lambda = std::copysign(G / mean_norm, det);
  K_scaled *= lambda;

  Calibration out;
  out.mag = mag_calibration;
  out.acc.K = K_scaled / scale;
  out.acc.b = mean + scale * K_scaled.inverse() * (lambda * c_scaled);
  out.field_norm = options.field_norm;
  out.gravity_norm = G;
  const double cos_angle = std::clamp(lambda * z[12] / G, -1.0, 1.0);
  out.angle_rad = std::acos(cos_angle);
  out.gauge = Gauge::kMagUpper;
  if (std::abs(cos_angle) > kParallelCos) {
    std::ostringstream m;
    m << "the field is nearly parallel to gravity (angle "
      << out.angle_rad * kRadToDeg
      << " deg): the rotation between the two sensors about the vertical "
         "cannot be determined here; calibrate at a site with a smaller dip";
    return Degenerate(m.str());
  }
  return out;
}

namespace {

// The consensus ellipsoid replaces the plain fit (kAuto) when its median
// field-norm residual is below this fraction of the plain fit's.
constexpr double kConsensusGain = 0.5;
// Samples per random sphere fit (4 determine one; two spare for noise).
constexpr int kSubsetSize = 6;
// Samples each trial is scored on: enough for the median, bounded for speed.
constexpr int kScoredSamples = 2000;
// Inliers lie within this many robust sigmas of the consensus ellipsoid.
constexpr double kInlierSigmas = 2.5;

// |K (u - b)| - H for every sample.
Eigen::VectorXd FieldNormErrors(const Samples3& mag,
                                const SensorCalibration& calibration,
                                double field_norm) {
  return (calibration.Apply(mag).colwise().norm().array() - field_norm)
      .matrix()
      .transpose();
}

struct Sphere {
  Eigen::Vector3d centre;
  double radius;
};

// Algebraic sphere through samples: |u|² + p.u + c = 0, least squares.
std::optional<Sphere> FitSphere(const Samples3& x, const std::vector<int>& index) {
  Eigen::MatrixXd A(index.size(), 4);
  Eigen::VectorXd rhs(index.size());
  for (size_t k = 0; k < index.size(); ++k) {
    const Eigen::Vector3d u = x.col(index[k]);
    A.row(k) << u.transpose(), 1.0;
    rhs[k] = -u.squaredNorm();
  }
  const Eigen::Vector4d p = A.colPivHouseholderQr().solve(rhs);
  const Eigen::Vector3d centre = -0.5 * p.head<3>();
  const double radius_squared = centre.squaredNorm() - p[3];
  if (!p.allFinite() || !(radius_squared > 0)) return std::nullopt;
  return Sphere{centre, std::sqrt(radius_squared)};
}

Eigen::VectorXd SphereErrors(const Samples3& x, const Sphere& sphere) {
  return ((x.colwise() - sphere.centre).colwise().norm().array() -
          sphere.radius)
      .matrix()
      .transpose();
}

// Whether the median of |SphereErrors(x, sphere)| (the (n/2 + 1)-th
// smallest) is below `bound`: more than half the errors are. Counted, where
// the median needs a partial sort, and stopped once the answer is known;
// most random spheres fail it.
bool MedianErrorBelow(const Samples3& x, const Sphere& sphere, double bound) {
  const Eigen::Index n = x.cols(), needed = n / 2 + 1;
  Eigen::Index below = 0;
  for (Eigen::Index i = 0; below < needed; ++i) {
    if (i - below > n - needed) return false;  // too many at or above
    below += std::abs((x.col(i) - sphere.centre).norm() - sphere.radius) < bound;
  }
  return true;
}

// Inliers of an ellipsoid: within kInlierSigmas robust sigmas.
std::vector<bool> Inliers(const Eigen::VectorXd& errors) {
  const double sigma = MadSigma(errors);
  std::vector<bool> inlier(errors.size());
  for (int i = 0; i < errors.size(); ++i) {
    inlier[i] = std::abs(errors[i]) <= kInlierSigmas * sigma;
  }
  return inlier;
}

// The consensus ellipsoid and its inliers: least median of squares over
// random small sphere fits (a sphere, 4 parameters, from a few samples is
// stable where a 9-parameter ellipsoid from ten is not, and a hard-iron
// change moves its centre), then ellipsoid fits on the best sphere's
// inliers, refitted twice as the inliers settle. `why` names what asked for
// it, for the error when no sphere fits.
StatusOr<SensorCalibration> ConsensusEllipsoid(
    const Samples3& mag, double field_norm, const RobustTwoStepOptions& robust,
    const std::string& why, std::vector<bool>* inlier) {
  const int n = static_cast<int>(mag.cols());
  std::mt19937_64 rng(robust.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  Samples3 score_set = mag;  // scored against; bounded for speed
  if (n > kScoredSamples) {
    score_set.resize(3, kScoredSamples);
    for (int i = 0; i < kScoredSamples; ++i) score_set.col(i) = mag.col(pick(rng));
  }
  double best_median = std::numeric_limits<double>::infinity();
  std::optional<Sphere> best;
  std::vector<int> subset(kSubsetSize);
  for (int trial = 0; trial < robust.trials; ++trial) {
    for (int& i : subset) i = pick(rng);
    const std::optional<Sphere> sphere = FitSphere(mag, subset);
    if (!sphere) continue;
    if (!MedianErrorBelow(score_set, *sphere, best_median)) continue;
    best_median = Median(SphereErrors(score_set, *sphere).cwiseAbs());
    best = sphere;
  }
  if (!best) {
    return FitFailed("no ellipsoid fits the magnetometer readings: " + why);
  }
  *inlier = Inliers(SphereErrors(mag, *best));
  StatusOr<SensorCalibration> consensus =
      FitEllipsoid(FlaggedColumns(mag, *inlier), field_norm);
  for (int round = 0; round < 2 && consensus.ok(); ++round) {
    *inlier = Inliers(FieldNormErrors(mag, *consensus, field_norm));
    const int count = std::count(inlier->begin(), inlier->end(), true);
    if (2 * count < n) {
      std::vector<bool> outside(n);
      for (int i = 0; i < n; ++i) outside[i] = !(*inlier)[i];
      return FitFailed(
          "no consistent ellipsoid: the largest set of magnetometer readings "
          "that agree is " + std::to_string(count) + " of " +
          std::to_string(n) + "; the field changed during the recording; "
          "readings that disagree with it: " +
          DescribeRanges(FlaggedRanges(outside, robust.origin), 5));
    }
    consensus = FitEllipsoid(FlaggedColumns(mag, *inlier), field_norm);
  }
  if (!consensus.ok()) return consensus.status();
  *inlier = Inliers(FieldNormErrors(mag, *consensus, field_norm));
  return consensus;
}

}  // namespace

bool ParseRobustInit(const std::string& name, RobustInit* mode) {
  if (name == "auto") {
    *mode = RobustInit::kAuto;
  } else if (name == "always") {
    *mode = RobustInit::kAlways;
  } else if (name == "never") {
    *mode = RobustInit::kNever;
  } else {
    return false;
  }
  return true;
}

StatusOr<RobustTwoStep> CalibrateTwoStepRobust(
    const Samples3& mag, const Samples3& acc,
    const std::vector<bool>& acc_used, const TwoStepOptions& options,
    const RobustTwoStepOptions& robust) {
  if (Status s = CheckSamples(mag, acc); !s.ok()) return s;
  const int n = static_cast<int>(mag.cols());
  if (Status s = CheckSampleFlags(n, {}, acc_used); !s.ok()) return s;
  RobustTwoStep out;
  // The projection step, on the samples with both readings usable.
  const auto project = [&](const SensorCalibration& mag_calibration,
                           const std::string& reason) -> StatusOr<RobustTwoStep> {
    std::vector<bool> both = out.mag_inlier;
    for (size_t i = 0; i < acc_used.size(); ++i) both[i] = both[i] && acc_used[i];
    const int count = std::count(both.begin(), both.end(), true);
    if (count < kMinSamples) {
      return InvalidInput("too few samples for the accelerometer: " +
                          std::to_string(count) + " (at least " +
                          std::to_string(kMinSamples) + " needed)");
    }
    StatusOr<Calibration> c =
        FitProjection(FlaggedColumns(mag, both), FlaggedColumns(acc, both),
                      mag_calibration, options);
    if (!c.ok()) return c.status();
    out.calibration = ToGauge(*c, options.gauge);
    out.reason = reason;
    return out;
  };
  StatusOr<SensorCalibration> plain = FitEllipsoid(mag, options.field_norm);
  // Only a quadric that is not an ellipsoid is worth a consensus search.
  if (!plain.ok() && plain.status().code() != StatusCode::kFitFailed) {
    return plain.status();
  }
  const auto keep_plain = [&](const std::string& reason) -> StatusOr<RobustTwoStep> {
    if (!plain.ok()) return plain.status();
    out.mag_inlier.assign(n, true);
    return project(*plain, reason);
  };
  if (robust.mode == RobustInit::kNever) return keep_plain("plain ellipsoid fit");
  const std::string why =
      !plain.ok() ? "the plain fit failed: " + plain.status().message()
      : robust.mode == RobustInit::kAlways
          ? "robust initialisation requested"
          : "a consensus of the readings fits much better than all of them";
  StatusOr<SensorCalibration> consensus = ConsensusEllipsoid(
      mag, options.field_norm, robust, why, &out.mag_inlier);
  if (!consensus.ok()) {
    // Under auto a consensus is only a candidate: the plain fit stands.
    if (plain.ok() && (robust.mode == RobustInit::kAuto ||
                       out.mag_inlier.empty())) {
      return keep_plain("plain ellipsoid fit (no consensus: " +
                        consensus.status().message() + ")");
    }
    return consensus.status();
  }
  if (robust.mode == RobustInit::kAuto && plain.ok()) {
    const double plain_median = Median(
        FieldNormErrors(mag, *plain, options.field_norm).cwiseAbs());
    const double consensus_median = Median(
        FieldNormErrors(mag, *consensus, options.field_norm).cwiseAbs());
    if (!(consensus_median < kConsensusGain * plain_median)) {
      return keep_plain("plain ellipsoid fit (no consensus fits better)");
    }
  }
  out.robust = true;
  return project(*consensus, why);
}

StatusOr<Calibration> CalibrateTwoStep(const Samples3& mag,
                                       const Samples3& acc,
                                       const TwoStepOptions& options) {
  if (Status s = CheckSamples(mag, acc); !s.ok()) return s;
  StatusOr<SensorCalibration> mag_calibration =
      FitEllipsoid(mag, options.field_norm);
  if (!mag_calibration.ok()) return mag_calibration.status();
  StatusOr<Calibration> calibration =
      FitProjection(mag, acc, *mag_calibration, options);
  if (!calibration.ok()) return calibration.status();
  return ToGauge(*calibration, options.gauge);
}

}  // namespace fieldcal
