#include "fieldcal/estimator/diagnosis.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

#include "fieldcal/estimator/linear.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/sample_selection.h"

namespace fieldcal {
namespace {

// Advice when parameters are weak, whatever the motion.
const char* FewerParameters(const DiagnosisOptions& options) {
  return options.offer_model_choice
             ? "or estimate fewer parameters: --model auto keeps what the "
               "data determines; --acc_model bias --acc_calibration FILE "
               "holds a factory matrix"
             : "or estimate fewer parameters: --mag_model and --acc_model "
               "name smaller models; --acc_model bias --acc_calibration "
               "FILE holds a factory matrix";
}
const char* const kAxes[3] = {"x", "y", "z"};

std::string Printf(const char* format, double a, double b = 0.0) {
  char text[160];
  std::snprintf(text, sizeof text, format, a, b);
  return text;
}

// "+z", or "between +x and -z" when two components are comparable.
std::string DirectionName(const Eigen::Vector3d& d) {
  int order[3] = {0, 1, 2};
  std::sort(order, order + 3,
            [&](int a, int b) { return std::abs(d[a]) > std::abs(d[b]); });
  const auto axis = [&](int i) {
    return std::string(d[i] < 0 ? "-" : "+") + kAxes[i];
  };
  if (std::abs(d[order[1]]) > 0.5 * std::abs(d[order[0]])) {
    return "between " + axis(order[0]) + " and " + axis(order[1]);
  }
  return axis(order[0]);
}

// The two axes other than `axis`, as "y and z".
std::string OtherAxes(int axis) {
  return std::string(kAxes[(axis + 1) % 3]) + " and " + kAxes[(axis + 2) % 3];
}

std::string AxisAdvice(bool mag, int axis) {
  if (mag) {
    return "rotate about the " + OtherAxes(axis) +
           " axes so the magnetometer's " + kAxes[axis] +
           " axis points along and against the field";
  }
  if (axis == 2) {
    return "tilt further from level: hold the board with its z axis up, on "
           "its sides and upside down";
  }
  return std::string("turn the board so its ") + kAxes[axis] +
         " axis points up and then down (rotate about the " + OtherAxes(axis) +
         " axes)";
}

std::string GapAdvice(bool mag, const Eigen::Vector3d& direction) {
  if (mag) {
    return "point the board's " + DirectionName(direction) +
           " direction along the field";
  }
  return "hold the board still with its " + DirectionName(direction) +
         " direction pointing up";
}

// Advice for a parameter named as CalibrationBlocks::Names() does.
std::string ParameterAdvice(const std::string& name) {
  const bool mag = name.rfind("mag.", 0) == 0;
  if (name.size() == 7 && name[4] == 'K') {  // "mag.Krc"
    const int row = name[5] - '0', col = name[6] - '0';
    if (row == col) return AxisAdvice(mag, col);
    return std::string("include attitudes with the ") +
           (mag ? "field" : "vertical") + " between the " + kAxes[row] +
           " and " + kAxes[col] + " axes; " + AxisAdvice(mag, col);
  }
  if (name.size() == 6 && name[4] == 'b') return AxisAdvice(mag, name[5] - '0');
  return "hold the board still in more attitudes, far apart";
}

double MeanGain(const Eigen::Matrix3d& K) {
  return K.diagonal().cwiseAbs().mean();
}

// Unit vectors of the non-zero columns.
std::vector<Eigen::Vector3d> Directions(const Samples3& vectors) {
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < vectors.cols(); ++i) {
    const double norm = vectors.col(i).norm();
    if (norm > 0 && std::isfinite(norm)) out.push_back(vectors.col(i) / norm);
  }
  return out;
}

// Unit vectors in slices of height z, to find the nearest to a direction
// without looking at every one: a vector at polar angle theta is at least
// |theta - theta_c| from a centre at theta_c, so the search goes outward
// from the centre's slice and stops on each side at the first slice whose
// nearest height gives a bound below the best cosine found (with a margin far
// above rounding, so that the maximum is the number a look at every vector
// gives).
class DirectionsByHeight {
 public:
  explicit DirectionsByHeight(const std::vector<Eigen::Vector3d>& directions)
      : first_(kSlices + 1, 0), sorted_(directions.size()) {
    for (const Eigen::Vector3d& d : directions) ++first_[SliceOf(d.z()) + 1];
    for (int k = 0; k < kSlices; ++k) first_[k + 1] += first_[k];
    std::vector<size_t> next(first_.begin(), first_.end() - 1);
    for (const Eigen::Vector3d& d : directions) sorted_[next[SliceOf(d.z())]++] = d;
  }

