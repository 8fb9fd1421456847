// Uses the installed fieldcal as a user's program would: simulate a
// recording, calibrate it, write the calibration file's JSON. Exits non-zero
// when the estimate is not near the truth.
#include <fieldcal/estimator/joint.h>
#include <fieldcal/estimator/linear.h>
#include <fieldcal/estimator/simulate.h>
#include <fieldcal/io/calibration_file.h>

#include <cstdio>

int main() {
  fieldcal::SimulationOptions simulation;
  simulation.samples = 500;
  const fieldcal::Simulation sim = fieldcal::Simulate(simulation);
  fieldcal::StatusOr<fieldcal::Calibration> start =
      fieldcal::CalibrateTwoStep(sim.mag, sim.acc, fieldcal::TwoStepOptions());
  if (!start.ok()) return 1;
  fieldcal::StatusOr<fieldcal::JointResult> joint = fieldcal::CalibrateJoint(
      sim.mag, sim.acc, *start, fieldcal::JointOptions());
  if (!joint.ok()) {
    std::fprintf(stderr, "%s\n", joint.status().message().c_str());
    return 1;
  }
  const double error = (joint->calibration.mag.b - sim.truth.mag.b).norm();
  std::printf("%s\nhard-iron error %.2g\n",
              fieldcal::io::CalibrationToJson(joint->calibration).dump().c_str(),
              error);
  return error < 0.01 ? 0 : 1;
}
