// Spin-table calibration of one accelerometer cluster with Ceres (docs/calibration.md).
//
// Model, per sensor i (F0 F1 F2 F3 V1 V2 V3), segment s on mount m:
//   y_i(t) = S_i f_i(t) + b_i + nu,   nu ~ N(0, sigma^2 I)
//   f_i    = R_m^T [ w x (w x p_i) - g_T(theta(t)) + 2 w x (R_m v_i) ] + a~_i,
//   p_i    = o_m + R_m r_i (r_Fj = D_j e_j, r_Vj = D_j e_j / 2),  w = (0, 0, omega_s),
//   theta(t) = theta_s + omega_s (t - t_mid,s),
//   g_T    = g (-sin(tilt) cos(theta), sin(tilt) sin(theta), cos(tilt)),
//   v_i, a~_i, and the vibration part of r_i scaled by k_j (effective n_j * omega_j).
// Unknowns: S_i (every sensor a full 3x3: the lever arms r_i fix the cluster frame), b_i,
// k_1..3, the spacings D_1..3, per mount R_m (quaternion, EigenQuaternionManifold) and o_m (x, y; z along the
// axis is unobservable and held by a SubsetManifold), per segment theta_s (the first segment of
// each mount is held: the mount rotation about the table axis carries it), the tilt (one per
// planned tilt, where the axis is tilted) and omega_s (every
// rotating segment whose axis is tilted: gravity turning in the cluster frame measures it; the
// encoder's rate, where recorded, is a measurement of it).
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
  Vec3 misalignment_rad{Vec3::Zero()};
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
  double planned_rate_radps{0.0};            // the plan's rate
  std::optional<double> encoder_rate_radps;  // the encoder's mean rate, where recorded
  double encoder_rate_sigma_radps{0.0};
  double rate_radps{0.0};        // fitted (rate_fitted) or held at the encoder's / plan's value
  double rate_sigma_radps{0.0};  // 0 when held
  bool rate_fitted{false};
  std::size_t samples{0};
  std::optional<double> g_mps2;  // static segments: |S^-1 (y - b)| of the fixed sensors
};

/// The table axis' tilt from the vertical: one per distinct planned tilt.
struct TiltFit {
  double planned_rad{0.0};
  double tilt_rad{0.0};   // fitted, or held at the plan's (axis within 11.5 deg of vertical)
  double sigma_rad{0.0};
  bool fitted{false};
};

/// Residual RMS of one channel (m/s^2) over every sample of every segment.
using ChannelRms = std::array<Vec3, kSensors>;

/// The model check (docs/calibration.md, "Model check"): every (segment, sensor, axis) residual
/// projected on the segment's basis (the table angle's first harmonic, its rate terms, the
/// drive phase) against that channel's own noise, measured from the residual outside the basis.
struct ModelCheck {
  double harmonic_chi2{0.0};   // sum of the projections^2 / noise^2 over every block
  double harmonic_dof{0.0};    // projections - parameters
  double ratio() const noexcept { return harmonic_dof > 0.0 ? harmonic_chi2 / harmonic_dof : 0.0; }
  double p_value{1.0};         // P(chi^2(dof) > harmonic_chi2)
  double noise_ratio{1.0};     // measured / planned noise, rms over the channels
  int tests{0};                // per (sensor, axis) and per (segment, sensor) tests made
  /// The failing tests, worst first: "F1 y: chi2 812 on 180 dof (p 1e-90), worst in segment 3
  /// (plan.toml:40)".
  std::vector<std::string> failures;
};

struct CalibrationResult {
  std::uint16_t cluster_id{0};
  std::array<SensorCalibration, kSensors> sensors{};
  Vec3 vibration_factor{Vec3::Ones()};        // k_j: effective n_j omega_j / nominal
  Vec3 vibration_factor_sigma{Vec3::Zero()};
  /// D_j, F0 -> F_j (m; V_j vibrates about D_j / 2): the lever arms, fitted from the
  /// centripetal terms (the plan's geometry is the start value); nullopt: not fitted.
  std::optional<Vec3> spacing_m;
  Vec3 spacing_sigma_m{Vec3::Zero()};
  std::vector<TiltFit> tilts;
  std::vector<MountCalibration> mounts;
  std::vector<SegmentFit> segments;
  ChannelRms rms_before{};
  ChannelRms rms_after{};
  double chi2{0.0};
  double dof{0.0};
  double chi2_per_dof() const noexcept { return dof > 0.0 ? chi2 / dof : 0.0; }
  /// sqrt(max(1, chi2/dof)) * sqrt(max(1, model.ratio())): the noise level the data show and
  /// the structure the model leaves; the sigmas above include it.
  double sigma_scale{1.0};
  ModelCheck model;
  int passes{1};               // statistics rebuilt at the fitted rates passes - 1 times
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
  /// Model check: each test's false-alarm probability is model_check_level / tests
  /// (Bonferroni); a failing test is a warning naming its channel and segment.
  double model_check_level{1e-3};
  /// Above this harmonic chi^2 / dof the model leaves more structure than noise over the whole
  /// recording: kModel error (exit 65), nothing is written.
  double model_error_ratio{4.0};
  /// The statistics are rebuilt at the fitted rates while a segment's first-order rate term
  /// reaches beyond this (rad: |omega_fit - omega_stat| * half length) ...
  double rate_linear_reach_rad{1e-4};
  int max_passes{6};  // ... at most this many fits
  /// A fitted rate this far from the plan's (fraction, or 0.01 rad/s), with no encoder, is a
  /// warning; with an encoder, 4 sigma between the two is.
  double rate_warning_fraction{0.01};
  /// Called after every Ceres iteration (progress): iteration, cost, |gradient|.
  std::function<void(int, double, double)> progress;
};

/// Fits the model. `data`: the statistics at the rates of the encoder or the plan; `rebuild`
/// (statistics_source(), simulated_statistics_source()) rebuilds them at the fitted rates; empty,
/// one pass is made and a rate correction beyond the linear reach is a warning. Throws
/// CalibrationError: kUnobservable (rank-deficient plan: the message names the unobservable
/// parameters and what to add to the plan), kSolve (Ceres did not converge or the solution is
/// unusable), kModel (the model check fails beyond model_error_ratio), kData (too little data).
CalibrationResult calibrate(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                            const SolveOptions& options = {},
                            const StatisticsAtRates& rebuild = {});

/// The fit report (Markdown): residual RMS before/after per sensor and axis, chi^2/dof,
/// iterations and termination, |g| on the static segments, the recording and its hash.
std::string format_report(const TestPlan& plan, const RecordingReport& recording,
                          const CalibrationResult& result);

}  // namespace gyroless::calibration
