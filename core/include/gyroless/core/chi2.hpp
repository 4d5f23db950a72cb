// The chi-square distribution: the tail probability of a quadratic form and the threshold of a
// test at a stated false-alarm probability. Used where a test's level must be the documented
// one (sensor fault detection, the calibration's model checks), not a ratio picked by eye.
#pragma once

namespace gyroless {

/// P(X <= x) for X ~ chi^2 with k degrees of freedom (k >= 1; 0 for x <= 0). Regularised lower
/// incomplete gamma P(k/2, x/2): series below k/2 + 1, continued fraction above; relative
/// accuracy ~1e-14.
double chi2_cdf(int k, double x) noexcept;
/// P(X > x), computed directly (accurate for tail probabilities down to 1e-300).
double chi2_sf(int k, double x) noexcept;
/// The x with chi2_sf(k, x) = p (0 < p < 1): a test on X at false-alarm probability p
/// rejects above it. Bisection on chi2_sf to 1e-12 relative.
double chi2_threshold(int k, double p) noexcept;

}  // namespace gyroless
