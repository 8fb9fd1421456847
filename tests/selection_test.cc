// Sample selection: still and moving segments, gyroscope, clipped readings,
// flags carried between streams, averaging of static intervals.
#include "fieldcal/estimator/selection.h"

#include <gtest/gtest.h>

#include <random>

#include "fieldcal/estimator/pipeline.h"
#include "fieldcal/estimator/simulate.h"
#include "tests/testing.h"

namespace fieldcal {
namespace {

constexpr double kGravity = 9.80665;
constexpr double kRate = 100.0;          // samples per second
constexpr double kSegmentSeconds = 2.0;  // still, then moving, in turn
constexpr int kSegments = 8;

// An accelerometer recording alternating still segments (gravity at a new
// attitude, sensor noise) and moving ones (attitude sweeping, accelerations
// of a few m/s^2), with times; segment k is still when k is even.
struct Recording {
  Samples3 acc;
  Samples3 gyro;
  Eigen::VectorXd time;
  std::vector<int> segment;
};

Recording MakeRecording(uint64_t seed) {
  std::mt19937_64 rng(seed);  // seeded: the test is repeatable
  std::normal_distribution<double> normal;
  const int per_segment = static_cast<int>(kRate * kSegmentSeconds);
  const int n = per_segment * kSegments;
  Recording r;
  r.acc.resize(3, n);
  r.gyro.resize(3, n);
  r.time.resize(n);
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  for (int i = 0; i < n; ++i) {
    const int k = i / per_segment;
    const bool still = k % 2 == 0;
    if (i % per_segment == 0 && still) {
      up = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    }
    r.time[i] = i / kRate;
    r.segment.push_back(k);
    Eigen::Vector3d a = kGravity * up;
    Eigen::Vector3d w = Eigen::Vector3d::Zero();
    if (!still) {
      const double phase = 2 * M_PI * 1.5 * r.time[i];
      a += 3.0 * Eigen::Vector3d(std::sin(phase), std::cos(phase), 0.5);
      w = Eigen::Vector3d(1.0, 0.5, -0.3) * std::cos(phase);
    }
    r.acc.col(i) =
        a + 0.02 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    r.gyro.col(i) =
        w + 0.005 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  }
  return r;
}

// The detector set for poses held on purpose (half-second windows, 0.02 g).
StaticDetectorOptions HeldPoses() {
  StaticDetectorOptions options;
  options.window_seconds = 0.5;
  options.window_samples = 51;
  options.stddev_threshold = 0.02;
  return options;
}

// Every sample of a still segment farther than `margin` samples from its
// ends is flagged still; no sample of a moving segment is.
void ExpectSegmentFlags(const Recording& r, const StaticDetection& d,
                        int margin) {
  const int per_segment = static_cast<int>(kRate * kSegmentSeconds);
  for (int i = 0; i < r.acc.cols(); ++i) {
    const int k = r.segment[i];
    const int offset = i - k * per_segment;
    if (k % 2 == 1) {
      EXPECT_FALSE(d.still[i]) << "moving sample " << i << " flagged still";
    } else if (offset >= margin && offset < per_segment - margin) {
      EXPECT_TRUE(d.still[i]) << "still sample " << i << " flagged moving";
    }
  }
  EXPECT_EQ(d.intervals.size(), size_t(kSegments / 2));
}

TEST(DetectStatic, FindsStillSegmentsWithTimes) {
  const Recording r = MakeRecording(1);
  const StatusOr<StaticDetection> d =
      DetectStatic(r.acc, r.time, nullptr, HeldPoses());
  ASSERT_TRUE(d.ok()) << d.status().message();
  EXPECT_NEAR(d->reference_norm, kGravity, 0.01);
  // Half a window at each end sees the motion next door.
  ExpectSegmentFlags(r, *d, static_cast<int>(kRate * 0.25) + 1);
}

TEST(DetectStatic, FindsStillSegmentsWithoutTimes) {
  const Recording r = MakeRecording(2);
  const StatusOr<StaticDetection> d =
      DetectStatic(r.acc, Eigen::VectorXd(), nullptr, HeldPoses());
  ASSERT_TRUE(d.ok()) << d.status().message();
  ExpectSegmentFlags(r, *d, 26);
}

TEST(DetectStatic, RawUnitsDoNotMatter) {
  Recording r = MakeRecording(3);
  r.acc /= kGravity;  // in g
  const StatusOr<StaticDetection> d =
      DetectStatic(r.acc, r.time, nullptr, HeldPoses());
  ASSERT_TRUE(d.ok()) << d.status().message();
  EXPECT_NEAR(d->reference_norm, 1.0, 1e-3);
  ExpectSegmentFlags(r, *d, static_cast<int>(kRate * 0.25) + 1);
}

TEST(DetectStatic, SteadyPushIsNotStill) {
  Recording r = MakeRecording(4);
  // A constant upward push of 2 m/s^2 (0.2 g) over the first still
  // segment, an accelerating lift: no variance, but the norm is off.
  const int per_segment = static_cast<int>(kRate * kSegmentSeconds);
  const Eigen::Vector3d up = r.acc.col(0).normalized();
  for (int i = 0; i < per_segment; ++i) r.acc.col(i) += 2.0 * up;
  const StatusOr<StaticDetection> d =
      DetectStatic(r.acc, r.time, nullptr, HeldPoses());
  ASSERT_TRUE(d.ok()) << d.status().message();
  for (int i = 0; i < per_segment; ++i) EXPECT_FALSE(d->still[i]) << i;
  EXPECT_EQ(d->intervals.size(), size_t(kSegments / 2 - 1));
}

TEST(DetectStatic, GyroscopeSeesRotationAboutGravity) {
  Recording r = MakeRecording(5);
  // Turning about the vertical leaves the accelerometer unchanged.
  const int per_segment = static_cast<int>(kRate * kSegmentSeconds);
  for (int i = 0; i < per_segment; ++i)
    r.gyro.col(i) += 0.5 * r.acc.col(i) / kGravity;
  const StatusOr<StaticDetection> without =
      DetectStatic(r.acc, r.time, nullptr, HeldPoses());
  const StatusOr<StaticDetection> with =
      DetectStatic(r.acc, r.time, &r.gyro, HeldPoses());
  ASSERT_TRUE(without.ok() && with.ok());
  EXPECT_TRUE(without->still[per_segment / 2]);
  EXPECT_FALSE(with->still[per_segment / 2]);
  EXPECT_TRUE(with->still[2 * per_segment + per_segment / 2]);
}

// A raw rate off by a constant bias beyond the threshold (a phone's raw
// gyroscope) does not make a still pose a turning one.
TEST(DetectStatic, GyroscopeBiasIsNotRotation) {
  Recording r = MakeRecording(5);
  r.gyro.colwise() += Eigen::Vector3d(0.15, -0.1, 0.05);
  const StatusOr<StaticDetection> d =
      DetectStatic(r.acc, r.time, &r.gyro, HeldPoses());
  ASSERT_TRUE(d.ok()) << d.status().message();
  ExpectSegmentFlags(r, *d, static_cast<int>(0.3 * kRate));
}

TEST(DetectStatic, RefusesBadInput) {
  const Recording r = MakeRecording(6);
  StaticDetectorOptions options = HeldPoses();
  options.stddev_threshold = 0.0;
  EXPECT_EQ(DetectStatic(r.acc, r.time, nullptr, options).status().code(),
            StatusCode::kInvalidInput);
  Eigen::VectorXd backwards = r.time;
  backwards[10] = backwards[9];
  EXPECT_EQ(
      DetectStatic(r.acc, backwards, nullptr, HeldPoses()).status().code(),
      StatusCode::kInvalidInput);
  EXPECT_EQ(
      DetectStatic(r.acc, r.time.head(5), nullptr, HeldPoses()).status().code(),
      StatusCode::kInvalidInput);
}

// A gyroscope whose readings never change (dead, or a column of zeros)
// would call every sample still: refused, whatever its constant.
TEST(DetectStatic, RefusesAGyroscopeThatNeverChanges) {
  const Recording r = MakeRecording(6);
  for (const Eigen::Vector3d& rate :
       {Eigen::Vector3d::Zero().eval(), Eigen::Vector3d(0.01, 0, -0.02)}) {
    const Samples3 dead = rate.replicate(1, r.acc.cols());
    const StatusOr<StaticDetection> d =
        DetectStatic(r.acc, r.time, &dead, HeldPoses());
    ASSERT_FALSE(d.ok());
    EXPECT_EQ(d.status().code(), StatusCode::kInvalidInput);
    EXPECT_NE(d.status().message().find("never change"), std::string::npos)
        << d.status().message();
  }
}

TEST(IntervalsFromFlags, DropsShortRuns) {
  const std::vector<bool> flags = {1, 1, 0, 1, 1, 1, 0, 0, 1};
  const std::vector<StaticInterval> runs = IntervalsFromFlags(flags, 2);
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].begin, 0);
  EXPECT_EQ(runs[0].end, 2);
  EXPECT_EQ(runs[1].begin, 3);
  EXPECT_EQ(runs[1].end, 6);
}

