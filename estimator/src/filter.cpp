// The causal motion-model filter (docs/estimators.md, "Filter"; filter.hpp for the model).
//
// State x = (phi, w, alpha, j, s), 13 entries (indices 0, 1-3, 4-6, 7-9, 10-12): the entry of
// derivative order l (phi 0, w 1, alpha 2, j 3, s 4; T = kFilterTopOrder = 4 the highest) on
// body axis a is at_order(l, a). Per body axis the chain rate -> acceleration -> jerk -> snap
// (and, on x, roll angle -> rate) is an integrator chain driven by white crackle of spectral
// density q:
//   F(dt): x_l += sum over m >= 1 of x_(l+m) dt^m / m!   (phi likewise, from the x axis),
//   Q(dt)_ab = q dt^(2T+1 - la - lb) / ((T - la)! (T - lb)! (2T+1 - la - lb)),
// where la is the derivative order of entry a on the same axis, and 0 between axes: the
// covariance of the T-fold integrated white noise.
// Measurement: z = (w, alpha) of the estimate, R its covariance, H selects entries 1-6.
// The arithmetic uses the structure (the hot path of a live daemon, emulated slowly in a
// guest): F P F^T as column then row operations of the chain (about 400 multiplications, not
// 4 400), and the update from one Cholesky factor L of S = H P H^T + R: with W = L^-1 H P and
// v = L^-1 nu,  NIS = v^T v,  x += W^T v,  P -= W^T W,  the optimal-gain update
// P - K S K^T (K = P H^T S^-1); both covariances on their lower triangle, mirrored. The
// Joseph form equals it for the optimal gain; the test
// Filter.StructuredUpdateIsTheTextbookKalmanUpdate holds it to that.
// Innovation consistency: NIS = nu^T S^-1 nu (chi^2, 6 dof on a correct model), and each
// axis's own NIS of (w_a, alpha_a) (chi^2, 2 dof), every step: an event on one axis is diluted
// in the 6-dof NIS. And each axis's drift: the fading mean m_a <- l m_a + (1 - l) v_a of its
// whitened innovation v_a = L_a^-1 nu_a (L_a the Cholesky factor of that axis's 2x2 block of
// S). On a consistent filter the v_a are white N(0, I), so (1 + l)/(1 - l) |m_a|^2 is chi^2
// with 2 dof too; a lag that builds over a few steps (the slow start of a kick) moves the mean
// before any one innovation is an outlier. When any is above its innovation_false_alarm
// point, the process noise of this step is opened, on the axes whose own innovation is
// alarming (all three where none is alone), by the smallest factor (a power of 2, up to 2^56)
// that brings those axes' own NIS to a quarter of its expectation: a spin-up or a kick opens
// the filter on its axis for as long as the innovations say so, and it closes again by
// itself; the other axes keep filtering. An opening persists into the next steps, halving
// each, but never above what covers the vehicle's sustained crackle c (c^2 dt / q): a jump of
// the jerk or snap is taken in its step, and the ramp after it is filtered again.
// The static error of alpha: where the estimates carry a static part, its share in alpha
// (common to consecutive samples, so the filter would integrate it into the rate) is estimated
// per axis from the rate's one-signed innovation and taken out of each estimate before it is
// fused (update_alpha_bias: a first-order loop of time constant static_bias_time_s).
// Sign: the data of a sign-ambiguous estimate (fixed-only, cos ~ 0) do not tell w from -w, so
// the filter takes the sign its prediction is nearer; an estimate whose sign is determined and
// whose innovation only -w explains (the filter's rate has the wrong sign) restarts it.
#include "gyroless/estimator/filter.hpp"

#include "filter_measurement.hpp"
#include "filter_model.hpp"

#include "gyroless/core/chi2.hpp"

#include <Eigen/Cholesky>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

