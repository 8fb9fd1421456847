// The calibration of one sensor and of the magnetometer-accelerometer pair.
//
//   v = K (u - b)      u: raw reading, v: calibrated vector in the sensor's
//                      calibrated frame, K: scale x soft iron x non-orthogonality
//                      (and, for the second sensor, the rotation into the first
//                      sensor's frame), b: bias / hard iron, in raw units.
#pragma once

#include <cmath>
#include <string>

#include <Eigen/Core>
#include <Eigen/LU>

namespace fieldcal {

// Samples: column i of mag and acc is one simultaneous pair of raw readings.
using Samples3 = Eigen::Matrix<double, 3, Eigen::Dynamic>;

/// Degrees per radian.
constexpr double kRadToDeg = 180.0 / M_PI;

/// The angle between two vectors, radians in [0, pi] (pi / 2 when one is
/// zero).
double AngleRad(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

/// Per column i, AngleRad(a.col(i), b.col(i)): for calibrated readings, the
/// field-gravity angle of each sample.
Eigen::VectorXd ColumnAnglesRad(const Samples3& a, const Samples3& b);

struct SensorCalibration {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();

  /// Raw reading -> calibrated vector.
  Eigen::Vector3d Apply(const Eigen::Vector3d& raw) const { return K * (raw - b); }
  /// Calibrated vector -> the raw reading that produces it.
  Eigen::Vector3d Invert(const Eigen::Vector3d& calibrated) const {
    return K.inverse() * calibrated + b;
  }
  Samples3 Apply(const Samples3& raw) const {
    return K * (raw.colwise() - b);
  }
};

// How the rotation common to both sensors (not observable from norms and dot
// products) is fixed. See docs/DESIGN.md §1.
enum class Gauge {
  kMagUpper,      ///< K_m upper triangular, positive diagonal (default)
  kAccUpper,      ///< K_a upper triangular, positive diagonal
  kMagSymmetric,  ///< K_m symmetric positive definite
  /// The frame is fixed by a restricted magnetometer model (SensorModel
  /// other than kFull): K_m is what that model allows, K_a carries the
  /// rotation between the sensors.
  kMagFrame,
  kAccFrame,  ///< the same with the roles exchanged
};

const char* GaugeName(Gauge gauge);
/// Parses "mag_upper", "acc_upper", "mag_symmetric", "mag_frame" or
/// "acc_frame"; false if unknown.
bool ParseGauge(const std::string& name, Gauge* gauge);

/// Which parameters of one sensor are estimated.
enum class SensorModel {
  kFull,       ///< K (in the gauge) and b
  kSymmetric,  ///< K symmetric and b
  kDiagonal,   ///< per-axis scale factors and b
  kSphere,     ///< one common scale factor and b
  kBias,       ///< b only; K held at its given value
  kFixed,      ///< nothing: K and b held at their given values
};
const char* SensorModelName(SensorModel model);
/// "full", "symmetric", "diagonal", "sphere", "bias", "fixed".
bool ParseSensorModel(const std::string& name, SensorModel* model);

struct Calibration {
  SensorCalibration mag;
  SensorCalibration acc;
  double field_norm = 1.0;    ///< H: |v_m| at every sample, in output units
  double gravity_norm = 1.0;  ///< G: |v_a| at every sample, in output units
  double angle_rad = 0.0;     ///< theta: angle between field and specific force
  Gauge gauge = Gauge::kMagUpper;
  SensorModel mag_model = SensorModel::kFull;
  SensorModel acc_model = SensorModel::kFull;

  /// Magnetic dip (inclination) below the horizontal, in radians: theta - 90
  /// deg, since the accelerometer's specific force points up; positive in the
  /// northern hemisphere.
  double DipRad() const;
};

/// The same calibration expressed in another gauge: both matrices multiplied
/// on the left by the one rotation that puts the chosen matrix in its form.
/// Requires both matrices invertible (CHECK). The result's models are full
/// (a restricted model is a statement about one frame only); the frame
/// gauges are only reached by the estimators, never by ToGauge (CHECK).
Calibration ToGauge(const Calibration& calibration, Gauge gauge);

/// Rotation R with R * K in the form of `gauge` (K_m for mag gauges, K_a for
/// acc_upper).
Eigen::Matrix3d GaugeRotation(const Calibration& calibration, Gauge gauge);

/// Whether both sensors' matrices are finite and invertible (what ToGauge,
/// the bound and the latent ML require).
bool HasInvertibleMatrices(const Calibration& calibration);

/// The rotation nearest to M (orthogonal polar factor; det M > 0).
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& M);

}  // namespace fieldcal