TEST(DetectSaturation, FlagsRepeatedExtremesOnly) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  Samples3 raw(3, 500);
  for (int i = 0; i < raw.cols(); ++i) {
    raw.col(i) = 5.0 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  }
  EXPECT_EQ(DetectSaturation(raw, SaturationOptions()).count(), 0)
      << "continuous readings repeat their extremes once";
  // Clip axis 1 at +8 and axis 2 at -9.
  for (int i = 0; i < raw.cols(); ++i) {
    raw(1, i) = std::min(raw(1, i), 8.0);
    raw(2, i) = std::max(raw(2, i), -9.0);
  }
  for (int i : {3, 50, 51, 52, 400}) raw(1, i) = 8.0;
  for (int i : {7, 8, 9, 10, 11, 12}) raw(2, i) = -9.0;
  const SaturationDetection d = DetectSaturation(raw, SaturationOptions());
  EXPECT_EQ(d.per_axis[0], 0);
  EXPECT_GE(d.per_axis[1], 5);
  EXPECT_GE(d.per_axis[2], 6);
  for (int i = 0; i < raw.cols(); ++i) {
    EXPECT_EQ(d.saturated[i], raw(1, i) == 8.0 || raw(2, i) == -9.0) << i;
  }
}

TEST(FlagsAtTimes, FlagsEitherInterpolationNeighbour) {
  const std::vector<bool> flags = {false, true, false, false};
  Eigen::VectorXd source(4), time(6);
  source << 0.0, 1.0, 2.0, 3.0;
  time << -1.0, 0.0, 0.5, 2.0, 2.5, 4.0;
  EXPECT_EQ(FlagsAtTimes(flags, source, time),
            (std::vector<bool>{false, false, true, false, false, false}));
  time << 0.9, 1.0, 1.5, 2.0, 3.0, 3.5;
  EXPECT_EQ(FlagsAtTimes(flags, source, time),
            (std::vector<bool>{true, true, true, false, false, false}));
}

