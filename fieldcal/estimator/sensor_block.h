// One sensor's calibration blocks as one Ceres parameter block, for the
// estimators with latent attitudes (ml.h, gyro.h).
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include <ceres/ceres.h>

#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/status.h"

namespace fieldcal {

// The calibration blocks of one sensor (LatentSensorParts) gathered into the
// one parameter block its LatentReadingCost takes (one calibration block per
// sensor, rather than one per matrix, bias and angle, leaves the Schur
// eliminator two block products per sample instead of fifteen);
// the entries of blocks held constant stay constant (SubsetManifold).
class SensorBlock {
 public:
  SensorBlock(CalibrationBlocks* blocks, std::vector<BlockIndex> parts) {
    const std::vector<double*> pointers = blocks->Pointers();
    const std::vector<int> sizes = blocks->Sizes();
    const std::array<int, kNumBlocks> offsets = blocks->FreeOffsets();
    std::vector<int> held;
    for (BlockIndex b : parts) {
      for (int k = 0; k < sizes[b]; ++k) {
        if (blocks->constant[b]) {
          held.push_back(static_cast<int>(entries_.size()));
        } else {
          pack_index_.push_back(offsets[b] + k);
        }
        entries_.push_back(pointers[b] + k);
      }
    }
    values_.resize(entries_.size());
    all_held_ = held.size() == entries_.size();
    if (!held.empty() && !all_held_) {
      manifold_ = std::make_unique<ceres::SubsetManifold>(
          static_cast<int>(entries_.size()), held);
    }
  }

  // Adds the block, constant when all of it is held, from the blocks' values.
  double* Add(ceres::Problem* problem) {
    for (size_t k = 0; k < entries_.size(); ++k) values_[k] = *entries_[k];
    problem->AddParameterBlock(values_.data(), static_cast<int>(values_.size()),
                               manifold_.get());
    if (all_held_) problem->SetParameterBlockConstant(values_.data());
    return values_.data();
  }

  // Writes the solved values back into the calibration blocks.
  void Store() const {
    for (size_t k = 0; k < entries_.size(); ++k) *entries_[k] = values_[k];
  }

  double* values() { return values_.data(); }
  bool all_held() const { return all_held_; }
  // Index in CalibrationBlocks::Pack() of each free entry, in the order of
  // the block's tangent space (its Jacobian's columns).
  const std::vector<int>& pack_index() const { return pack_index_; }

 private:
  std::vector<double*> entries_;
  std::vector<double> values_;
  std::vector<int> pack_index_;
  bool all_held_ = false;
  std::unique_ptr<ceres::Manifold> manifold_;
};

/// Solves `problem` (silently) and writes both sensors' blocks back; the
/// iterations, or FitFailed naming `fit` (with `advice` after it) where
/// the solver does not converge.
inline StatusOr<int> SolveLatentProblem(ceres::Solver::Options options,
                                        ceres::Problem* problem,
                                        const SensorBlock& mag,
                                        const SensorBlock& acc,
                                        const std::string& fit,
                                        const std::string& advice) {
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, problem, &summary);
  mag.Store();
  acc.Store();
  if (!summary.IsSolutionUsable() ||
      summary.termination_type != ceres::CONVERGENCE) {
    return FitFailed(fit + " did not converge (" + summary.message + ")" +
                     advice);
  }
  return static_cast<int>(summary.iterations.size()) - 1;
}

}  // namespace fieldcal
