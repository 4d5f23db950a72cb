// The causal motion-model filter (docs/estimators.md, "Filter"; filter.hpp for the model).
//
// State x = (phi, w, alpha, j), 10 entries (indices 0, 1-3, 4-6, 7-9). Per body axis the chain
// rate -> acceleration -> jerk (and, on x, roll angle -> rate) is an integrator chain driven by
// white snap of spectral density q:
//   F(dt): w += alpha dt + j dt^2/2,  alpha += j dt,  phi += p dt + alpha_x dt^2/2 + j_x dt^3/6,
//   Q(dt)_ab = q dt^(7 - la - lb) / ((3 - la)! (3 - lb)! (7 - la - lb)),
// where la is the derivative order of entry a (phi 0, w 1, alpha 2, j 3) on the same axis, and
// 0 between axes: the covariance of the 3-fold integrated white noise.
// Measurement: z = (w, alpha) of the estimate, R its covariance, H selects entries 1-6. The
// update is the Kalman update in Joseph form.
// Innovation consistency: NIS = nu^T S^-1 nu (chi^2, 6 dof on a correct model). Above its
// innovation_false_alarm point, the process noise of this step is scaled by the smallest
// lambda (a power of 2, up to 2^80) that brings NIS back to that point: a spin-up or a kick
// opens the filter for as long as the innovations say so, and it closes again by itself.
// Sign: the data of a sign-ambiguous estimate (fixed-only, cos ~ 0) do not tell w from -w, so
// the filter takes the sign its prediction is nearer; an estimate whose sign is determined and
// whose innovation only -w explains (the filter's rate has the wrong sign) restarts it.
#include "gyroless/estimator/filter.hpp"

#include "gyroless/core/chi2.hpp"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace gyroless {

namespace {

using Vec10 = RateFilter::Vec10;
using Mat10 = RateFilter::Mat10;
using Mat106 = Eigen::Matrix<double, 10, 6>;

constexpr int kPhi = 0, kW = 1, kAlpha = 4, kJerk = 7;
/// Largest opening of the process noise, as a power of 2 (2^80 ~ 1e24: from a steady state it
/// lets alpha jump by 10^5 rad/s^2 in one 0.5 ms step).
constexpr int kMaxOpening = 80;
/// The opened step's innovation: its expectation (6 degrees of freedom), so that an opened
/// filter follows the motion rather than trailing it at the edge of the alarm.
constexpr double kOpenedNis = 6.0;

Vec6 measurement_of(const Estimate& m) noexcept {
  Vec6 z;
  z << m.w, m.alpha;
  return z;
}

Mat6 symmetric(const Mat6& c) noexcept { return 0.5 * (c + c.transpose()); }

/// nu^T S^-1 nu, or +inf when S is not positive definite.
double mahalanobis(const Mat6& s, const Vec6& nu) noexcept {
  const Eigen::LLT<Mat6> llt(s);
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  return nu.dot(llt.solve(nu));
}

/// The measurement with the opposite global sign of w: (-w, alpha), and the cross covariance
/// of w and alpha flipped with it.
void flip_sign(Vec6& z, Mat6& r) noexcept {
  z.head<3>() = -z.head<3>();
  r.topRightCorner<3, 3>() = -r.topRightCorner<3, 3>();
  r.bottomLeftCorner<3, 3>() = -r.bottomLeftCorner<3, 3>();
}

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
      q_(options.jerk_radps3 * options.jerk_radps3 * 2.0 * std::numbers::pi * options.bandwidth_hz),
      nis_limit_(chi2_threshold(6, options.innovation_false_alarm)) {}

Mat10 RateFilter::transition(double dt) noexcept {
  Mat10 f = Mat10::Identity();
  for (int a = 0; a < 3; ++a) {
    f(kW + a, kAlpha + a) = dt;
    f(kW + a, kJerk + a) = 0.5 * dt * dt;
    f(kAlpha + a, kJerk + a) = dt;
  }
  f(kPhi, kW) = dt;
  f(kPhi, kAlpha) = 0.5 * dt * dt;
  f(kPhi, kJerk) = dt * dt * dt / 6.0;
  return f;
}

Mat10 RateFilter::process_noise(double dt, double q) noexcept {
  constexpr double kFactorial[4] = {1.0, 1.0, 2.0, 6.0};
  double power_of[8];
  power_of[0] = 1.0;
  for (int k = 1; k < 8; ++k) power_of[k] = power_of[k - 1] * dt;
  Mat10 out = Mat10::Zero();
  for (int axis = 0; axis < 3; ++axis) {
    // (index, derivative order) of the chain on this axis.
    int index[4], order[4], n = 0;
    if (axis == 0) {
      index[n] = kPhi;
      order[n++] = 0;
    }
    for (const int base : {kW, kAlpha, kJerk}) {
      index[n] = base + axis;
      order[n++] = base == kW ? 1 : (base == kAlpha ? 2 : 3);
    }
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b) {
        const int power = 7 - order[a] - order[b];
        out(index[a], index[b]) =
            q * power_of[power] / (kFactorial[3 - order[a]] * kFactorial[3 - order[b]] * power);
      }
  }
  return out;
}

