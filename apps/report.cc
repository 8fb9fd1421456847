// fieldcal report: a calibration file and a recording in, one self-contained
// HTML page out (apps/report/page.h).
#include <gflags/gflags.h>

#include <cmath>

#include "apps/commands.h"
#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/calibration_file.h"
#include "apps/report/page.h"
#include "apps/flags.h"
#include "apps/interrupt.h"
#include "fieldcal/estimator/joint_cost.h"
#include "fieldcal/estimator/robust.h"

DECLARE_string(calibration);
DECLARE_string(output);
DECLARE_string(input);

namespace fieldcal::apps {
namespace {

// MadSigma of the values; 1 when there are none.
double RobustScale(const std::vector<double>& values) {
  if (values.empty()) return 1.0;
  return MadSigma(Eigen::Map<const Eigen::VectorXd>(
      values.data(), static_cast<Eigen::Index>(values.size())));
}

// Noise levels from the file, else from the residuals (the normalised
// residual with unit sigma is in raw units).
void SetNoise(const SelectedSamples& fit, report::ReportInput* in) {
  const nlohmann::json& file = in->file;
  if (file.contains("noise") && file["noise"].is_object() &&
      file["noise"].value("mag", 0.0) > 0 &&
      file["noise"].value("acc", 0.0) > 0) {
    in->mag_noise = file["noise"]["mag"].get<double>();
    in->acc_noise = file["noise"]["acc"].get<double>();
    in->noise_from_file = true;
    return;
  }
  const NoiseModel unit{1.0, 1.0, in->calibration.field_norm,
                        in->calibration.gravity_norm};
  const Eigen::Matrix<double, 3, Eigen::Dynamic> r =
      NormalizedResiduals(fit.mag, fit.acc, in->calibration, unit);
  std::vector<double> field, gravity;
  for (int i = 0; i < r.cols(); ++i) {
    field.push_back(r(kFieldNorm, i));
    if (fit.acc_used[i]) gravity.push_back(r(kGravityNorm, i));
  }
  in->mag_noise = std::max(1e-12, RobustScale(field));
  in->acc_noise = std::max(1e-12, RobustScale(gravity));
}

}  // namespace

int RunReport() {
  if (FLAGS_calibration.empty() || FLAGS_input.empty() ||
      FLAGS_output.empty()) {
    return Fail(
        InvalidInput("report needs --calibration, --input and --output"));
  }
  StatusOr<nlohmann::json> file = io::ReadJsonFile(FLAGS_calibration);
  if (!file.ok()) return Fail(file.status());
  StatusOr<Calibration> calibration =
      io::CalibrationFromJson(*file, FLAGS_calibration);
  if (!calibration.ok()) return Fail(calibration.status());
  StatusOr<std::optional<Uncertainty>> uncertainty =
      io::UncertaintyFromJson(*file, FLAGS_calibration);
  if (!uncertainty.ok()) return Fail(uncertainty.status());
  const io::InputOptions input = InputOptionsFromFlags();
  StatusOr<io::Recording> recording = io::LoadRecording(input);
  if (!recording.ok()) return Fail(recording.status());
  // The page plots the raw readings as well as the calibrated ones.
  if (Status s = CheckFiniteReadings(*calibration, *recording); !s.ok()) {
    return Fail(s);
  }
  StatusOr<SampleSelection> selection = SelectFromFlags(*recording);
  if (!selection.ok()) return Fail(selection.status());
  const SelectedSamples& fit = selection->fit;
  if (fit.mag.cols() == 0)
    return Fail(InvalidInput(FLAGS_input + ": no samples"));

  report::ReportInput in;
  in.calibration_path = FLAGS_calibration;
  in.input_path = FLAGS_input;
  in.file = *file;
  in.calibration = *calibration;
  in.uncertainty = *uncertainty;
  if (in.uncertainty &&
      in.uncertainty->names !=
          CalibrationBlocks::FromCalibration(in.calibration).Names()) {
    in.uncertainty.reset();  // another gauge's parameters: not shown
  }
  in.recording = &*recording;
  in.selection = &*selection;
  SetNoise(fit, &in);
  int rejected = 0;
  if (in.file.contains("samples") && in.file["samples"].is_object()) {
    rejected = in.file["samples"].value("rejected", 0) +
               in.file["samples"].value("init_rejected", 0);
  }
  in.diagnosis =
      DiagnoseFit(*selection, {}, in.calibration,
                  in.uncertainty ? &*in.uncertainty : nullptr, rejected);
  if (Status s =
          WriteOutputs({{FLAGS_output, report::RenderReport(in)}});
      !s.ok()) {
    return Fail(s);
  }
  return 0;
}

}  // namespace fieldcal::apps
