// Is a calibration good, and if not, what motion would make it so?
// (docs/DESIGN.md §6.) From the data and the covariance:
//
// - coverage: the fraction of the sphere of directions each sensor saw,
//   its calibrated unit vectors binned on an equal-area grid (bands of equal
//   height in z times sectors of equal azimuth: by Archimedes' hat-box
//   theorem every cell has the same area); a cell counts as seen when some
//   sample direction lies within `coverage_radius_deg` of its centre;
// - the weakest-determined parameters: one-sigma uncertainty relative to the
//   parameter's natural scale (matrix entries: the sensor's mean gain, the
//   mean |K_ii|; biases: the sphere's radius in raw units, H over the mean
//   gain; the angle: one radian), with the motion that would determine them;
// - consistency after calibration: spread of |v_m| / mean (all samples), of
//   |v_a| / mean and of the field-gravity angle (samples whose accelerometer
//   residuals are used, i.e. still ones);
// - the outlier fraction (samples the robust loss rejected);
// and a verdict, the worst of the criteria, with the reasons.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <string>
#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"
#include "fieldcal/estimator/own_norm.h"
#include "fieldcal/estimator/refinement.h"

namespace fieldcal {

struct SampleSelection;  // sample_selection.h

enum class Verdict { kGood = 0, kUsable = 1, kPoor = 2 };
/// "good", "usable", "poor".
const char* VerdictName(Verdict verdict);

/// Thresholds: a criterion at or below its `good_` value is good, at or
/// below `usable_` usable, above it poor (coverage: at or above).
struct DiagnosisOptions {
  /// Coverage grid: bands of equal height in z, sectors of equal azimuth.
  int coverage_bands = 12;
  int coverage_sectors = 24;
  /// A cell is seen when a sample lies within this angle of its centre.
  /// Default 20 deg: one still pose covers 3 % of the sphere.
  double coverage_radius_deg = 20.0;
  /// Fraction of the sphere seen, per sensor.
  double good_coverage = 0.5;
  double usable_coverage = 0.2;
  /// Largest relative one-sigma parameter uncertainty.
  double good_relative_stddev = 0.01;
  double usable_relative_stddev = 0.05;
  /// Spread (stddev / mean) of the calibrated field norm.
  double good_field_spread = 0.02;
  double usable_field_spread = 0.05;
  /// Stddev of the field-gravity angle on still samples, degrees.
  double good_angle_spread_deg = 1.0;
  double usable_angle_spread_deg = 3.0;
  /// Share of samples the robust loss rejected.
  double good_outlier_fraction = 0.05;
  double usable_outlier_fraction = 0.2;
  /// Fewest samples with accelerometer residuals for a usable
  /// accelerometer part (12 free parameters and the angle). In the Monte
  /// Carlo (seed paper, 1000 runs) the joint is within 1.05 x the bound
  /// with a NEES below 1 per dof from 16 uniformly spread samples; at 13 it
  /// fails 1.5 % of runs and its NEES is 3. Spread is judged by coverage.
  int usable_acc_samples = 20;
  /// Parameters listed as the weakest.
  int weakest_count = 3;
  /// The fit's loss and second-order correction, which the norm pulls'
  /// own-norm references share (MeasureNormPull).
  RefinementOptions norm_fit;
  /// Whether the advice may offer the model choice (--model auto), which
  /// survey groups refuse.
  bool offer_model_choice = true;
};

/// Which directions a sensor saw. Cell (band, sector) is index
/// band * sectors + sector; band 0 is around -z, sector 0 starts at +x.
struct Coverage {
  int bands = 0;
  int sectors = 0;
  int samples = 0;
  std::vector<int> counts;  ///< samples per cell
  std::vector<bool> seen;   ///< cell centre within the radius of a sample
  double fraction = 0.0;    ///< seen cells / cells (equal areas)
  /// Centre of the cell farthest from every sample, and that distance.
  Eigen::Vector3d largest_gap_direction = Eigen::Vector3d::UnitZ();
  double largest_gap_deg = 180.0;
  Eigen::Vector3d CellCentre(int band, int sector) const;
};

/// Coverage of the directions of the columns of `vectors` (any lengths;
/// zero columns are skipped).
Coverage ComputeCoverage(const Samples3& vectors,
                         const DiagnosisOptions& options);

struct ParameterDetermination {
  std::string name;  ///< as CalibrationBlocks::Names()
  double value = 0.0;
  double stddev = 0.0;
  double relative_stddev = 0.0;  ///< stddev / the parameter's scale
  std::string advice;            ///< the motion that would determine it
};

/// Mean and sample standard deviation of some values; NaN for no data: the
/// mean of no value, the stddev of fewer than two.
struct MeanStddev {
  double mean = NAN;
  double stddev = NAN;
};
MeanStddev ComputeMeanStddev(const std::vector<double>& values);

/// How consistent calibrated readings are; NaN where there is no data (too
/// few samples, see MeanStddev; a spread also when the mean norm is zero).
struct Consistency {
  double field_norm_mean = NAN;      ///< mean of |v_m|
  double field_norm_spread = NAN;    ///< stddev / mean of |v_m|
  double gravity_norm_spread = NAN;  ///< stddev / mean of |v_a|, still
  double angle_mean_deg = NAN;       ///< field-gravity angle, still
  double angle_spread_deg = NAN;     ///< its stddev
};

/// Consistency of calibrated readings v_m, v_a (3 x N): the field norm over
/// the samples mag_used flags, the gravity norm over those acc_used flags
/// and the field-gravity angle over those both flag (empty: all).
Consistency ComputeConsistency(const Samples3& v_m, const Samples3& v_a,
                               const std::vector<bool>& mag_used,
                               const std::vector<bool>& acc_used);

/// Physical residuals of a calibration on a data set: RMS of |v_m| - H,
/// |v_a| - G (output units) and of the field-gravity angle error (degrees).
struct ResidualRms {
  double field_norm = 0.0;
  double gravity_norm = 0.0;
  double angle_deg = 0.0;
};
ResidualRms ComputeResidualRms(const Samples3& mag, const Samples3& acc,
                               const Calibration& calibration);

struct Diagnosis {
  NormPull mag_pull;
  NormPull acc_pull;
  Coverage mag_coverage;
  Coverage acc_coverage;  ///< of the samples with accelerometer residuals
  /// Weakest first; empty without a covariance.
  std::vector<ParameterDetermination> weakest;
  Consistency consistency;
  int samples = 0;
  int acc_samples = 0;  ///< with accelerometer residuals
  double outlier_fraction = 0.0;
  Verdict verdict = Verdict::kGood;
  std::vector<std::string> reasons;  ///< why not good, one per concern
  std::vector<std::string> advice;   ///< what to do, without repeats

