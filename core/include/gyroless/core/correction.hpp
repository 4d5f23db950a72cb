// A per-sensor linear correction of raw accelerometer outputs (a spin-table calibration,
// docs/calibration.md): a_i = M_i (y_i - b_i), with M_i the inverse of the calibrated
// sensitivity matrix and b_i the calibrated bias, both in the cluster frame, m/s^2.
#pragma once

#include "gyroless/core/types.hpp"

#include <array>

namespace gyroless {

/// a_i = matrix[i] (y_i - bias[i]) in place on the 21 channels F0x..V3z (the one loop behind
/// SensorCorrection::apply and calibration::ClusterCalibration::correct). No allocation.
inline void apply_sensor_correction(const std::array<Mat3, kSensors>& matrix,
                                    const std::array<Vec3, kSensors>& bias, Channels& y) noexcept {
  for (int i = 0; i < kSensors; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const Vec3 raw = y.segment<3>(3 * i) - bias[ui];
    y.segment<3>(3 * i) = matrix[ui] * raw;
  }
}

struct SensorCorrection {
  std::array<Mat3, kSensors> matrix;  // S_i^-1 (identity: no correction)
  std::array<Vec3, kSensors> bias;    // b_i, m/s^2

  SensorCorrection() noexcept {
    matrix.fill(Mat3::Identity());
    bias.fill(Vec3::Zero());
  }

  /// In place, on the 21 channels F0x..V3z. No allocation, no exceptions.
  void apply(Channels& y) const noexcept { apply_sensor_correction(matrix, bias, y); }
};

}  // namespace gyroless