namespace gyroless {

namespace {

/// Largest opening of the process noise, as a power of 2 (2^56 ~ 7e16: from a steady state it
/// lets alpha jump by 10^6 rad/s^2 in one 0.5 ms step; beyond that the filter restarts from
/// the estimate).
constexpr int kMaxOpening = 56;
/// The opened step's innovation on each opened axis (w_a, alpha_a: 2 degrees of freedom,
/// expectation 2): a quarter of it, so that an opened filter follows the motion rather than
/// trailing it. Chosen on the spin-up and kick of estimator/tests/coning_flight.hpp over 24
/// seeds (not the tests' seeds): the expectation itself (2) left the kick axis's alpha at
/// 1.6x per-sample on the worst seed, a quarter at 1.37-1.50x.
constexpr double kOpenedAxisNis = 0.5;
/// The drift's fading factor l (memory (1 + l)/(1 - l) = 7 steps, 3.5 ms at 2 kHz). Chosen on
/// the same 24 seeds: with the single-step tests alone, the kick's q-dot was 1.53x per-sample
/// on the worst seed (2 clusters), the filter lagging for 5 steps before it opened; with the
/// drift, 1.10x (0.65: 1.10x; 0.85: 1.05-1.10x). The steady state is unchanged (within 0.003).
constexpr double kDriftMemory = 0.75;
/// The static alpha error's loop runs on an axis opened on less than this share of its recent
/// steps (a fading mean over static_bias_time_s). Chosen on uncalibrated sensors (the paper's
/// errors, StaticErrors.TheFilterIsHonestOnUncalibratedSensorsWithGls), where the filter opens
/// on 94-99 % of the steps: with the loop on every closed step the smoothed r-dot's e / sigma
/// fell from 0.54-0.59 to 0.40-0.41 (its error smaller, its sigma, with the whole static part,
/// not), at 0.5 to 0.46-0.48, at 0.25 to 0.51-0.56. Measured in docs/estimators.md section 7.
constexpr double kBiasOpenShare = 0.25;

}  // namespace

std::optional<FilterMode> parse_filter_mode(std::string_view name) noexcept {
  for (std::size_t i = 0; i < kAllFilterModes.size(); ++i)
    if (kFilterModeNames[i] == name) return kAllFilterModes[i];
  return std::nullopt;
}

const char* to_string(FilterMode m) noexcept {
  for (std::size_t i = 0; i < kAllFilterModes.size(); ++i)
    if (kAllFilterModes[i] == m) return kFilterModeNames[i].data();  // literals: terminated
  return "?";
}

RateFilter::RateFilter(const FilterOptions& options) noexcept
    : options_(options),
      q_(options.jerk_radps3 * options.jerk_radps3 *
         std::pow(2.0 * std::numbers::pi * options.bandwidth_hz, 2 * (kFilterTopOrder - 3) + 1)),
      nis_limit_(chi2_threshold(6, options.innovation_false_alarm)),
      axis_nis_limit_(chi2_threshold(2, options.innovation_false_alarm)) {}

StateMat RateFilter::transition(double dt) noexcept {
  const auto c = taylor(dt);
  StateMat f = StateMat::Identity();
  for_each_chain_term([&](int to, int from, int m) { f(to, from) = c[static_cast<std::size_t>(m)]; });
  return f;
}

StateMat RateFilter::process_noise(double dt, double q) noexcept {
  return process_noise(dt, Vec3::Constant(q));
}

StateMat RateFilter::process_noise(double dt, const Vec3& q) noexcept {
  constexpr int kPowers = 2 * kTop + 2;
  double factorial[kTop + 1], power_of[kPowers];
  factorial[0] = 1.0;
  for (int k = 1; k <= kTop; ++k) factorial[k] = factorial[k - 1] * k;
  power_of[0] = 1.0;
  for (int k = 1; k < kPowers; ++k) power_of[k] = power_of[k - 1] * dt;
  StateMat out = StateMat::Zero();
  for (int axis = 0; axis < 3; ++axis) {
    // (index, derivative order) of the chain on this axis.
    int index[kTop + 1], order[kTop + 1], n = 0;
    if (axis == 0) {
      index[n] = kPhi;
      order[n++] = 0;
    }
    for (int l = 1; l <= kTop; ++l) {
      index[n] = at_order(l, axis);
      order[n++] = l;
    }
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b) {
        const int power = 2 * kTop + 1 - order[a] - order[b];
        out(index[a], index[b]) =
            q[axis] * power_of[power] / (factorial[kTop - order[a]] * factorial[kTop - order[b]] * power);
      }
  }
  return out;
}

