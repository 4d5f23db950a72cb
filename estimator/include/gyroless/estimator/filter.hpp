// Motion-model filtering of the body's rate over time (docs/estimators.md, "Filter").
//
// Every per-sample estimate (one cluster, or the fusion of several) is optimal for its sample
// alone; the body's motion is smooth, so a recursive filter over the state
//   x = (phi, w, alpha, j, s)   roll angle (rad), rate (rad/s), angular acceleration
//                               (rad/s^2), jerk (rad/s^3) and snap (rad/s^4), body axes,
//                               13 states,
// driven by white angular crackle (the snap is a random walk) and fed with each estimate and
// its covariance as a measurement of (w, alpha), carries the information of many samples into
// each output. RateFilter is the causal (forward) filter: one output per input, usable live.
// RtsSmoother runs the same filter forward over a whole recording, keeps every step, lets the
// forward pass's openings of the process noise persist backward in time too, filters again
// where they grew and runs the Rauch-Tung-Striebel backward pass (post-flight analysis, replay
// only).
//
// RateFilter::update() allocates nothing and throws nothing.
#pragma once

#include "gyroless/estimator/estimate.hpp"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <deque>
#include <optional>
#include <string_view>
#include <vector>

namespace gyroless {

enum class FilterMode { kOff, kForward, kSmoother };
/// Every mode and its configuration name (one table for config, logs and docs).
inline constexpr std::array<FilterMode, 3> kAllFilterModes = {FilterMode::kOff, FilterMode::kForward,
                                                              FilterMode::kSmoother};
inline constexpr std::array<std::string_view, 3> kFilterModeNames = {"off", "forward", "smoother"};
std::optional<FilterMode> parse_filter_mode(std::string_view name) noexcept;  // "off", ...
const char* to_string(FilterMode m) noexcept;

struct FilterOptions {
  FilterMode mode{FilterMode::kOff};
  /// The process noise, from the vehicle: coning of angular-jerk amplitude `jerk_radps3` at up
  /// to `bandwidth_hz` (w_b = 2 pi bandwidth), whose snap then reaches jerk w_b. The snap is a
  /// random walk of crackle spectral density
  ///   q = (jerk w_b)^2 w_b = jerk^2 w_b^3   (rad^2/s^9),
  /// which lets it change by its own amplitude within one period of the fastest mode.
  double jerk_radps3{1e4};
  double bandwidth_hz{10.0};
  /// The largest angular crackle (rate of change of the snap) the vehicle sustains over many
  /// samples, the ramp of a spin-up or a kick: an opening of the process noise persists from
  /// step to step at most as far as covers it, c^2 dt / q. A larger opening (the jerk step
  /// that starts a spin-up) is taken in its one step. The design vehicle's spin-up, 30 -> 94
  /// rad/s in 10 ms, has pi^4 dw / (2 T^4) = 3.1e11 if it is a raised cosine (a smoothstep
  /// has none: its snap is constant between the two jumps).
  double sustained_crackle_radps5{3e11};
  /// Innovation consistency: an innovation whose squared Mahalanobis distance exceeds the
  /// chi^2 point of this probability (6 degrees of freedom; 2 for one axis's own (w_a,
  /// alpha_a), alone or as its fading mean over the last few steps) says the motion left the
  /// model (a spin-up, a kick): the process noise of that step is opened until the
  /// innovation is consistent again.
  double innovation_false_alarm{1e-4};
  /// A gap between usable estimates longer than this restarts the filter (the prediction's
  /// uncertainty is then larger than one measurement's anyway). The roll angle continues.
  double reset_gap_s{0.05};
  /// The static error of alpha (Estimate::cov_static: the calibration's residual scale factor
  /// and cross-axis errors times the centripetal terms, accelerometer biases) is common to
  /// consecutive samples, and the filter would integrate it through dw/dt = alpha into the
  /// rate. Where the estimates carry a static part, a bias of their alpha is estimated per
  /// axis from the rate's innovation, which it makes one-signed, and taken out of the
  /// measurement; its loop closes with this time constant (s; 0: not estimated). It runs
  /// where the filter runs closed (an axis opened on less than a quarter of its recent
  /// steps) and stays within 4 static sigmas of alpha (docs/estimators.md section 7).
  double static_bias_time_s{0.02};
};

/// The filter's output for one input estimate.
struct FilteredEstimate {
  Estimate estimate;        // w, alpha and their covariance from the filter; the input's flags
                            // (| kFlagFilterReset); the input itself where it was not usable
  double roll_rad{0.0};     // integrated roll angle since start or reset_roll() (rad)
  double roll_sigma_rad{0.0};
  double inflation{1.0};    // largest factor the process noise of this step was opened by on
                            // an axis (1: none)
};

/// The highest derivative of the rate in the filter's state, as a derivative order of the
/// attitude (w 1, alpha 2, jerk 3, snap 4): the state is the roll angle and, per body axis,
/// every order from the rate up to this one.
inline constexpr int kFilterTopOrder = 4;
inline constexpr int kFilterStates = 1 + 3 * kFilterTopOrder;

/// The causal filter.
class RateFilter {
 public:
  using StateVec = Eigen::Matrix<double, kFilterStates, 1>;
  using StateMat = Eigen::Matrix<double, kFilterStates, kFilterStates>;