  /// Records a concern: the verdict becomes at least `level`.
  void AddConcern(Verdict level, const std::string& reason,
                  const std::string& what_to_do);
};

/// The relative one-sigma uncertainty of every free parameter, weakest
/// first, with advice.
std::vector<ParameterDetermination> RankParameters(
    const Calibration& calibration, const Uncertainty& uncertainty);

/// `acc_used`: per column, whether its accelerometer residuals were used
/// (empty: all); `mag_used` likewise for the magnetometer's (false for a
/// reading the fit left out as disturbed), so that the consistency is that
/// of the readings the calibration was fitted to. `uncertainty` may be null
/// (no covariance: the parameter criterion is skipped). `num_rejected`:
/// samples the fit did not trust (left out or rejected by the robust loss).
/// `acc_own_norm` (may be null) carries the accelerometer's own-norm fit on
/// these readings (MeasureNormPull's `own`).
Diagnosis Diagnose(const Samples3& mag, const Samples3& acc,
                   const std::vector<bool>& acc_used,
                   const Calibration& calibration,
                   const Uncertainty* uncertainty, int num_rejected,
                   const DiagnosisOptions& options,
                   const std::vector<bool>& mag_used = {},
                   std::optional<OwnNormFit>* acc_own_norm = nullptr);

/// Diagnose() on a selection's fit columns and the magnetometer readings the
/// fit used (`mag_used`, empty: all), with a concern added when the
/// selection fell back to every sample. `uncertainty` may be null.
Diagnosis DiagnoseFit(const SampleSelection& selection,
                      const std::vector<bool>& mag_used,
                      const Calibration& calibration,
                      const Uncertainty* uncertainty, int num_rejected,
                      const DiagnosisOptions& options,
                      std::optional<OwnNormFit>* acc_own_norm = nullptr);

}  // namespace fieldcal
