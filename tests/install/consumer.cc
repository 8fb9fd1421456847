// Uses the installed fieldcal as a user's program would: simulate a
// recording, calibrate it with the library's one entry point, write the
// calibration file's JSON. Exits non-zero when the estimate is not near the
// truth.
#include <fieldcal/estimator/pipeline.h>
#include <fieldcal/estimator/simulate.h>
#include <fieldcal/io/result_file.h>

#include <cstdio>

int main() {
  fieldcal::SimulationOptions simulation;
  simulation.samples = 500;
  const fieldcal::Simulation sim = fieldcal::Simulate(simulation);
  fieldcal::Recording recording;
  recording.mag = sim.mag;
  recording.acc = sim.acc;
  fieldcal::CalibrationOptions options;
  options.selection.select_static = false;  // random attitudes, never still
  fieldcal::StatusOr<fieldcal::CalibrationResult> result =
      fieldcal::Calibrate(recording, options);
  if (!result.ok()) {
    std::fprintf(stderr, "%s\n", result.status().message().c_str());
    return 1;
  }
  const double error = (result->calibration.mag.b - sim.truth.mag.b).norm();
  std::printf("%s\nhard-iron error %.2g\n",
              fieldcal::io::ResultToJson(*result, options).dump().c_str(),
              error);
  return error < 0.01 ? 0 : 1;
}