  /// max over the vectors of centre . d; -1 if there are none.
  double NearestCos(const Eigen::Vector3d& centre) const {
    constexpr double kMargin = 1e-9;
    const double z = centre.z(), r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const int home = SliceOf(z);
    double best = -1.0;
    // Slice k's nearest height to z gives cos(theta_c - theta) at most.
    const auto search = [&](int k) {
      const double h = std::clamp(z, -1.0 + 2.0 * k / kSlices,
                                  -1.0 + 2.0 * (k + 1) / kSlices);
      if (z * h + r * std::sqrt(std::max(0.0, 1.0 - h * h)) + kMargin < best) {
        return false;
      }
      for (size_t i = first_[k]; i < first_[k + 1]; ++i) {
        best = std::max(best, centre.dot(sorted_[i]));
      }
      return true;
    };
    for (int k = home; k < kSlices && search(k); ++k) {
    }
    for (int k = home - 1; k >= 0 && search(k); --k) {
    }
    return best;
  }

 private:
  static constexpr int kSlices = 256;
  static int SliceOf(double z) {
    return std::clamp(static_cast<int>((z + 1.0) / 2.0 * kSlices), 0,
                      kSlices - 1);
  }

  std::vector<size_t> first_;  // slice k holds sorted_[first_[k], first_[k+1])
  std::vector<Eigen::Vector3d> sorted_;
};

int CellOf(const Eigen::Vector3d& d, int bands, int sectors) {
  const int band = std::clamp(int((d.z() + 1.0) / 2.0 * bands), 0, bands - 1);
  double azimuth = std::atan2(d.y(), d.x());
  if (azimuth < 0) azimuth += 2 * M_PI;
  const int sector =
      std::clamp(int(azimuth / (2 * M_PI) * sectors), 0, sectors - 1);
  return band * sectors + sector;
}

// Level of a "smaller is better" criterion.
Verdict LevelBelow(double value, double good, double usable) {
  if (value <= good) return Verdict::kGood;
  return value <= usable ? Verdict::kUsable : Verdict::kPoor;
}

void CheckCoverage(bool mag, const Coverage& coverage,
                   const DiagnosisOptions& options, Diagnosis* diagnosis) {
  if (coverage.fraction >= options.good_coverage) return;
  const Verdict level = coverage.fraction >= options.usable_coverage
                            ? Verdict::kUsable
                            : Verdict::kPoor;
  const std::string reason =
      std::string(mag ? "the magnetometer saw the field"
                      : "the accelerometer saw gravity (still samples)") +
      Printf(" from %.0f %% of directions", 100 * coverage.fraction) +
      Printf("; largest gap %.0f deg around ", coverage.largest_gap_deg) +
      DirectionName(coverage.largest_gap_direction);
  diagnosis->AddConcern(level, reason,
                        GapAdvice(mag, coverage.largest_gap_direction));
}

}  // namespace

const char* VerdictName(Verdict verdict) {
  switch (verdict) {
    case Verdict::kGood:
      return "good";
    case Verdict::kUsable:
      return "usable";
    case Verdict::kPoor:
      return "poor";
  }
  return "unknown";
}

Eigen::Vector3d Coverage::CellCentre(int band, int sector) const {
  const double z = -1.0 + (2.0 * band + 1.0) / bands;
  const double azimuth = 2 * M_PI * (sector + 0.5) / sectors;
  const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
  return Eigen::Vector3d(r * std::cos(azimuth), r * std::sin(azimuth), z);
}

