// libFuzzer target: the calibration-file reader (fieldcal/io/calibration_file.h)
// on arbitrary bytes, through a file as `apply` and `crlb` read it. What it
// accepts must keep its promises (finite, both matrices invertible, positive
// norms): it is moved into every gauge, as the estimators do, and written
// and read back unchanged; its survey block, where read, holds a unit
// pointing axis, and its gyroscope block finite numbers. A crash, a
// sanitizer report, a CHECK failure or a broken promise aborts.
#include <cmath>
#include <cstdint>
#include <string>

#include "fieldcal/io/calibration_file.h"
#include "tests/fuzz/fuzzing.h"

namespace fieldcal::io {
namespace {

using fuzzing::Require;

void CheckCalibration(const Calibration& c) {
  for (const SensorCalibration* s : {&c.mag, &c.acc}) {
    Require(s->K.allFinite() && s->b.allFinite());
  }
  Require(std::isfinite(c.angle_rad));
  Require(c.field_norm > 0 && std::isfinite(c.field_norm));
  Require(c.gravity_norm > 0 && std::isfinite(c.gravity_norm));
  for (Gauge gauge :
       {Gauge::kMagUpper, Gauge::kAccUpper, Gauge::kMagSymmetric}) {
    ToGauge(c, gauge);
  }
  const StatusOr<Calibration> again =
      CalibrationFromJson(CalibrationToJson(c), "round trip");
  Require(again.ok());
  Require(again->mag.K == c.mag.K && again->acc.K == c.acc.K &&
          again->mag.b == c.mag.b && again->acc.b == c.acc.b);
}

}  // namespace
}  // namespace fieldcal::io

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fieldcal::io;  // NOLINT: the target's own namespace
  static const fieldcal::fuzzing::ScratchFile file("calibration_file_fuzzer",
                                                   "json");
  const std::string path =
      file.Write(std::string(reinterpret_cast<const char*>(data), size));
  const fieldcal::StatusOr<fieldcal::Calibration> calibration =
      ReadCalibrationFile(path);
  if (calibration.ok()) {
    CheckCalibration(*calibration);
  } else {
    fieldcal::fuzzing::RequireOneLine(calibration.status().message());
  }
  const fieldcal::StatusOr<nlohmann::json> json = ReadJsonFile(path);
  if (!json.ok()) return 0;
  const auto survey = SurveyAxisFromJson(*json, path);
  if (!survey.ok()) {
    fieldcal::fuzzing::RequireOneLine(survey.status().message());
  } else if (*survey) {
    const Eigen::Vector3d& axis = (*survey)->pointing_axis;
    fieldcal::fuzzing::Require(axis.allFinite() && std::abs(axis.norm() - 1.0) < 1e-6);
  }
  const auto gyro = GyroFromJson(*json, path);
  if (!gyro.ok()) {
    fieldcal::fuzzing::RequireOneLine(gyro.status().message());
  } else if (*gyro) {
    fieldcal::fuzzing::Require((*gyro)->bias.allFinite() &&
                               (*gyro)->matrix.allFinite() &&
                               std::isfinite((*gyro)->time_offset) &&
                               std::isfinite((*gyro)->acc_shift));
  }
  return 0;
}