void RateFilter::reset() noexcept {
  initialised_ = false;
  fused_ = false;
  x_.setZero();
  p_.setZero();
  static_.setZero();
  roll_static_sigma_ = 0.0;
}

void RateFilter::reset_roll() noexcept {
  x_[kPhi] = 0.0;
  p_.row(kPhi).setZero();
  p_.col(kPhi).setZero();
  roll_static_sigma_ = 0.0;
}

void RateFilter::start(const Vec6& z, const Mat6& r, double t, bool keep_roll) noexcept {
  const double phi = keep_roll ? x_[kPhi] : 0.0;
  const double phi_var = keep_roll ? p_(kPhi, kPhi) : 0.0;
  if (!keep_roll) roll_static_sigma_ = 0.0;
  x_.setZero();
  p_.setZero();
  x_[kPhi] = phi;
  p_(kPhi, kPhi) = phi_var;
  x_.segment<6>(kW) = z;
  p_.block<6, 6>(kW, kW) = r;
  // The jerk and snap are not measured: their priors are the vehicle's jerk amplitude J and
  // J w_b (the snap of coning at the bandwidth).
  double amplitude = options_.jerk_radps3;
  for (int l = 3; l <= kTop; ++l) {
    for (int a = 0; a < 3; ++a) p_(at_order(l, a), at_order(l, a)) = amplitude * amplitude;
    amplitude *= 2.0 * std::numbers::pi * options_.bandwidth_hz;
  }
  t_ = t;
  opening_ = Vec3::Ones();
  drift_.setZero();
  if (!keep_roll) {  // a restart keeps them: they belong to the sensors
    alpha_bias_.setZero();
    open_share_.setZero();
  }
  initialised_ = true;
}

void RateFilter::update_alpha_bias(const Estimate& m, const Vec6& z, const Mat6& r, const StateVec& x_pred,
                                   const Vec3& opening, double dt) noexcept {
  // A static error b of the estimates' alpha, integrated through dw/dt = alpha, leaves the
  // predicted rate ahead of the measured one by b dt / K in the steady state (K the rate's
  // gain, p_post / r on its axis): the innovation nu_w = z_w - w_pred has mean -b dt / K. The
  // integral step b <- b - (K / T) nu_w takes out dt / T of what is left of b per step,
  // whatever the sample rate: a loop with time constant T. That holds where the filter runs
  // closed: not on a step that opened the axis (its innovation is the motion's lag), and not
  // on an axis opened on a quarter or more of its recent steps (over T), where the filter
  // follows the per-sample estimates (uncalibrated sensors): there the bias decays to zero
  // with the same time constant. Never beyond 4 static sigmas of alpha. A time constant
  // shorter than two steps would overshoot (more than all of b out per step): the loop then
  // takes out half per step.
  const double step = std::min(1.0, dt / options_.static_bias_time_s);
  const bool overshoots = step > 0.5;
  for (int a = 0; a < 3; ++a) {
    const bool opened_now = opening[a] > 1.0;
    open_share_[a] += step * ((opened_now ? 1.0 : 0.0) - open_share_[a]);
    if (open_share_[a] >= kBiasOpenShare) {
      alpha_bias_[a] *= 1.0 - step;
      continue;
    }
    const double r_ww = r(a, a);
    if (opened_now || !(r_ww > 0.0)) continue;
    const int iw = kW + a;
    const double gain = std::clamp(p_(iw, iw) / r_ww, 0.0, 1.0);
    const double limit = 4.0 * std::sqrt(std::max(0.0, m.cov_static(3 + a, 3 + a)));
    const double k = overshoots ? gain * 0.5 / dt : gain / options_.static_bias_time_s;
    alpha_bias_[a] = std::clamp(alpha_bias_[a] - k * (z[a] - x_pred[iw]), -limit, limit);
  }
}