void RateFilter::reset() noexcept {
  initialised_ = false;
  fused_ = false;
  x_.setZero();
  p_.setZero();
}

void RateFilter::reset_roll() noexcept {
  x_[kPhi] = 0.0;
  p_.row(kPhi).setZero();
  p_.col(kPhi).setZero();
}

void RateFilter::start(const Estimate& m, bool keep_roll) noexcept {
  const double phi = keep_roll ? x_[kPhi] : 0.0;
  const double phi_var = keep_roll ? p_(kPhi, kPhi) : 0.0;
  x_.setZero();
  p_.setZero();
  x_[kPhi] = phi;
  p_(kPhi, kPhi) = phi_var;
  x_.segment<6>(kW) = measurement_of(m);
  p_.block<6, 6>(kW, kW) = symmetric(m.cov);
  // The jerk is not measured: its prior is the vehicle's jerk amplitude.
  p_.block<3, 3>(kJerk, kJerk) = Mat3::Identity() * options_.jerk_radps3 * options_.jerk_radps3;
  t_ = m.t;
  opening_ = 1.0;
  initialised_ = true;
}

FilteredEstimate RateFilter::output(const Estimate& m, std::uint32_t extra_flags,
                                    double inflation) const noexcept {
  FilteredEstimate out;
  out.estimate = m;
  out.estimate.w = x_.segment<3>(kW);
  out.estimate.alpha = x_.segment<3>(kAlpha);
  out.estimate.cov = p_.block<6, 6>(kW, kW);
  out.estimate.flags = m.flags | extra_flags;
  out.roll_rad = x_[kPhi];
  out.roll_sigma_rad = std::sqrt(std::max(0.0, p_(kPhi, kPhi)));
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
      const Mat10 f = transition(dt);
      out.roll_rad = f.row(kPhi).dot(x_);
      out.roll_sigma_rad = std::sqrt(std::max(
          0.0, f.row(kPhi).dot(p_ * f.row(kPhi).transpose()) + process_noise(dt, q_)(kPhi, kPhi)));
    } else {
      out.roll_rad = x_[kPhi];
      out.roll_sigma_rad = std::sqrt(std::max(0.0, p_(kPhi, kPhi)));
    }
    return out;
  }

  Vec6 z = measurement_of(m);
  Mat6 r = symmetric(m.cov);
  const bool ambiguous = (m.flags & kFlagSignAmbiguous) != 0;
  if (!initialised_) {
    start(m, false);
    step_ = Step{m.t, true, 0.0, q_, x_, p_};
    fused_ = true;
    return output(m, kFlagFilterReset, 1.0);
  }

  const double dt = m.t - t_;
  const Mat10 f = transition(dt);
  const Vec10 x_pred = f * x_;
  const Mat10 fpf = f * p_ * f.transpose();
  const Mat10 q = process_noise(dt, q_);
  // Start again from this estimate (with the sign chosen so far), the roll angle predicted
  // across the step.
  const auto restart = [&]() noexcept {
    x_ = x_pred;
    p_ = fpf + q;
    Estimate signed_m = m;
    signed_m.w = z.head<3>();
    signed_m.cov = r;
    start(signed_m, true);
    step_ = Step{m.t, true, dt, q_, x_, p_};
    fused_ = true;
    return output(m, kFlagFilterReset, 1.0);
  };
  if (dt > options_.reset_gap_s) {
    if (ambiguous && z.head<3>().dot(x_pred.segment<3>(kW)) < 0.0) flip_sign(z, r);
    return restart();  // a long gap
  }

  const auto innovation = [&](const Mat10& p_pred, Vec6& nu, Mat6& s) noexcept {
    nu = z - x_pred.segment<6>(kW);
    s = p_pred.block<6, 6>(kW, kW) + r;
    return mahalanobis(s, nu);
  };
  Mat10 p_pred = fpf + q;
  Vec6 nu;
  Mat6 s;
  double nis = innovation(p_pred, nu, s);
  {
    // The other sign: chosen freely where the data cannot fix it; a restart where they do and
    // only it explains the data.
    Vec6 z_flip = z;
    Mat6 r_flip = r;
    flip_sign(z_flip, r_flip);
    const Vec6 nu_flip = z_flip - x_pred.segment<6>(kW);
    const double nis_flip = mahalanobis(p_pred.block<6, 6>(kW, kW) + r_flip, nu_flip);
    if (nis_flip < nis) {
      if (ambiguous) {
        z = z_flip;
        r = r_flip;
        nis = innovation(p_pred, nu, s);
      } else if (nis > nis_limit_) {
        return restart();  // the filter's sign was wrong
      }
    }
  }
  // An opening persists, halving each step, unless the innovation asks for more: a motion
  // that left the model once (the start of a spin-up or kick) is still leaving it next step.
  double opening = std::max(1.0, 0.5 * opening_);
  if (opening > 1.0) {
    p_pred = fpf + opening * q;
    nis = innovation(p_pred, nu, s);
  }
  if (nis > nis_limit_) {
    // The motion left the model: the smallest opening 2^k of this step's process noise that
    // makes the innovation consistent (bisection on k).
    int lo = std::ilogb(opening), hi = kMaxOpening;
    Vec6 nu_k;
    Mat6 s_k;
    if (innovation(fpf + std::ldexp(1.0, hi) * q, nu_k, s_k) > kOpenedNis) {
      return restart();  // not even that: the model has nothing to say about this estimate
    }
    while (hi - lo > 1) {
      const int mid = (lo + hi) / 2;
      if (innovation(fpf + std::ldexp(1.0, mid) * q, nu_k, s_k) > kOpenedNis) {
        lo = mid;
      } else {
        hi = mid;
      }
    }
    opening = std::ldexp(1.0, hi);
    p_pred = fpf + opening * q;
    nis = innovation(p_pred, nu, s);
  }

  const Eigen::LLT<Mat6> llt(s);
  if (llt.info() != Eigen::Success) return restart();
  // K = P H^T S^-1; Joseph form P = (I - K H) P (I - K H)^T + K R K^T.
  const Mat106 pht = p_pred.middleCols<6>(kW);
  const Mat106 k = llt.solve(pht.transpose()).transpose();
  x_ = x_pred + k * nu;
  Mat10 ikh = Mat10::Identity();
  ikh.middleCols<6>(kW) -= k;
  p_ = ikh * p_pred * ikh.transpose() + k * r * k.transpose();
  p_ = 0.5 * (p_ + p_.transpose());
  t_ = m.t;
  step_ = Step{m.t, false, dt, opening * q_, x_, p_};
  opening_ = opening;
  fused_ = true;
  return output(m, 0u, opening);
}

}  // namespace gyroless
