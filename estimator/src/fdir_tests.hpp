// The per-sensor statistics of sensor fault detection (docs/estimators.md, "Sensor faults").
// Internal to the estimator library.
#pragma once

#include "internal.hpp"

#include <array>
#include <cstdint>

namespace gyroless::detail {

/// At a fit theta = (f0, alpha, w) of the channels not in `excluded`, for every sensor i:
///   in the fit:      the deleted-residual statistic T_i = r_i^T S_i^-1 r_i, S_i = C_i - J_i P J_i^T,
///                    which is the likelihood ratio of the fit with and without sensor i
///                    (chi^2, 3 dof, for a healthy sensor), and per axis a the score statistic
///                    of an offset on that axis, (W_i r_i)_a^2 / (W_i S_i W_i)_aa (chi^2, 1 dof);
///   left out of it:  the prediction statistic r_i^T (C_i + J_i P J_i^T)^-1 r_i (chi^2, 3 dof
///                    for a healthy sensor), per axis r_a^2 / (C + J P J^T)_aa; a sensor with
///                    some axes out has T_i = the sum over those axes.
/// r_i = y_i - h_i(theta) (exact model), C_i the sensor covariance (GLS: at h_i; ML: white),
/// J_i the Jacobian, P the covariance of theta from the included channels.
struct SensorTests {
  std::array<double, kSensors> triad{};
  std::array<Vec3, kSensors> axis{};
  bool ok{false};  // false: the included channels do not determine theta
};

SensorTests sensor_tests(const ClusterGeometry& g, const ClusterSample& s,
                         const SensorUncertainty& u, bool error_aware, std::uint32_t excluded,
                         const Vec9& theta) noexcept;

}  // namespace gyroless::detail
