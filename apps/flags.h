// The tool's flags: every flag is defined in flags.cc and read only there,
// where the options are built, or in the subcommand whose own options they
// are (apply, compare, crlb, export, montecarlo, simulate).
#pragma once

#include <string>
#include <vector>

#include <gflags/gflags.h>

#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/status.h"
#include "fieldcal/io/recording.h"

DECLARE_string(input);
DECLARE_string(acc_input);
DECLARE_string(mag_columns);
DECLARE_string(acc_columns);
DECLARE_string(time_column);
DECLARE_bool(strict_time);
DECLARE_double(acc_time_offset);
DECLARE_string(output);
DECLARE_string(method);
DECLARE_string(gauge);
DECLARE_double(field_norm);
DECLARE_double(gravity_norm);
DECLARE_string(loss);
DECLARE_double(loss_scale);
DECLARE_double(mag_noise);
DECLARE_double(acc_noise);
DECLARE_string(rejected_output);
DECLARE_int32(num_threads);
DECLARE_string(mag_model);
DECLARE_string(acc_model);
DECLARE_string(model);
DECLARE_string(alignment);
DECLARE_bool(timings);
DECLARE_string(manifest);
DECLARE_string(output_dir);
DECLARE_int32(jobs);
DECLARE_bool(resume);
DECLARE_string(summarize);
DECLARE_string(mag_calibration);
DECLARE_string(acc_calibration);
DECLARE_string(prior);
DECLARE_string(robust_init);
DECLARE_string(calibration);
DECLARE_string(calibrations);
DECLARE_string(format);
DECLARE_string(mag_units);
DECLARE_string(acc_units);
DECLARE_string(peer_input);
DECLARE_string(peer_columns);
DECLARE_string(peer_bias_columns);
DECLARE_string(reference_attitude);
DECLARE_string(reference_columns);
DECLARE_string(truth);
DECLARE_string(scenario);
DECLARE_int32(runs);
DECLARE_string(methods);
DECLARE_string(markdown);
DECLARE_bool(known_noise);
DECLARE_bool(correct_bias);
DECLARE_bool(bound);
DECLARE_string(truth_output);
DECLARE_int32(samples);
DECLARE_uint64(seed);
DECLARE_double(angle_deg);
DECLARE_double(tilt_limit_deg);
DECLARE_int32(static_poses);
DECLARE_string(acc_scale_error);
DECLARE_string(trajectory);
DECLARE_string(acc_output);
DECLARE_double(held_fraction);
DECLARE_double(disturbance_fraction);
DECLARE_double(motion_fraction);
DECLARE_bool(random_truth);
DECLARE_bool(select_static);
DECLARE_double(static_window);
DECLARE_double(static_threshold);
DECLARE_double(static_norm_threshold);
DECLARE_string(gyro_columns);
DECLARE_double(gyro_threshold);
DECLARE_bool(average_static);
DECLARE_int32(saturation_repeats);
namespace fieldcal::apps {

/// A noise flag (mag_noise, acc_noise): 0 when unset (calibrate: estimated;
/// crlb: the truth's; simulate: 0.01), else its value, which must be
/// positive and finite: InvalidInput naming the flag.
Status NoiseFromFlag(const char* name, double flag, double* noise);

/// --gyro_model: bias or full, else InvalidInput.
StatusOr<SensorModel> GyroModelFromFlag();

/// The selection flags' names, for the subcommand table.
const std::vector<std::string>& SelectionFlagNames();

/// The recording named by --input, --acc_input, --mag_columns,
/// --acc_columns, --time_column, --strict_time, --acc_time_offset and
/// --gyro_columns.
io::InputOptions InputOptionsFromFlags();

/// --select_static, --static_window, --static_threshold,
/// --static_norm_threshold, --gyro_threshold, --average_static and
/// --saturation_repeats.
StatusOr<SelectionOptions> SelectionOptionsFromFlags();

/// SelectFromRecording() with the selection flags (report, compare).
StatusOr<SampleSelection> SelectFromFlags(const io::Recording& recording);

/// Everything `calibrate` estimates with: the method, norms, gauge, loss,
/// noise, threads, the selection, the models (reading --mag_calibration,
/// --acc_calibration and --prior), the robust start. InvalidInput naming the
/// flag for a bad value.
StatusOr<CalibrationOptions> CalibrationOptionsFromFlags();

}  // namespace fieldcal::apps
