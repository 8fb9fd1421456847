// Quantities people read off a calibration, with propagated uncertainty.
// All are gauge invariant (unchanged by a common rotation of both sensors).
//
// With S = K^-1 the sensor model u = S v + b, row i of S is raw axis i's
// sensitive direction in the calibrated frame times its gain: the scale
// factor is |row_i| (raw units per output unit), the non-orthogonality of
// axes i, j is 90 deg minus the angle between rows i and j. The misalignment
// is the rotation between the two sensors' orthogonalised frames,
// R_mag_acc = polar(K_m)^T polar(K_a), as a rotation vector in degrees.
#pragma once

#include <string>
#include <vector>

#include "fieldcal/estimator/calibration.h"
#include "fieldcal/estimator/covariance.h"

namespace fieldcal {

struct DerivedQuantity {
  std::string name;  ///< e.g. "dip_deg", "mag.scale_x", "misalignment_z_deg"
  double value = 0.0;
  double stddev = 0.0;  ///< NaN without a covariance
};

/// uncertainty may be null (stddev NaN) or the covariance of the free
/// parameters of `calibration` in its gauge.
std::vector<DerivedQuantity> DeriveQuantities(const Calibration& calibration,
                                              const Uncertainty* uncertainty);

}  // namespace fieldcal