TEST(SelectSamples, AveragesIntervalsIntoPoses) {
  Samples3 mag(3, 6), acc(3, 6);
  for (int i = 0; i < 6; ++i) {
    mag.col(i) = Eigen::Vector3d::Constant(i);
    acc.col(i) = Eigen::Vector3d::Constant(10 + i);
  }
  const std::vector<bool> keep = {true, true, true, false, true, true};
  const std::vector<bool> used = {false, true, true, true, true, false};
  const std::vector<StaticInterval> intervals = {{1, 5}};
  const SelectedSamples plain =
      SelectSamples(mag, acc, keep, used, intervals, false);
  EXPECT_EQ(plain.source, (std::vector<int>{0, 1, 2, 4, 5}));
  EXPECT_EQ(plain.acc_used,
            (std::vector<bool>{false, true, true, true, false}));
  const SelectedSamples averaged =
      SelectSamples(mag, acc, keep, used, intervals, true);
  // Samples 1, 2 and 4 (3 is dropped) become one pose.
  ASSERT_EQ(averaged.mag.cols(), 3);
  EXPECT_EQ(averaged.source, (std::vector<int>{0, 1, 5}));
  EXPECT_EQ(averaged.acc_used, (std::vector<bool>{false, true, false}));
  EXPECT_DOUBLE_EQ(averaged.mag(0, 1), (1.0 + 2.0 + 4.0) / 3.0);
  EXPECT_DOUBLE_EQ(averaged.acc(2, 1), 10.0 + (1.0 + 2.0 + 4.0) / 3.0);
  EXPECT_EQ(averaged.num_acc_used(), 1);
}

