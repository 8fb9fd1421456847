// fieldcal simulate: a synthetic recording with known truth.
#include <cmath>
#include <sstream>
#include <tuple>

#include <gflags/gflags.h>

#include "apps/commands.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/calibration_file.h"
#include "fieldcal/estimator/simulate.h"

namespace fieldcal::apps {
namespace {

constexpr double kDefaultNoise = 0.01;

// --acc_scale_error: three comma-separated numbers.
Status ParseScaleError(const std::string& text, Eigen::Vector3d* error) {
  std::istringstream in(text);
  char comma[2] = {',', ','};
  in >> (*error)[0] >> comma[0] >> (*error)[1] >> comma[1] >> (*error)[2];
  if (in.fail() || comma[0] != ',' || comma[1] != ',' || !(in >> std::ws).eof()) {
    return InvalidInput("--acc_scale_error '" + text +
                        "' must be three numbers, x,y,z");
  }
  return Status::Ok();
}

Status ParseSimulationOptions(SimulationOptions* o) {
  o->samples = FLAGS_samples;
  o->seed = FLAGS_seed;
  for (auto [flag, value, noise] :
       {std::tuple("mag_noise", FLAGS_mag_noise, &o->mag_noise),
        std::tuple("acc_noise", FLAGS_acc_noise, &o->acc_noise)}) {
    if (Status s = NoiseFromFlag(flag, value, noise); !s.ok()) return s;
    if (*noise == 0) *noise = kDefaultNoise;
  }
  o->field_norm = FLAGS_field_norm;
  o->gravity_norm = FLAGS_gravity_norm;
  o->angle_deg = FLAGS_angle_deg;
  o->tilt_limit_deg = FLAGS_tilt_limit_deg;
  o->static_poses = FLAGS_static_poses;
  o->disturbance_fraction = FLAGS_disturbance_fraction;
  o->motion_fraction = FLAGS_motion_fraction;
  o->random_truth = FLAGS_random_truth;
  if (FLAGS_trajectory == "handheld") {
    o->trajectory = Trajectory::kHandheld;
  } else if (FLAGS_trajectory != "independent") {
    return InvalidInput("--trajectory must be independent or handheld, not '" +
                        FLAGS_trajectory + "'");
  }
  if (o->trajectory != Trajectory::kHandheld &&
      !gflags::GetCommandLineFlagInfoOrDie("held_fraction").is_default) {
    return InvalidInput("--held_fraction goes with --trajectory handheld");
  }
  o->held_fraction = FLAGS_held_fraction;
  if (Status s = ParseScaleError(FLAGS_acc_scale_error, &o->acc_scale_error);
      !s.ok()) {
    return s;
  }
  return o->Check();
}

// The pairs; a hand-held trajectory's with its times and whether each was
// held still.
std::string SimulationCsv(const Simulation& sim) {
  std::ostringstream out;
  out.precision(17);
  out << "t,mx,my,mz,ax,ay,az,qw,qx,qy,qz" << (sim.pose.empty() ? "" : ",pose")
      << (sim.still.empty() ? "" : ",still") << "\n";
  for (int i = 0; i < sim.mag.cols(); ++i) {
    const Eigen::Quaterniond& q = sim.attitude[i];
    out << (sim.time.size() ? sim.time[i] : i * 0.01) << "," << sim.mag(0, i)
        << "," << sim.mag(1, i) << ","
        << sim.mag(2, i) << "," << sim.acc(0, i) << "," << sim.acc(1, i)
        << "," << sim.acc(2, i) << "," << q.w() << "," << q.x() << ","
        << q.y() << "," << q.z();
    if (!sim.pose.empty()) out << "," << sim.pose[i];
    if (!sim.still.empty()) out << "," << int{sim.still[i]};
    out << "\n";
  }
  return out.str();
}

std::string InertialCsv(const InertialStream& inertial) {
  std::ostringstream out;
  out.precision(17);
  out << "t,ax,ay,az,gx,gy,gz\n";
  for (int k = 0; k < inertial.acc.cols(); ++k) {
    out << inertial.time[k];
    for (const Samples3* s : {&inertial.acc, &inertial.gyro}) {
      for (int r = 0; r < 3; ++r) out << "," << (*s)(r, k);
    }
    out << "\n";
  }
  return out.str();
}

}  // namespace

int RunSimulate() {
  SimulationOptions options;
  if (Status s = ParseSimulationOptions(&options); !s.ok()) return Fail(s);
  if (FLAGS_output.empty()) return Fail(InvalidInput("--output is required"));
  if (FLAGS_acc_output.empty() != (options.trajectory != Trajectory::kHandheld)) {
    return Fail(InvalidInput("--acc_output goes with --trajectory handheld, "
                             "which needs it"));
  }
  const Simulation sim = Simulate(options);
  if (!sim.mag.allFinite() || !sim.acc.allFinite()) {
    return Fail(InvalidInput("the simulated readings overflow: choose a "
                             "smaller --field_norm, --gravity_norm or noise"));
  }
  std::vector<io::OutputFile> outputs = {{FLAGS_output, SimulationCsv(sim)}};
  if (!FLAGS_acc_output.empty()) {
    outputs.push_back({FLAGS_acc_output, InertialCsv(sim.inertial)});
  }
  if (!FLAGS_truth_output.empty()) {
    outputs.push_back(
        {FLAGS_truth_output, io::TruthToJson(sim).dump(2) + "\n"});
  }
  if (Status s = WriteOutputs(outputs); !s.ok()) return Fail(s);
  return 0;
}

}  // namespace fieldcal::apps
