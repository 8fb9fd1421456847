#include "fieldcal/estimator/sample_selection.h"

#include <algorithm>

namespace fieldcal {
namespace {

// Fewest still samples and intervals the selection must find, else every
// sample is used: the accelerometer's 12 parameters and the angle need a
// dozen attitudes.
constexpr int kMinStillSamples = 30;
constexpr int kMinStaticIntervals = 12;

// The accelerometer (and gyroscope) at their own rate.
const InertialStream& StreamOf(const Recording& recording,
                               InertialStream* own) {
  if (recording.inertial.acc.size() > 0) return recording.inertial;
  own->acc = recording.acc;
  own->time = recording.time;
  return *own;
}

// Flags of the accelerometer's stream at the recording's samples (the same
// when the stream is the recording's own).
std::vector<bool> AtRecording(const std::vector<bool>& flags,
                              const InertialStream& stream,
                              const Recording& recording) {
  if (stream.time.size() == 0 || recording.time.size() == 0) return flags;
  return FlagsAtTimes(flags, stream.time, recording.time);
}

std::vector<bool> Not(std::vector<bool> flags) {
  flags.flip();
  return flags;
}

std::vector<bool> And(const std::vector<bool>& a, const std::vector<bool>& b) {
  std::vector<bool> out(a.size());
  for (size_t i = 0; i < a.size(); ++i) out[i] = a[i] && b[i];
  return out;
}

int Count(const std::vector<bool>& flags) {
  return static_cast<int>(std::count(flags.begin(), flags.end(), true));
}

// Clipped readings of both sensors, per recording sample, and of the
// gyroscope, per reading.
void DetectClipped(const Recording& recording, const InertialStream& stream,
                   int min_repeats, SampleSelection* s) {
  const int n = static_cast<int>(recording.mag.cols());
  s->mag_saturated.assign(n, false);
  s->acc_saturated.assign(n, false);
  if (min_repeats > 0) {
    SaturationOptions saturation;
    saturation.min_repeats = min_repeats;
    s->mag_saturated = DetectSaturation(recording.mag, saturation).saturated;
    s->acc_saturated =
        AtRecording(DetectSaturation(stream.acc, saturation).saturated,
                    stream, recording);
    const Samples3& gyro = recording.inertial.gyro;
    if (gyro.cols() > 0) {
      s->gyro_saturated = DetectSaturation(gyro, saturation).saturated;
    }
  }
  for (int i = 0; i < n; ++i) {
    s->num_saturated += s->mag_saturated[i] || s->acc_saturated[i];
  }
}

}  // namespace

Status SelectionOptions::Check() const {
  if (saturation_repeats < 0) {
    return InvalidInput("--saturation_repeats must be >= 0 (0: off)");
  }
  return Status::Ok();
}

int SampleSelection::num_used() const {
  return static_cast<int>(
      std::count(mag_saturated.begin(), mag_saturated.end(), false));
}

StatusOr<SampleSelection> SelectFromRecording(const Recording& recording,
                                              const SelectionOptions& given) {
  if (Status s = given.Check(); !s.ok()) return s;
  // Survey shots are each a still reading of their own; a group rolled
  // about one axis repeats that axis' extreme reading without clipping it.
  SelectionOptions options = given;
  if (!recording.group.empty()) {
    options.select_static = false;
    options.saturation_repeats = 0;
  }
  InertialStream own;
  const InertialStream& stream = StreamOf(recording, &own);
  SampleSelection s;
  DetectClipped(recording, stream, options.saturation_repeats, &s);

  Samples3 calibrated;
  if (options.acc_calibration) {
    calibrated = options.acc_calibration->Apply(stream.acc);
  }
  const Samples3& judged = options.acc_calibration ? calibrated : stream.acc;
  // Still at a recording sample: every accelerometer sample it is
  // interpolated from is still.
  const auto detect = [&](bool with_gyro) -> Status {
    StatusOr<StaticDetection> detection = DetectStatic(
        judged, stream.time, with_gyro ? &stream.gyro : nullptr,
        options.detector);
    if (!detection.ok()) return detection.status();
    s.still = And(Not(AtRecording(Not(detection->still), stream, recording)),
                  Not(s.acc_saturated));
    s.intervals = IntervalsFromFlags(s.still, 1);
    s.num_still = Count(s.still);
    return Status::Ok();
  };
  const auto too_few = [&] {
    return s.num_still < kMinStillSamples ||
           static_cast<int>(s.intervals.size()) < kMinStaticIntervals;
  };
  const bool gyro = stream.gyro.size() != 0;
  if (Status st = detect(gyro); !st.ok()) return st;
  // A recording that never stops turning (hand-held calibration motion)
  // has no sample still by the gyroscope; its slow turning points, still by
  // the accelerometer's tests, are then the best there is, as without a
  // gyroscope.
  if (options.select_static && gyro && too_few()) {
    const std::string by_gyro =
        std::to_string(s.num_still) + " in " +
        std::to_string(s.intervals.size()) + " intervals";
    if (Status st = detect(false); !st.ok()) return st;
    if (!too_few()) {
      s.note = "the recording never stops turning: the gyroscope's test "
               "left " + by_gyro + " still, so the accelerometer's alone "
               "chose the still samples";
    }
  }

  std::vector<bool> acc_used = Not(s.acc_saturated);
  if (options.select_static) {
    if (too_few()) {
      s.fell_back = true;
      s.note = "static selection found " + std::to_string(s.num_still) +
               " still samples in " + std::to_string(s.intervals.size()) +
               " intervals (fewer than " + std::to_string(kMinStillSamples) +
               " in " + std::to_string(kMinStaticIntervals) +
               "): the gravity residuals use every sample, motion included";
    } else {
      acc_used = s.still;
    }
  }
  s.averaged = options.select_static && options.average_static && !s.fell_back;
  s.fit = SelectSamples(recording.mag, recording.acc, Not(s.mag_saturated),
                        acc_used, s.intervals, s.averaged);
  return s;
}

}  // namespace fieldcal
