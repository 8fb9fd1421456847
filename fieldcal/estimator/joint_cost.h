// The joint problem's cost for a contiguous batch of samples: per sample the
// magnetometer norm, accelerometer norm and dot-product residuals of
// residuals/, differentiated in forward mode with ceres::Jet.
//
// Why batches rather than one residual block per sample: Ceres' per-block
// overhead then dominated the solve. Why the robust loss is applied here:
// it must act per residual, not per batch. Each residual r becomes
// sign(r) sqrt(rho(r²)), so Ceres' cost ½ Σ rho(r²) is exactly the robust
// cost and the Jacobian is its exact derivative (no reweighting).
#pragma once

#include <array>
#include <vector>

#include <ceres/ceres.h>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/parameters.h"

namespace fieldcal {

/// What the residuals are normalised with.
/// Residual families, the rows of NormalizedResiduals.
enum ResidualFamily { kFieldNorm = 0, kGravityNorm = 1, kDotProduct = 2 };
constexpr int kNumFamilies = 3;

struct NoiseModel {
  double mag_sigma = 1.0;  ///< magnetometer raw-noise stddev, raw units
  double acc_sigma = 1.0;  ///< accelerometer raw-noise stddev, raw units
  double field_norm = 1.0;
  double gravity_norm = 1.0;
  /// SampleBatchCost multiplies each family's residual (after the loss) by
  /// this: 1 in every fit; the misfit covariance (joint.cc) sets it to the
  /// families' measured spread.
  std::array<double, kNumFamilies> family_scale{1.0, 1.0, 1.0};
  /// The same for survey groups' residuals (estimator/survey.h).
  double group_scale = 1.0;
};

/// Which samples' readings count, per sensor (an empty vector: all; else
/// one flag per sample). A magnetometer reading left out (a disturbance)
/// drops the field-norm and dot-product residuals of its sample, an
/// accelerometer reading (motion) the gravity-norm and dot-product ones.
struct ReadingUse {
  std::vector<bool> mag;
  std::vector<bool> acc;

  bool Uses(ResidualFamily family, int sample) const {
    const bool m = mag.empty() || mag[sample];
    const bool a = acc.empty() || acc[sample];
    return family == kFieldNorm ? m : family == kGravityNorm ? a : m && a;
  }
  bool operator==(const ReadingUse& other) const {
    return mag == other.mag && acc == other.acc;
  }
};

/// Samples per SampleBatchCost in the joint problem.
constexpr int kSamplesPerBatch = 128;

class SampleBatchCost : public ceres::CostFunction {
 public:
  /// Samples [begin, end) of mag and acc, which must outlive the cost.
  /// loss may be null (plain least squares); it is not owned. Residuals of
  /// readings `use` leaves out are zero; use may be null (all readings
  /// count), else it must outlive the cost. `offsets` (3 x all samples,
  /// ResidualOffsets; null: none) are subtracted from the normalised
  /// residuals, held constant; they must outlive the cost.
  SampleBatchCost(const Samples3& mag, const Samples3& acc, int begin,
                  int end, MatrixForm mag_form, MatrixForm acc_form,
                  const NoiseModel& noise, const ceres::LossFunction* loss,
                  const ReadingUse* use,
                  const Eigen::Matrix<double, 3, Eigen::Dynamic>* offsets);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  /// The residuals alone (no Jacobian asked).
  bool EvaluateResiduals(double const* const* parameters,
                         double* residuals) const;

  const Samples3& mag_;
  const Samples3& acc_;
  const int begin_;
  const int end_;
  const MatrixForm mag_form_;
  const MatrixForm acc_form_;
  const NoiseModel noise_;
  const ceres::LossFunction* loss_;
  const ReadingUse* use_;
  const Eigen::Matrix<double, 3, Eigen::Dynamic>* offsets_;

  double Offset(ResidualFamily family, int sample) const {
    return offsets_ == nullptr ? 0.0 : (*offsets_)(family, sample);
  }
  bool Uses(ResidualFamily family, int sample) const {
    return use_ == nullptr || use_->Uses(family, sample);
  }
};

/// Adds `blocks`' parameter blocks to `problem` (held ones constant) and the
/// samples' residuals in batches of kSamplesPerBatch, each a CompressedCost
/// of a SampleBatchCost with these arguments (which must outlive the
/// problem; the problem must not own loss functions).
void AddSampleBatches(const Samples3& mag, const Samples3& acc,
                      CalibrationBlocks* blocks, const NoiseModel& noise,
                      const ceres::LossFunction* loss, const ReadingUse* use,
                      const Eigen::Matrix<double, 3, Eigen::Dynamic>* offsets,
                      ceres::Problem* problem);

/// The normalised residuals (no loss) of every sample, 3 x N, rows as in
/// ResidualFamily.
Eigen::Matrix<double, 3, Eigen::Dynamic> NormalizedResiduals(
    const Samples3& mag, const Samples3& acc, const Calibration& calibration,
    const NoiseModel& noise);
/// Those of samples [begin, end) only, 3 x (end - begin).
Eigen::Matrix<double, 3, Eigen::Dynamic> NormalizedResiduals(
    const Samples3& mag, const Samples3& acc, int begin, int end,
    const Calibration& calibration, const NoiseModel& noise);

/// Each normalised residual's second-order offset (3 x N, rows as in
/// ResidualFamily; residuals/second_order.h) at `calibration` and the noise
/// levels: the joint fits r - offset, whose score has zero mean at the truth
/// to second order in the noise (docs/DESIGN.md §3).
Eigen::Matrix<double, 3, Eigen::Dynamic> ResidualOffsets(
    const Samples3& mag, const Samples3& acc, const Calibration& calibration,
    const NoiseModel& noise);

/// The noise levels an estimator starts from, for `calibration`'s norms:
/// per sensor the robust spread (MadSigma) of its normalised norm residuals
/// computed with unit sigmas, which are then in raw units, over the readings
/// flagged used (empty: all; 1 when none is used), and never below 1e-12 of
/// the sensor's RMS raw reading, so that noise-free data still gives finite
/// normalised residuals.
NoiseModel StartingNoise(const Samples3& mag, const Samples3& acc,
                         const Calibration& calibration,
                         const std::vector<bool>& mag_used,
                         const std::vector<bool>& acc_used);

/// StartingNoise with the given noise levels (those > 0; raw units) in place
/// of its estimates: where an estimator starts.
NoiseModel InitialNoise(const Samples3& mag, const Samples3& acc,
                        const Calibration& calibration,
                        const std::vector<bool>& mag_used,
                        const std::vector<bool>& acc_used, double mag_noise,
                        double acc_noise);

}  // namespace fieldcal
