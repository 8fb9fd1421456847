// fieldcal apply: a calibration file applied to a recording.
#include <algorithm>
#include <cmath>
#include <iterator>
#include <sstream>

#include <gflags/gflags.h>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/estimator/samples.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/calibration_file.h"

namespace fieldcal::apps {
namespace {

// A gyroscope-aided calibration on `recording`: its accelerometer paired as
// the fit paired it, and the calibrated gyroscope at each pair's time (rad/s,
// in the accelerometer's frame; none without gyroscope readings).
StatusOr<Samples3> ApplyGyroscope(const io::GyroCalibration& gyro,
                                  io::Recording* recording) {
  const InertialStream& inertial = recording->inertial;
  const bool timed = HasInertialTimes(*recording);
  if (gyro.acc_shift != 0.0) {
    if (!timed) {
      return InvalidInput(
          "the calibration pairs the accelerometer with its stamps shifted " +
          std::to_string(1e3 * gyro.acc_shift) +
          " ms (--method gyro): apply needs the readings' times "
          "(--time_column)");
    }
    ShiftInertial(gyro.acc_shift, recording);
  }
  if (!timed || inertial.gyro.cols() != inertial.time.size()) return Samples3();
  Samples3 rate(3, recording->time.size());
  for (Eigen::Index i = 0; i < rate.cols(); ++i) {
    // inertial.time is the stamps plus acc_shift; the gyroscope's reading at
    // the magnetometer's time t has the stamp t - time_offset.
    const Eigen::Vector3d w = InterpolateReading(
        inertial.time, inertial.gyro,
        recording->time[i] - gyro.time_offset + gyro.acc_shift);
    rate.col(i) = gyro.matrix * (w - gyro.bias);
  }
  return rate;
}

}  // namespace

int RunApply() {
  if (FLAGS_calibration.empty() || FLAGS_input.empty() || FLAGS_output.empty()) {
    return Fail(InvalidInput("apply needs --calibration, --input and --output"));
  }
  StatusOr<nlohmann::json> file = io::ReadJsonFile(FLAGS_calibration);
  if (!file.ok()) return Fail(file.status());
  StatusOr<Calibration> calibration =
      io::CalibrationFromJson(*file, FLAGS_calibration);
  if (!calibration.ok()) return Fail(calibration.status());
  // A survey instrument's calibration: its pointing axis's angles too.
  StatusOr<std::optional<SurveyOptions>> survey =
      io::SurveyAxisFromJson(*file, FLAGS_calibration);
  if (!survey.ok()) return Fail(survey.status());
  StatusOr<std::optional<io::GyroCalibration>> gyro =
      io::GyroFromJson(*file, FLAGS_calibration);
  if (!gyro.ok()) return Fail(gyro.status());
  StatusOr<io::Recording> recording = io::LoadRecording(InputOptionsFromFlags());
  if (!recording.ok()) return Fail(recording.status());
  StatusOr<Samples3> rate =
      *gyro ? ApplyGyroscope(**gyro, &*recording) : Samples3();
  if (!rate.ok()) return Fail(rate.status());

  if (Status s =
          io::CheckFiniteReadings(*calibration, *recording, FLAGS_input);
      !s.ok()) {
    return Fail(s);
  }
  const Samples3 v_m = calibration->mag.Apply(recording->mag);
  const Samples3 v_a = calibration->acc.Apply(recording->acc);
  const bool has_time = recording->time.size() > 0;
  std::ostringstream out;
  out.precision(10);
  out << (has_time ? "t," : "")
      << "mx,my,mz,ax,ay,az,field_norm,gravity_norm,angle_deg"
      << (rate->cols() > 0 ? ",gx,gy,gz" : "")
      << (*survey ? ",azimuth_deg,inclination_deg\n" : "\n");
  for (int i = 0; i < v_m.cols(); ++i) {
    if (has_time) out << recording->time[i] << ",";
    const double row[] = {v_m(0, i), v_m(1, i), v_m(2, i),
                          v_a(0, i), v_a(1, i), v_a(2, i),
                          v_m.col(i).norm(), v_a.col(i).norm(),
                          AngleRad(v_m.col(i), v_a.col(i)) * kRadToDeg};
    for (size_t k = 0; k < std::size(row); ++k) {
      out << row[k] << (k + 1 < std::size(row) ? "," : "");
    }
    for (Eigen::Index k = 0; k < rate->rows() && rate->cols() > 0; ++k) {
      out << "," << (*rate)(k, i);
    }
    if (*survey) {
      double azimuth, inclination;
      AzimuthInclinationDeg(
          WorldDirection<double>(v_m.col(i), v_a.col(i),
                                 (*survey)->pointing_axis,
                                 (*survey)->reads_gravity),
          &azimuth, &inclination);
      out << "," << azimuth << "," << inclination;
    }
    out << "\n";
  }
  if (Status s = WriteOutputs({{FLAGS_output, out.str()}}); !s.ok()) {
    return Fail(s);
  }
  return 0;
}

}  // namespace fieldcal::apps
