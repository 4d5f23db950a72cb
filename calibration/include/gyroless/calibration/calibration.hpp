// Spin-table calibration of one accelerometer cluster with Ceres (docs/calibration.md).
//
// Model, per sensor i (F0 F1 F2 F3 V1 V2 V3), segment s on mount m:
//   y_i(t) = S_i f_i(t) + b_i + nu,   nu ~ N(0, sigma^2 I)
//   f_i    = R_m^T [ w x (w x p_i) - g_T(theta(t)) + 2 w x (R_m v_i) ] + a~_i,
//   p_i    = o_m + R_m r_i,  w = (0, 0, omega_s),  theta(t) = theta_s + omega_s (t - t_mid,s),
//   g_T    = g (-sin(tilt) cos(theta), sin(tilt) sin(theta), cos(tilt)),
//   v_i, a~_i, and the vibration part of r_i scaled by k_j (effective n_j * omega_j).
// Unknowns: S_i (F0: symmetric, which fixes the cluster frame), b_i, k_1..3, per mount R_m
// (quaternion, EigenQuaternionManifold) and o_m (x, y; z along the axis is unobservable and
// held by a SubsetManifold), per segment theta_s (the first segment of each mount is held: the
// mount rotation about the table axis carries it).
#pragma once

#include "gyroless/calibration/plan.hpp"
#include "gyroless/calibration/recording.hpp"

#include <Eigen/Geometry>

#include <array>
#include <functional>
#include <string>
#include <vector>

namespace gyroless::calibration {

/// One accelerometer: S = the full sensitivity matrix, decomposed as in the paper:
///   scale factors diag(S); cross-axis = off-diagonal of (S + S^T)/2 (xy, xz, yz);
///   misalignment = vee((S - S^T)/2) (about x, y, z; rad). All with 1 sigma.
struct SensorCalibration {
  Mat3 sensitivity{Mat3::Identity()};
  Mat3 sensitivity_sigma{Mat3::Zero()};
  Vec3 bias_mps2{Vec3::Zero()};
  Vec3 bias_sigma_mps2{Vec3::Zero()};
  Vec3 scale_factor{Vec3::Ones()};
  Vec3 scale_factor_sigma{Vec3::Zero()};
  Vec3 cross_axis{Vec3::Zero()};         // (xy, xz, yz)
  Vec3 cross_axis_sigma{Vec3::Zero()};
  Vec3 misalignment_rad{Vec3::Zero()};   // zero by construction for F0 (the gauge)
  Vec3 misalignment_sigma_rad{Vec3::Zero()};
};

struct MountCalibration {
  std::string name;
  Eigen::Quaterniond table_from_cluster{Eigen::Quaterniond::Identity()};
  Vec3 rotation_sigma_rad{Vec3::Zero()};  // tangent-space 1 sigma
  Vec3 offset_m{Vec3::Zero()};            // z is not observable (held at the plan's value)
  Vec3 offset_sigma_m{Vec3::Zero()};
};

struct SegmentFit {
  double angle_rad{0.0};        // table angle at the segment centre
  double angle_sigma_rad{0.0};  // 0 for the held first segment of a mount
  bool held{false};
  double rate_radps{0.0};
  std::size_t samples{0};
  std::optional<double> g_mps2;  // static segments: |S^-1 (y - b)| of the fixed sensors
};

/// Residual RMS of one channel (m/s^2) over every sample of every segment.
using ChannelRms = std::array<Vec3, kSensors>;

struct CalibrationResult {
  std::uint16_t cluster_id{0};
  std::array<SensorCalibration, kSensors> sensors{};
  Vec3 vibration_factor{Vec3::Ones()};        // k_j: effective n_j omega_j / nominal
  Vec3 vibration_factor_sigma{Vec3::Zero()};
  std::vector<MountCalibration> mounts;
  std::vector<SegmentFit> segments;
  ChannelRms rms_before{};
  ChannelRms rms_after{};
  double chi2{0.0};
  double dof{0.0};
  double chi2_per_dof() const noexcept { return dof > 0.0 ? chi2 / dof : 0.0; }
  double sigma_scale{1.0};     // sqrt(max(1, chi2/dof)): the sigmas above include it
  int iterations{0};
  std::string termination;     // "CONVERGENCE"
  double solve_seconds{0.0};
  std::size_t samples{0};
  std::size_t parameters{0};   // in the tangent space
  std::vector<std::string> warnings;
};

struct SolveOptions {
  int max_iterations{100};
  /// Huber loss on each (segment, sensor) block of whitened residuals, at this many sigma of
  /// the block's chi^2 above its degrees of freedom (docs/calibration.md, "Robust loss").
  double huber_sigmas{6.0};
  /// Relative eigenvalue of the scaled information matrix below which a direction is
  /// unobservable.
  double null_space_tolerance{1e-10};
  /// Called after every Ceres iteration (progress): iteration, cost, |gradient|.
  std::function<void(int, double, double)> progress;
};

/// Fits the model. Throws CalibrationError: kUnobservable (rank-deficient plan: the message
/// names the unobservable parameters and what to add to the plan), kSolve (Ceres did not
/// converge or the solution is unusable), kData (too little data).
CalibrationResult calibrate(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                            const SolveOptions& options = {});

/// The fit report (Markdown): residual RMS before/after per sensor and axis, chi^2/dof,
/// iterations and termination, |g| on the static segments, the recording and its hash.
std::string format_report(const TestPlan& plan, const RecordingReport& recording,
                          const CalibrationResult& result);

}  // namespace gyroless::calibration
