#include "fieldcal/estimator/refinement.h"

#include <cmath>

#include "fieldcal/estimator/samples.h"

namespace fieldcal {

Status RefinementOptions::Check(int num_samples) const {
  if (!(loss_scale > 0.0) || !std::isfinite(loss_scale)) {
    return InvalidInput("the loss scale must be positive");
  }
  if (!(mag_noise >= 0.0) || !(acc_noise >= 0.0) || !std::isfinite(mag_noise) ||
      !std::isfinite(acc_noise)) {
    return InvalidInput("a noise level must be positive (0: estimated)");
  }
  if (max_noise_iterations < 1 || max_iterations < 1 || num_threads < 1) {
    return InvalidInput("iteration counts and threads must be positive");
  }
  return CheckSampleFlags(num_samples, mag_used, acc_used);
}

}  // namespace fieldcal