Coverage ComputeCoverage(const Samples3& vectors,
                         const DiagnosisOptions& options) {
  CHECK(options.coverage_bands > 0 && options.coverage_sectors > 0);
  Coverage c;
  c.bands = options.coverage_bands;
  c.sectors = options.coverage_sectors;
  const int cells = c.bands * c.sectors;
  c.counts.assign(cells, 0);
  c.seen.assign(cells, false);
  const std::vector<Eigen::Vector3d> directions = Directions(vectors);
  c.samples = static_cast<int>(directions.size());
  for (const Eigen::Vector3d& d : directions) {
    ++c.counts[CellOf(d, c.bands, c.sectors)];
  }
  const double radius_cos = std::cos(options.coverage_radius_deg / kRadToDeg);
  const DirectionsByHeight by_height(directions);
  double worst_cos = 2.0;
  int num_seen = 0;
  for (int band = 0; band < c.bands; ++band) {
    for (int sector = 0; sector < c.sectors; ++sector) {
      const Eigen::Vector3d centre = c.CellCentre(band, sector);
      // cosine of the angle to the nearest sample
      const double nearest_cos = by_height.NearestCos(centre);
      const int cell = band * c.sectors + sector;
      c.seen[cell] = !directions.empty() && nearest_cos >= radius_cos;
      num_seen += c.seen[cell];
      if (nearest_cos < worst_cos) {
        worst_cos = nearest_cos;
        c.largest_gap_direction = centre;
      }
    }
  }
  c.fraction = double(num_seen) / cells;
  c.largest_gap_deg =
      directions.empty()
          ? 180.0
          : std::acos(std::clamp(worst_cos, -1.0, 1.0)) * kRadToDeg;
  return c;
}

std::vector<ParameterDetermination> RankParameters(
    const Calibration& calibration, const Uncertainty& uncertainty) {
  const CalibrationBlocks blocks =
      CalibrationBlocks::FromCalibration(calibration);
  const std::vector<std::string> names = blocks.Names();
  CHECK(names == uncertainty.names)
      << "the covariance is of another gauge's parameters";
  const Eigen::VectorXd values = blocks.Pack();
  const Eigen::VectorXd stddev = uncertainty.Stddev();
  const double mag_gain = MeanGain(calibration.mag.K);
  const double acc_gain = MeanGain(calibration.acc.K);
  std::vector<ParameterDetermination> out;
  for (size_t i = 0; i < names.size(); ++i) {
    const bool mag = names[i].rfind("mag.", 0) == 0;
    const bool acc = names[i].rfind("acc.", 0) == 0;
    const double gain = mag ? mag_gain : acc_gain;
    const double norm = mag ? calibration.field_norm : calibration.gravity_norm;
    double scale = 1.0;  // the angle, in radians
    if (mag || acc) {
      // Matrix entries and a sphere's common scale are gains; biases are in
      // raw units.
      const bool is_gain = names[i][4] == 'K' || names[i].substr(4) == "scale";
      scale = is_gain ? gain : norm / gain;
    }
    out.push_back({names[i], values[i], stddev[i], stddev[i] / scale,
                   ParameterAdvice(names[i])});
  }
  std::stable_sort(
      out.begin(), out.end(),
      [](const ParameterDetermination& a, const ParameterDetermination& b) {
        return a.relative_stddev > b.relative_stddev;
      });
  return out;
}

void Diagnosis::AddConcern(Verdict level, const std::string& reason,
                           const std::string& what_to_do) {
  verdict = std::max(verdict, level);
  if (!reason.empty()) {  // empty: advice only
    reasons.push_back(std::string(VerdictName(level)) + ": " + reason);
  }
  if (!what_to_do.empty() &&
      std::find(advice.begin(), advice.end(), what_to_do) == advice.end()) {
    advice.push_back(what_to_do);
  }
}

MeanStddev ComputeMeanStddev(const std::vector<double>& values) {
  MeanStddev out;
  if (values.empty()) return out;
  double sum = 0.0, sum_squares = 0.0;
  for (double v : values) sum += v;
  out.mean = sum / values.size();
  if (values.size() < 2) return out;
  for (double v : values) sum_squares += (v - out.mean) * (v - out.mean);
  out.stddev = std::sqrt(sum_squares / (values.size() - 1));
  return out;
}