void RateFilter::take_static(const Estimate& m, bool flipped, double dt) noexcept {
  static_ = symmetric(m.cov_static);
  if (flipped) flip_cross(static_);
  // The static error of p is common to the samples of the step and to the steps around it:
  // its integral into the roll angle is bounded by the sum of its sigmas (Minkowski), not
  // the root sum of their squares.
  roll_static_sigma_ += std::sqrt(std::max(0.0, static_(0, 0))) * dt;
}

FilteredEstimate RateFilter::output(const Estimate& m, std::uint32_t extra_flags,
                                    double inflation) const noexcept {
  FilteredEstimate out;
  out.estimate = m;
  out.estimate.w = x_.segment<3>(kW);
  out.estimate.alpha = x_.segment<3>(kAlpha);
  out.estimate.cov = p_.block<6, 6>(kW, kW) + static_;
  out.estimate.cov_static = static_;
  out.estimate.flags = m.flags | extra_flags;
  out.roll_rad = x_[kPhi];
  out.roll_sigma_rad = std::sqrt(std::max(0.0, p_(kPhi, kPhi)) + roll_static_sigma_ * roll_static_sigma_);
  out.inflation = inflation;
  return out;
}

FilteredEstimate RateFilter::update(const Estimate& m) noexcept {
  fused_ = false;
  const bool usable = m.usable() && std::isfinite(m.t) && m.w.allFinite() && m.alpha.allFinite() &&
                      m.cov.allFinite();
  if (!usable || (initialised_ && !(m.t > t_))) {
    FilteredEstimate out;
    out.estimate = m;
    if (initialised_ && std::isfinite(m.t) && m.t > t_) {  // the roll angle, predicted
      const double dt = m.t - t_;
      const StateMat f = transition(dt);
      out.roll_rad = f.row(kPhi).dot(x_);
      const double roll_static = roll_static_sigma_ + std::sqrt(std::max(0.0, static_(0, 0))) * dt;
      out.roll_sigma_rad = std::sqrt(
          std::max(0.0, f.row(kPhi).dot(p_ * f.row(kPhi).transpose()) + process_noise(dt, q_)(kPhi, kPhi)) +
          roll_static * roll_static);
    } else {
      out.roll_rad = x_[kPhi];
      out.roll_sigma_rad =
          std::sqrt(std::max(0.0, p_(kPhi, kPhi)) + roll_static_sigma_ * roll_static_sigma_);
    }
    return out;
  }

  Vec6 z = measurement_of(m);
  Mat6 r = fused_covariance(m);
  // The static error of alpha estimated so far, out of the measurement (its sign does not
  // depend on the rate's, so before any flip).
  const bool with_bias = initialised_ && m.has_static() && options_.static_bias_time_s > 0.0;
  if (with_bias) z.tail<3>() -= alpha_bias_;
  const bool ambiguous = (m.flags & kFlagSignAmbiguous) != 0;
  if (!initialised_) {
    start(z, r, m.t, false);
    take_static(m, false, 0.0);
    step_ = StepInfo{m.t, true, 0.0, Vec3::Ones(), z, r};
    fused_ = true;
    return output(m, kFlagFilterReset, 1.0);
  }

  const double dt = m.t - t_;
  const StateVec x_pred = predict_state(x_, dt);
  const StateMat fpf = predict_covariance(p_, dt);
  // The sample period is nearly always the last one's, up to the rounding of the timestamps
  // it is the difference of (1e-9 of it changes Q by 1e-8 of itself, far below its accuracy).
  if (!(std::abs(dt - q_dt_) <= 1e-9 * q_dt_)) {
    q_dt_ = dt;
    q_step_ = process_noise(dt, q_);
    // The opening o at which the white crackle's snap increment over one step, sqrt(o q dt),
    // is the sustained crackle's c dt; to the nearest power of 2, as every opening is.
    const double cover = options_.sustained_crackle_radps5 * options_.sustained_crackle_radps5 * dt / q_;
    persist_cap_ = cover > 1.0 ? std::ldexp(1.0, static_cast<int>(std::lround(std::log2(cover)))) : 1.0;
  }
  const StateMat& q = q_step_;
  // Start again from this estimate (with the sign chosen so far), the roll angle predicted
  // across the step.
  // Whether z (and r) carry the opposite sign of the estimate's w.
  const auto flipped = [&]() noexcept { return z.head<3>().dot(m.w) < 0.0; };
  const auto restart = [&]() noexcept {
    x_ = x_pred;
    p_ = fpf + q;
    start(z, r, m.t, true);
    take_static(m, flipped(), dt);
    step_ = StepInfo{m.t, true, dt, Vec3::Ones(), z, r};
    fused_ = true;
    return output(m, kFlagFilterReset, 1.0);
  };
  if (dt > options_.reset_gap_s) {
    if (ambiguous && z.head<3>().dot(x_pred.segment<3>(kW)) < 0.0) flip_sign(z, r);
    return restart();  // a long gap
  }

  // The innovation nu, the Cholesky factor of its covariance S and v = L^-1 nu; NIS = |v|^2.
  Eigen::LLT<Mat6> llt;
  Vec6 v;
  const auto innovation = [&](const StateMat& p_pred) noexcept {
    const Vec6 nu = z - x_pred.segment<6>(kW);
    return mahalanobis(llt, p_pred.block<6, 6>(kW, kW) + r, nu, v);
  };
  StateMat p_pred = fpf + q;
  double nis = innovation(p_pred);
  // The other sign: chosen freely where the data cannot fix it; a restart where they do and
  // only it explains the data (which it can only do where this sign's innovation is alarming).
  if (ambiguous || nis > nis_limit_) {
    Vec6 z_flip = z;
    Mat6 r_flip = r;
    flip_sign(z_flip, r_flip);
    const Vec6 nu_flip = z_flip - x_pred.segment<6>(kW);
    const double nis_flip = mahalanobis(p_pred.block<6, 6>(kW, kW) + r_flip, nu_flip);
    if (nis_flip < nis) {
      if (ambiguous) {
        z = z_flip;
        r = r_flip;
        nis = innovation(p_pred);
      } else if (nis > nis_limit_) {
        return restart();  // the filter's sign was wrong
      }
    }
  }
  // An opening persists, halving each step, unless the innovation asks for more: a motion
  // that left the model once (the start of a spin-up or kick) is still leaving it next step.
  // But only as far as the vehicle's sustained crackle needs: the 2^42 that takes up a
  // spin-up's first step, kept, would leave its ramp unfiltered for 42 steps.
  Vec3 opening = (0.5 * opening_).cwiseMin(persist_cap_).cwiseMax(1.0);
  if (opening.maxCoeff() > 1.0) {
    p_pred = fpf + opened(q, opening);
    nis = innovation(p_pred);
  }
  // Each axis on its own too: a single-axis deviation at the 2-dof alarm point (18.4 at
  // 1e-4) leaves the 6-dof NIS near 22, below its 27.9; a kick was found only late. And each
  // axis's drift, which finds a lag that grows by less than an outlier per step.
  bool alarming[3] = {};
  constexpr double kDriftScale = (1.0 + kDriftMemory) / (1.0 - kDriftMemory);
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector2d va;
    if (!axis_innovation(p_pred, r, z, x_pred, a, va)) {
      alarming[a] = true;
      continue;
    }
    drift_.col(a) = kDriftMemory * drift_.col(a) + (1.0 - kDriftMemory) * va;
    alarming[a] = va.squaredNorm() > axis_nis_limit_ ||
                  kDriftScale * drift_.col(a).squaredNorm() > axis_nis_limit_;
  }
  if (nis > nis_limit_ || alarming[0] || alarming[1] || alarming[2]) {
    // The motion left the model: on the axes that left it, the smallest opening 2^k of this
    // step's process noise that makes the innovation consistent (bisection on k).
    const auto n_of = [](const bool (&axes)[3]) noexcept {
      return (axes[0] ? 1 : 0) + (axes[1] ? 1 : 0) + (axes[2] ? 1 : 0);
    };
    // NIS of the (w_a, alpha_a) of the axes in `axes` alone (+inf where their block of S is
    // not positive definite).
    const auto subset_nis = [&](const StateMat& p_pred_k, const bool (&axes)[3]) noexcept {
      int idx[6], n = 0;
      for (int a = 0; a < 3; ++a)
        if (axes[a]) idx[n++] = a;
      for (int a = 0; a < 3; ++a)
        if (axes[a]) idx[n++] = 3 + a;
      using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;
      using SmallVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;
      Small sa(n, n);
      SmallVec nua(n);
      for (int i = 0; i < n; ++i) {
        nua[i] = z[idx[i]] - x_pred[kW + idx[i]];
        for (int j = 0; j < n; ++j) sa(i, j) = p_pred_k(kW + idx[i], kW + idx[j]) + r(idx[i], idx[j]);
      }
      const Eigen::LLT<Small> l(sa);
      if (l.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
      return nua.dot(l.solve(nua));
    };
    const int n_alarming = n_of(alarming);
    const auto open_on = [&](const bool (&axes)[3]) noexcept {
      const auto at = [&](int k) noexcept {
        Vec3 o = opening;
        for (int a = 0; a < 3; ++a)
          if (axes[a]) o[a] = std::max(o[a], std::ldexp(1.0, k));
        return o;
      };
      double widest = 1.0;
      for (int a = 0; a < 3; ++a)
        if (axes[a]) widest = std::max(widest, opening[a]);
      int lo = std::ilogb(widest), hi = kMaxOpening;
      // The opened axes' own innovation (2 degrees of freedom per axis) down to a quarter of
      // its expectation: what an event leaves in the prediction is lag, not noise, so the
      // axis is opened past the point where its NIS merely looks consistent.
      const auto consistent = [&](int k) noexcept {
        return subset_nis(fpf + opened(q, at(k)), axes) <= kOpenedAxisNis * n_of(axes);
      };
      if (!consistent(hi)) return false;
      while (hi - lo > 1) {
        const int mid = (lo + hi) / 2;
        if (!consistent(mid)) {
          lo = mid;
        } else {
          hi = mid;
        }
      }
      opening = at(hi);
      return true;
    };
    constexpr bool kEveryAxis[3] = {true, true, true};
    const bool opened_some = n_alarming > 0 && n_alarming < 3 && open_on(alarming);
    if (!opened_some && !open_on(kEveryAxis)) {
      return restart();  // not even that: the model has nothing to say about this estimate
    }
    p_pred = fpf + opened(q, opening);
    nis = innovation(p_pred);
    // An opened axis has taken up its lag: its drift starts again from nothing.
    for (int a = 0; a < 3; ++a)
      if (opening[a] > 1.0) drift_.col(a).setZero();
  }
  if (!std::isfinite(nis)) return restart();  // S not positive definite

  // W = L^-1 H P (the factor of this innovation); x += W^T v, P -= W^T W.
  Eigen::Matrix<double, 6, kFilterStates> w = p_pred.middleRows<6>(kW);
  forward_substitute(llt.matrixLLT(), w);
  x_ = x_pred + w.transpose() * v;
  // P = P- - W^T W on the lower triangle (W's columns are contiguous), mirrored.
  for (int j = 0; j < kFilterStates; ++j)
    for (int i = j; i < kFilterStates; ++i) p_(i, j) = p_pred(i, j) - w.col(i).dot(w.col(j));
  p_.triangularView<Eigen::StrictlyUpper>() = p_.transpose();
  if (with_bias) update_alpha_bias(m, z, r, x_pred, opening, dt);
  t_ = m.t;
  take_static(m, flipped(), dt);
  step_ = StepInfo{m.t, false, dt, opening, z, r};
  opening_ = opening;
  fused_ = true;
  return output(m, 0u, opening.maxCoeff());
}

}  // namespace gyroless
