// libFuzzer target: the calibration-file reader (fieldcal/io/calibration_file.h)
// on arbitrary bytes, through a file as `apply` and `crlb` read it. What it
// accepts must keep its promises (finite, both matrices invertible, positive
// norms): it is moved into every gauge, as the estimators do, and written
// and read back unchanged. A crash, a sanitizer report, a CHECK failure or
// a broken promise aborts.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "fieldcal/io/calibration_file.h"

namespace fieldcal::io {
namespace {

void Require(bool condition) {
  if (!condition) std::abort();
}

// One scratch file per fuzzing process, removed at exit.
struct ScratchFile {
  const std::string path =
      (std::filesystem::temp_directory_path() /
       ("calibration_file_fuzzer." + std::to_string(getpid()) + ".json"))
          .string();
  ~ScratchFile() {
    std::error_code ignored;
    std::filesystem::remove(path, ignored);
  }
};

const std::string& ScratchPath() {
  static const ScratchFile file;
  return file.path;
}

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
  const std::string& path = ScratchPath();
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), size);
  const fieldcal::StatusOr<fieldcal::Calibration> calibration =
      ReadCalibrationFile(path);
  if (calibration.ok()) {
    CheckCalibration(*calibration);
  } else {
    const std::string& message = calibration.status().message();
    Require(!message.empty() && message.find('\n') == std::string::npos);
  }
  return 0;
}