  explicit RateFilter(const FilterOptions& options) noexcept;

  /// One estimate in, one out. An unusable estimate is not fused: the output is the input
  /// unchanged (the state is predicted across it at the next usable one). Estimates must come
  /// in time order; one whose time does not advance is returned unchanged and not fused.
  FilteredEstimate update(const Estimate& measurement) noexcept;

  /// Forget everything (the next usable estimate starts the filter and the roll angle at 0).
  void reset() noexcept;
  /// Roll angle 0 (exactly, sigma 0) from now on; the rate state is kept.
  void reset_roll() noexcept;

  bool initialised() const noexcept { return initialised_; }
  const FilterOptions& options() const noexcept { return options_; }
  /// The state after the last update and its covariance.
  const StateVec& state() const noexcept { return x_; }
  const StateMat& covariance() const noexcept { return p_; }
  /// The static error of the estimates' alpha the filter takes out of them
  /// (FilterOptions::static_bias_time_s; zero where they carry no static part).
  const Vec3& alpha_bias() const noexcept { return alpha_bias_; }

  /// What one fused step was, for the smoother: the updated state and covariance, the
  /// transition that led to it (over dt, with crackle density q per body axis, opened on the
  /// axes where the innovation asked for it) and the measurement fused. The prediction is
  /// recomputed from these.
  struct Step {
    double t{0.0};
    bool reset{false};  // the filter (re)started here: no transition from the previous step
    double dt{0.0};
    Vec3 q{Vec3::Zero()};
    StateVec x{StateVec::Zero()};
    StateMat p{StateMat::Zero()};
    Mat6 cov_static{Mat6::Zero()};  // the fused estimate's static part (added to the output's)
    double roll_static_sigma{0.0};  // the roll angle's share of the static errors (added)
    Vec6 z{Vec6::Zero()};           // the (w, alpha) fused, with the sign the filter chose
    Mat6 r{Mat6::Zero()};           // the covariance it was fused with
    Vec3 opening{Vec3::Ones()};     // q over the unopened density, per axis
    double persist_cap{1.0};        // the largest opening that persists from step to step
  };
  /// The last fused step (valid after an update() that fused): its x and p are the state
  /// and covariance, copied here only for whoever asks (the smoother), not on every update.
  Step last_step() const noexcept {
    return Step{step_.t, step_.reset, step_.dt, step_.opening * q_, x_, p_, static_, roll_static_sigma_,
                step_.z, step_.r, step_.opening, persist_cap_};
  }
  bool last_fused() const noexcept { return fused_; }

