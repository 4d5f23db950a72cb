// Test helpers: exact cluster samples and the paper's static sensor errors.
#pragma once

#include "gyroless/core/cluster.hpp"
#include "gyroless/estimator/estimator.hpp"

#include <random>

namespace gyroless::test {

/// The paper's rocket at 15 rev/s with some pitch/yaw rate and angular acceleration (cluster
/// frame): the state the statistical tests draw their samples around.
inline const Vec3 kRocketF0{30.0, -15.0, 20.0};
inline const Vec3 kRocketW{94.0, 4.0, -3.0};
inline const Vec3 kRocketAlpha{-20.0, 150.0, -80.0};

inline ClusterSample exact_sample(const ClusterGeometry& g, double t, const Vec3& f0, const Vec3& w,
                                  const Vec3& alpha) {
  ClusterSample s;
  s.t = t;
  s.phase_rad = g.phase_at(t);
  s.y = specific_force(sensor_kinematics(g, s.phase_rad), f0, w, alpha);
  return s;
}

/// A geometry with unequal axes on purpose.
inline ClusterGeometry unequal_geometry() {
  ClusterGeometry g;
  g.spacing_m = Vec3(0.0508, 0.061, 0.044);
  g.amplitude_m = Vec3(0.00254, 0.0021, 0.0030);
  g.frequency_hz = Vec3(1000.0, 930.0, 1070.0);
  g.phase_rad = Vec3(0.2, -1.3, 2.1);
  return g;
}

inline Vec3 uniform_vec(std::mt19937_64& rng, double half_range) {
  std::uniform_real_distribution<double> u(-half_range, half_range);
  return Vec3(u(rng), u(rng), u(rng));
}

/// Per-sensor static errors of eq 47: y = T f + b, T = I + E (E symmetric).
struct StaticErrors {
  std::array<Mat3, kSensors> t;
  std::array<Vec3, kSensors> b;

  static StaticErrors draw(std::mt19937_64& rng, const SensorUncertainty& u) {
    std::normal_distribution<double> n(0.0, 1.0);
    StaticErrors e;
    for (int i = 0; i < kSensors; ++i) {
      Mat3 m = Mat3::Identity();
      for (int a = 0; a < 3; ++a) m(a, a) += u.scale_sigma * n(rng);
      m(0, 1) = m(1, 0) = u.cross_axis_sigma * n(rng);
      m(0, 2) = m(2, 0) = u.cross_axis_sigma * n(rng);
      m(1, 2) = m(2, 1) = u.cross_axis_sigma * n(rng);
      e.t[static_cast<std::size_t>(i)] = m;
      e.b[static_cast<std::size_t>(i)] =
          u.bias_sigma_mps2 * Vec3(n(rng), n(rng), n(rng));
    }
    return e;
  }
  Channels apply(const Channels& f) const {
    Channels y;
    for (int i = 0; i < kSensors; ++i)
      y.segment<3>(3 * i) = t[static_cast<std::size_t>(i)] * f.segment<3>(3 * i) +
                            b[static_cast<std::size_t>(i)];
    return y;
  }
};

inline void add_white_noise(Channels& y, std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> n(0.0, sigma);
  for (int i = 0; i < kChannels; ++i) y[i] += n(rng);
}

}  // namespace gyroless::test
