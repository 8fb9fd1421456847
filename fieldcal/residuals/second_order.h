// The second-order offset of a Sampson-normalised residual (docs/DESIGN.md
// §3, "Second-order correction").
//
// A residual r = f(u) / s(u) of raw readings u with noise covariance S,
// s² = grad f^T S grad f, vanishes at the truth, but its score r grad_theta r
// does not average to zero there: to second order in the noise
//
//   E[r grad_theta r] = offset grad_theta r,
//   offset = tr(S F) / (2 s) - 2 grad f^T S F S grad f / s³,   F = Hess_u f,
//
// the first term the curvature of f (a noisy norm is longer), the second the
// Sampson weight's dependence on the noise (via the residual's mean and its
// correlation with its own derivative). Fitting r - offset instead removes
// the O(sigma²) bias of the estimate. This header gives the offset from the
// three numbers t = tr(S F), h = grad f^T S F S grad f and s; the residual
// headers (vector_norm.h, dot_product.h) give those of their residuals.
#pragma once

namespace fieldcal {

template <typename T>
T SecondOrderOffset(const T& trace, const T& weighted_curvature,
                    const T& stddev) {
  return trace / (2.0 * stddev) -
         2.0 * weighted_curvature / (stddev * stddev * stddev);
}

}  // namespace fieldcal