// The still samples of a simulation of static poses calibrated by default,
// and how many of the truly still and of the jolted (sim.outlier) ones it
// kept.
struct Kept {
  int first = 0;  ///< still samples of the first (raw) selection
  int still = 0, kept = 0, jolts = 0, jolts_kept = 0;
  Calibration calibration;
};
Kept CalibrateAndCount(const Simulation& sim) {
  StatusOr<CalibrationResult> result =
      testing::CalibrateUnitNorms(RecordingOf(sim));
  EXPECT_TRUE(result.ok()) << result.status().message();
  Kept k;
  if (!result.ok()) return k;
  k.first = result->first_num_still.value_or(result->selection.num_still);
  k.calibration = result->calibration;
  // The simulation jumps from pose to pose: a sample whose 11-sample window
  // (the detector's without times) spans two poses cannot be seen still.
  const int n = static_cast<int>(sim.pose.size());
  for (int i = 5; i + 5 < n; ++i) {
    const bool selected = result->selection.still[i];
    if (sim.outlier[i]) {
      ++k.jolts;
      k.jolts_kept += selected;
    } else if (sim.pose[i - 5] == sim.pose[i + 5]) {
      ++k.still;
      k.kept += selected;
    }
  }
  return k;
}

// The simulation of 30 poses of 50 samples with one accelerometer sample of
// each pose, its middle one, jolted (sim.outlier).
Simulation WithAJoltInEachPose(Simulation sim) {
  for (int i = 25; i < sim.acc.cols(); i += 50) {
    sim.acc.col(i) += Eigen::Vector3d(0.3, -0.2, 0.25);
    sim.outlier[i] = true;
  }
  return sim;
}

// 30 poses held on purpose with an accelerometer whose scales are off by up
// to 20 %: the raw norm test fails most poses; judged again through the
// first fit's accelerometer nearly every still sample is kept. With a jolt
// in each pose no jolt is let in.
TEST(Reselection, KeepsStillPosesOfAnUncalibratedAccelerometer) {
  SimulationOptions options =
      testing::Sim().Samples(1500).StaticPoses(30).Seed(5);
  options.acc_scale_error = Eigen::Vector3d(0.20, -0.15, 0.10);
  const Simulation sim = Simulate(options);
  const Kept held = CalibrateAndCount(sim);
  EXPECT_LT(held.first, 0.8 * held.still) << held.first << " of " << held.still;
  EXPECT_GE(held.kept, 0.95 * held.still) << held.kept << " of " << held.still;

  const Kept jolted = CalibrateAndCount(WithAJoltInEachPose(sim));
  EXPECT_EQ(jolted.jolts, 30);
  EXPECT_EQ(jolted.jolts_kept, 0);
}

// Scales off by 20 % on every axis: so few poses pass the raw norm test
// that on them the full fit often does not converge, or the model choice
// holds the accelerometer at K = I. Judged through the accelerometer's own
// fit to the poses still by the window's spread alone, the full models
// follow, and a jolt in each pose is still refused.
TEST(Reselection, PosesTooFewToFitAreJudgedByTheirSpreadAlone) {
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    SimulationOptions options =
        testing::Sim().Samples(1500).StaticPoses(30).Seed(seed);
    options.acc_scale_error = Eigen::Vector3d(0.20, -0.20, 0.20);
    const Simulation sim = Simulate(options);
    const Kept held = CalibrateAndCount(sim);
    EXPECT_LT(held.first, 0.8 * held.still);
    EXPECT_GE(held.kept, 0.95 * held.still) << held.kept << " of " << held.still;
    EXPECT_EQ(held.calibration.acc_model, SensorModel::kFull);
    // The scales (of K^-1, raw per output unit) are found to 1 %.
    const Eigen::Vector3d scales = held.calibration.acc.K.inverse().diagonal();
    const Eigen::Vector3d truth = sim.truth.acc.K.inverse().diagonal();
    EXPECT_LT((scales - truth).cwiseAbs().maxCoeff(), 0.01)
        << scales.transpose() << " against " << truth.transpose();
    // A jolt in each pose is never let in.
    const Kept with_jolts = CalibrateAndCount(WithAJoltInEachPose(sim));
    EXPECT_EQ(with_jolts.jolts, 30);
    EXPECT_EQ(with_jolts.jolts_kept, 0);
    EXPECT_EQ(with_jolts.calibration.acc_model, SensorModel::kFull);
  }
}

}  // namespace
}  // namespace fieldcal