Consistency ComputeConsistency(const Samples3& v_m, const Samples3& v_a,
                               const std::vector<bool>& mag_used,
                               const std::vector<bool>& acc_used) {
  CHECK_EQ(v_m.cols(), v_a.cols());
  CHECK(mag_used.empty() || mag_used.size() == size_t(v_m.cols()));
  CHECK(acc_used.empty() || acc_used.size() == size_t(v_m.cols()));
  std::vector<double> field, gravity, angle;
  for (int i = 0; i < v_m.cols(); ++i) {
    const bool mag = mag_used.empty() || mag_used[i];
    const bool acc = acc_used.empty() || acc_used[i];
    if (mag) field.push_back(v_m.col(i).norm());
    if (acc) gravity.push_back(v_a.col(i).norm());
    if (mag && acc) {
      angle.push_back(AngleRad(v_m.col(i), v_a.col(i)) * kRadToDeg);
    }
  }
  // stddev / mean; NaN without data or with a zero mean.
  const auto spread = [](const MeanStddev& m) {
    return m.mean > 0 ? m.stddev / m.mean : NAN;
  };
  Consistency c;
  const MeanStddev field_norm = ComputeMeanStddev(field);
  c.field_norm_mean = field_norm.mean;
  c.field_norm_spread = spread(field_norm);
  c.gravity_norm_spread = spread(ComputeMeanStddev(gravity));
  const MeanStddev angle_deg = ComputeMeanStddev(angle);
  c.angle_mean_deg = angle_deg.mean;
  c.angle_spread_deg = angle_deg.stddev;
  return c;
}

ResidualRms ComputeResidualRms(const Samples3& mag, const Samples3& acc,
                               const Calibration& calibration) {
  const Samples3 v_m = calibration.mag.Apply(mag);
  const Samples3 v_a = calibration.acc.Apply(acc);
  ResidualRms rms;
  const int n = static_cast<int>(mag.cols());
  for (int i = 0; i < n; ++i) {
    const double field = v_m.col(i).norm() - calibration.field_norm;
    const double gravity = v_a.col(i).norm() - calibration.gravity_norm;
    const double angle =
        (AngleRad(v_m.col(i), v_a.col(i)) - calibration.angle_rad) * kRadToDeg;
    rms.field_norm += field * field;
    rms.gravity_norm += gravity * gravity;
    rms.angle_deg += angle * angle;
  }
  rms.field_norm = std::sqrt(rms.field_norm / n);
  rms.gravity_norm = std::sqrt(rms.gravity_norm / n);
  rms.angle_deg = std::sqrt(rms.angle_deg / n);
  return rms;
}

