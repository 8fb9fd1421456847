// The calibration file: a JSON contract other tools read (README). Keys may
// be added; the documented ones are never renamed.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/joint.h"
#include "fieldcal/estimator/simulate.h"
#include "fieldcal/estimator/status.h"
#include "fieldcal/estimator/survey.h"

namespace fieldcal::io {

/// The calibration's own keys: method-independent part of the file.
nlohmann::json CalibrationToJson(const Calibration& calibration);
/// The simulator's truth file (`simulate --truth_output`): the truth's
/// keys, "method": "truth", the noise levels and the sample count.
nlohmann::json TruthToJson(const Simulation& simulation);
/// {"names": [...], "covariance": [[...]], "stddev": [...]}.
nlohmann::json UncertaintyToJson(const Uncertainty& uncertainty);

/// Reads and validates a calibration file (or a simulator truth file, same
/// schema): every required key present and finite, both matrices
/// invertible. Errors name the file and the key.
StatusOr<Calibration> ReadCalibrationFile(const std::string& path);
/// The same from parsed JSON; `path` only names the source in messages.
StatusOr<Calibration> CalibrationFromJson(const nlohmann::json& json,
                                          const std::string& path);

/// The file's "uncertainty" block: 'names' and a square 'covariance' of
/// finite numbers, one row per name; nullopt when the file has none. Errors
/// name the file (`path`).
StatusOr<std::optional<Uncertainty>> UncertaintyFromJson(
    const nlohmann::json& json, const std::string& path);

/// The file's "uncertainty.without_sigma": the parameters and derived
/// quantities whose sigma the data do not support (calibrate writes them
/// without one); empty when the file has none. Errors name the file.
StatusOr<std::vector<std::string>> WithoutSigmaFromJson(
    const nlohmann::json& json, const std::string& path);

/// A Gaussian prior from a calibration file's JSON with `uncertainty`: the
/// means are the file's parameter values, the covariance its covariance,
/// marginalised over the parameters in `without_sigma`. The file must be in
/// the same gauge and models as `like`; `path` only names the source in
/// messages.
StatusOr<ParameterPrior> PriorFromJson(const nlohmann::json& json,
                                       const std::string& path,
                                       const Calibration& like);

/// The pointing axis and the accelerometer's sign of a file's "survey"
/// block (its pointing_axis, a unit vector, and acc_reads_gravity); nullopt
/// when the file has none. Errors name the file (`path`).
StatusOr<std::optional<SurveyOptions>> SurveyAxisFromJson(
    const nlohmann::json& json, const std::string& path);

/// A file's "gyroscope" block (--method gyro) as `apply` uses it: the
/// readings less `bias`, mapped by `matrix` (the identity for the bias
/// model), are the rate in the accelerometer's frame; the gyroscope's stamps
/// plus `time_offset` are on the magnetometer's clock, and the
/// accelerometer's were paired with `acc_shift` added (seconds).
struct GyroCalibration {
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  Eigen::Matrix3d matrix = Eigen::Matrix3d::Identity();
  double time_offset = 0.0;
  double acc_shift = 0.0;
};

/// The "gyroscope" block of a calibration file (bias, model, matrix where
/// the model is full, time_offset_s, acc_shift_s; the last two 0 where
/// absent); nullopt when the file has none. Errors name the file (`path`).
StatusOr<std::optional<GyroCalibration>> GyroFromJson(
    const nlohmann::json& json, const std::string& path);

/// Parses a JSON file, with one-line errors.
StatusOr<nlohmann::json> ReadJsonFile(const std::string& path);

}  // namespace fieldcal::io
