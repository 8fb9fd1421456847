#include "apps/commands.h"

#include <cmath>
#include <iostream>

#include "apps/flags.h"
#include "apps/interrupt.h"

namespace fieldcal::apps {

int Fail(const Status& status) {
  std::cerr << "fieldcal: " << status.message() << "\n";
  switch (status.code()) {
    case StatusCode::kOk:
      return 0;
    case StatusCode::kInvalidInput:
      return kExitBadInput;
    case StatusCode::kDegenerate:
      return kExitDegenerate;
    case StatusCode::kFitFailed:
      return kExitFitFailed;
    case StatusCode::kIoError:
      return kExitIoError;
    case StatusCode::kCancelled:
      return InterruptExitCode();
  }
  return kExitUsage;
}

Status CheckFiniteReadings(const Calibration& c,
                           const io::Recording& recording) {
  const Samples3 v_m = c.mag.Apply(recording.mag);
  const Samples3 v_a = c.acc.Apply(recording.acc);
  for (int i = 0; i < v_m.cols(); ++i) {
    if (!std::isfinite(recording.mag.col(i).norm()) ||
        !std::isfinite(recording.acc.col(i).norm()) ||
        !std::isfinite(v_m.col(i).norm()) || !std::isfinite(v_a.col(i).norm())) {
      return InvalidInput(
          FLAGS_input + ":" + std::to_string(recording.mag_lines[i]) +
          ": the calibrated reading overflows (raw values too large)");
    }
  }
  return Status::Ok();
}

}  // namespace fieldcal::apps
