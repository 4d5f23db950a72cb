// Cluster geometry and sensor kinematics (docs/conventions.md, equations.md section 1).
//
// Cluster frame: F0 = 0, Fj = D_j e_j, Vj = (D_j/2 + n_j sin(theta_j)) e_j with
// theta_j = 2 pi f_j t + phi_j. The paper's L_j is D_j / 2.
#pragma once

#include "gyroless/core/split_time.hpp"
#include "gyroless/core/types.hpp"

namespace gyroless {

struct ClusterGeometry {
  Vec3 spacing_m{Vec3::Constant(0.0508)};        // D_j: full F0 -> Fj distance (paper: 2 in)
  Vec3 amplitude_m{Vec3::Constant(0.00254)};     // n_j: vibration amplitude (paper: 0.1 in)
  Vec3 frequency_hz{Vec3::Constant(1000.0)};     // f_j: vibration frequency (paper: 1 kHz)
  Vec3 phase_rad{Vec3::Zero()};                  // phi_j: drive phase at t = 0

  /// Angular frequency 2 pi f_j (rad/s).
  Vec3 omega() const noexcept { return 2.0 * kPi * frequency_hz; }
  /// Drive phase theta_j = 2 pi f_j t + phi_j at time t (rad, not wrapped).
  Vec3 phase_at(double t) const noexcept { return omega() * t + phase_rad; }
  /// The same for a split time, exact at any t (an epoch time of 1.7e9 s loses nothing); the
  /// result is wrapped to [0, 2 pi) + phi_j.
  Vec3 phase_at(const SplitTime& t) const noexcept {
    Vec3 out;
    for (int j = 0; j < 3; ++j) out[j] = 2.0 * kPi * phase_turns(frequency_hz[j], t) + phase_rad[j];
    return out;
  }
  /// Paper's example: 2-inch cube, 0.1-inch amplitude, 1 kHz on all axes, zero phase.
  static ClusterGeometry paper_example() noexcept { return {}; }
};

/// Positions, body-relative velocities and body-relative accelerations of the 7 sensors in the
/// cluster frame at the vibration phases theta (rad).
struct SensorKinematics {
  std::array<Vec3, kSensors> r;
  std::array<Vec3, kSensors> v;
  std::array<Vec3, kSensors> a_rel;
};

SensorKinematics sensor_kinematics(const ClusterGeometry& g, const Vec3& theta) noexcept;

/// Exact specific force (a - g) sensed by each of the 7 sensors, cluster frame, given the
/// specific force at the cluster origin f0 = a0 - g, the angular rate w and acceleration alpha
/// (all in cluster axes):  f_i = f0 + alpha x r_i + w x (w x r_i) + 2 w x v_i + a~_i.
Channels specific_force(const SensorKinematics& k, const Vec3& f0, const Vec3& w,
                        const Vec3& alpha) noexcept;

}  // namespace gyroless
