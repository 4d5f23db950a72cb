// Expected accelerometer uncertainty (paper eq 47-49; equations.md sections 10-11).
#pragma once

#include "gyroless/core/types.hpp"

namespace gyroless {

/// The uncertainties an estimator assumes for every accelerometer (1 sigma):
///   y = T (a - g) + b + nu,  T = I + E, E symmetric,
///   diag(E) ~ N(0, scale_sigma^2), offdiag(E) ~ N(0, cross_axis_sigma^2),
///   b ~ N(0, bias_sigma^2), nu ~ N(0, noise^2), quantisation step adc_lsb (uniform).
struct SensorUncertainty {
  double noise_mps2{0.49033};       // white noise (paper: 50 mg)
  double scale_sigma{0.03};         // scale-factor error (paper: 3 %)
  double cross_axis_sigma{0.01};    // symmetric cross-axis sensitivity (paper: 1 %)
  double bias_sigma_mps2{0.0};      // bias (the paper gives none)
  double adc_lsb_mps2{0.0};         // ADC step (paper: 12 bit, +-5 V, 200 mV/g -> 0.1197 m/s^2)

  /// Variance that does not depend on the signal: noise^2 + bias^2 + lsb^2 / 12.
  double white_variance() const noexcept {
    return noise_mps2 * noise_mps2 + bias_sigma_mps2 * bias_sigma_mps2 +
           adc_lsb_mps2 * adc_lsb_mps2 / 12.0;
  }

  /// The part of white_variance() that is new at every sample: noise^2 + lsb^2 / 12 (the bias
  /// is the same from one sample to the next; the noise dithers the quantisation).
  double uncorrelated_variance() const noexcept {
    return noise_mps2 * noise_mps2 + adc_lsb_mps2 * adc_lsb_mps2 / 12.0;
  }

  /// Covariance of one triaxial output whose true specific force is f:
  ///   C^2 (|f|^2 I + f f^T) + (S^2 - 2 C^2) diag(f o f) + white_variance() I.
  Mat3 covariance(const Vec3& f) const noexcept {
    const double c2 = cross_axis_sigma * cross_axis_sigma;
    const double s2 = scale_sigma * scale_sigma;
    Mat3 cov = c2 * (f.squaredNorm() * Mat3::Identity() + f * f.transpose());
    cov.diagonal() += (s2 - 2.0 * c2) * f.cwiseAbs2();
    cov.diagonal().array() += white_variance();
    return cov;
  }
};

}  // namespace gyroless
