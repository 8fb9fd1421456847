// fieldcal apply: a calibration file applied to a recording.
#include <algorithm>
#include <cmath>
#include <iterator>
#include <sstream>

#include <gflags/gflags.h>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/calibration_file.h"

namespace fieldcal::apps {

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
  StatusOr<io::Recording> recording = io::LoadRecording(InputOptionsFromFlags());
  if (!recording.ok()) return Fail(recording.status());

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