  /// The transition over dt and its process noise (white crackle of density q, or q[a] on body
  /// axis a), exposed for the tests and the docs' derivation.
  static StateMat transition(double dt) noexcept;
  static StateMat process_noise(double dt, double q) noexcept;
  static StateMat process_noise(double dt, const Vec3& q) noexcept;

 private:
  void start(const Vec6& z, const Mat6& r, double t, bool keep_roll) noexcept;
  /// The fused estimate's static part (its w's sign as fused) and the roll angle's share.
  void take_static(const Estimate& m, bool flipped, double dt) noexcept;
  /// One step of the static alpha error's loop (FilterOptions::static_bias_time_s), after the
  /// update: z and r as fused, x_pred the prediction, opening this step's.
  void update_alpha_bias(const Estimate& m, const Vec6& z, const Mat6& r, const StateVec& x_pred,
                         const Vec3& opening, double dt) noexcept;
  FilteredEstimate output(const Estimate& m, std::uint32_t extra_flags, double inflation) const noexcept;

  FilterOptions options_;
  double q_{0.0};              // snap spectral density
  double nis_limit_{0.0};      // chi^2_6 point of innovation_false_alarm
  double axis_nis_limit_{0.0}; // chi^2_2 point of innovation_false_alarm (one axis)
  bool initialised_{false};
  double t_{0.0};
  StateVec x_{StateVec::Zero()};
  StateMat p_{StateMat::Zero()};
  Mat6 static_{Mat6::Zero()};       // the last fused estimate's static part
  double roll_static_sigma_{0.0};   // its integral into the roll angle, sum of sigma dt
  struct StepInfo {
    double t{0.0};
    bool reset{false};
    double dt{0.0};
    Vec3 opening{Vec3::Ones()};
    Vec6 z{Vec6::Zero()};
    Mat6 r{Mat6::Zero()};
  };
  StepInfo step_;              // the last fused step's t, reset, dt, opening, z and r (its x, p: x_, p_)
  bool fused_{false};
  Vec3 opening_{Vec3::Ones()}; // the last step's opening of the process noise, per axis
  Vec3 alpha_bias_{Vec3::Zero()};  // the estimated static error of the estimates' alpha
  Vec3 open_share_{Vec3::Zero()};  // per axis, the fading share of its steps that opened it
  /// Per body axis (columns), the fading mean of its whitened (w_a, alpha_a) innovation:
  /// zero-mean while the model holds, drifting when the filter starts to lag.
  Eigen::Matrix<double, 2, 3> drift_{Eigen::Matrix<double, 2, 3>::Zero()};
  double q_dt_{-1.0};          // the step q_step_ = process_noise(q_dt_, q_) is for
  StateMat q_step_{StateMat::Zero()};
  double persist_cap_{1.0};    // the largest opening that persists over q_dt_ (a power of 2)
};

/// The fixed-interval smoother: feed every estimate of a recording with add(), then smooth().
class RtsSmoother {
 public:
  explicit RtsSmoother(const FilterOptions& options);
  /// Runs the forward filter on `measurement` and keeps the step (allocates). Returns the
  /// forward pass's output (valid until the next add()); last_fused() says whether it fused.
  const FilteredEstimate& add(const Estimate& measurement);
  bool last_fused() const noexcept { return filter_.last_fused(); }
  /// The smoothed outputs, one per add() in order: the forward filter's flags, the smoothed
  /// state and covariance where it fused, the input where it did not. Computed in place in
  /// what add() kept, which it consumes (size() is 0 after it): call it once, after the last
  /// add().
  std::vector<FilteredEstimate> smooth();
  std::size_t size() const noexcept { return outputs_.size(); }

 private:
  RateFilter filter_;
  std::vector<FilteredEstimate> outputs_;  // the forward pass's outputs
  // One per fused output; a deque, so that growing it never holds two copies (2.2 kB each).
  std::deque<RateFilter::Step> steps_;
  std::vector<std::int64_t> step_of_;      // index into steps_ per output (-1: not fused)
};

}  // namespace gyroless