Diagnosis Diagnose(const Samples3& mag, const Samples3& acc,
                   const std::vector<bool>& acc_used,
                   const Calibration& calibration,
                   const Uncertainty* uncertainty, int num_rejected,
                   const DiagnosisOptions& options,
                   const std::vector<bool>& mag_used,
                   std::optional<OwnNormFit>* acc_own_norm) {
  CHECK_EQ(mag.cols(), acc.cols());
  CHECK(acc_used.empty() || acc_used.size() == size_t(mag.cols()));
  const Samples3 v_m = calibration.mag.Apply(mag);
  const Samples3 v_a = calibration.acc.Apply(acc);
  Diagnosis d;
  d.samples = static_cast<int>(mag.cols());
  Samples3 still_acc(3, v_a.cols());
  for (int i = 0; i < v_a.cols(); ++i) {
    if (acc_used.empty() || acc_used[i])
      still_acc.col(d.acc_samples++) = v_a.col(i);
  }
  still_acc.conservativeResize(3, d.acc_samples);
  d.mag_coverage = ComputeCoverage(v_m, options);
  d.acc_coverage = ComputeCoverage(still_acc, options);
  d.consistency = ComputeConsistency(v_m, v_a, mag_used, acc_used);
  d.outlier_fraction = d.samples > 0 ? double(num_rejected) / d.samples : 0.0;
  d.mag_pull = MeasureNormPull(mag, mag_used, calibration.mag,
                               calibration.field_norm, options.norm_fit);
  d.acc_pull =
      MeasureNormPull(acc, acc_used, calibration.acc, calibration.gravity_norm,
                      options.norm_fit, acc_own_norm);

  for (const auto& [sensor, pull] :
       {std::pair{"magnetometer", d.mag_pull}, {"accelerometer", d.acc_pull}}) {
    if (!pull.significant) continue;
    d.AddConcern(
        Verdict::kPoor,
        std::string("the ") + sensor +
            "'s calibration fits its norm worse than a fit of that sensor "
            "alone does, beyond chance (" +
            Printf("norm pull %.3g on 9 degrees of freedom; %.3g at 0.1 %%",
                   pull.statistic, kNormPullThreshold) +
            "): the dot products pull it (a disturbed magnetometer, "
            "unsynchronised sensors, motion in the still samples) or its "
            "model holds what the data contradict. Its parameters, the "
            "rotation between the sensors and the angle carry errors their "
            "uncertainties do not include",
        std::string("record away from magnetic disturbances, holding the "
                    "board still where gravity is used; ") +
            FewerParameters(options));
  }
  if (d.acc_samples < options.usable_acc_samples) {
    d.AddConcern(Verdict::kPoor,
                 "only " + std::to_string(d.acc_samples) +
                     " samples carry the accelerometer residuals (still "
                     "samples): too few attitudes for its 12 parameters",
                 "hold the board still for a second in a dozen or more "
                 "attitudes, far apart");
  }
  CheckCoverage(true, d.mag_coverage, options, &d);
  CheckCoverage(false, d.acc_coverage, options, &d);
  if (uncertainty != nullptr && uncertainty->covariance.size() > 0) {
    d.weakest = RankParameters(calibration, *uncertainty);
    d.weakest.resize(std::min<size_t>(d.weakest.size(), options.weakest_count));
    for (const ParameterDetermination& p : d.weakest) {
      const Verdict level =
          LevelBelow(p.relative_stddev, options.good_relative_stddev,
                     options.usable_relative_stddev);
      if (level == Verdict::kGood) continue;
      d.AddConcern(level,
                   p.name + Printf(" is determined to %.2g %% only (one sigma, "
                                   "relative to its scale)",
                                   100 * p.relative_stddev),
                   p.advice);
      d.AddConcern(level, "", FewerParameters(options));
    }
  }
  const Consistency& c = d.consistency;
  // A spread that could not be computed (NaN: too few samples) is no concern.
  if (Verdict level = LevelBelow(c.field_norm_spread, options.good_field_spread,
                                 options.usable_field_spread);
      level != Verdict::kGood && !std::isnan(c.field_norm_spread)) {
    d.AddConcern(level,
                 Printf("the calibrated field norm varies by %.2g %% "
                        "(stddev / mean)",
                        100 * c.field_norm_spread),
                 "keep away from iron and magnets while recording; check "
                 "the outliers");
  }
  if (Verdict level =
          LevelBelow(c.angle_spread_deg, options.good_angle_spread_deg,
                     options.usable_angle_spread_deg);
      level != Verdict::kGood && !std::isnan(c.angle_spread_deg)) {
    d.AddConcern(level,
                 Printf("the field-gravity angle varies by %.2g deg (stddev "
                        "over the samples with gravity residuals)",
                        c.angle_spread_deg),
                 "hold the board still where gravity is used; stay away "
                 "from magnetic disturbances");
  }
  if (Verdict level =
          LevelBelow(d.outlier_fraction, options.good_outlier_fraction,
                     options.usable_outlier_fraction);
      level != Verdict::kGood) {
    d.AddConcern(level,
                 Printf("%.0f %% of the samples were left out as disturbed "
                        "or rejected by the robust loss",
                        100 * d.outlier_fraction),
                 "record away from disturbances and with slower motion");
  }
  return d;
}

Diagnosis DiagnoseFit(const SampleSelection& selection,
                      const std::vector<bool>& mag_used,
                      const Calibration& calibration,
                      const Uncertainty* uncertainty, int num_rejected,
                      const DiagnosisOptions& options,
                      std::optional<OwnNormFit>* acc_own_norm) {
  const SelectedSamples& fit = selection.fit;
  Diagnosis diagnosis =
      Diagnose(fit.mag, fit.acc, fit.acc_used, calibration, uncertainty,
               num_rejected, options, mag_used, acc_own_norm);
  if (selection.fell_back) {
    diagnosis.AddConcern(Verdict::kUsable, selection.note,
                         "hold the board still for a second in a dozen or "
                         "more attitudes");
  }
  return diagnosis;
}

}  // namespace fieldcal
