// The fixed-interval Rauch-Tung-Striebel smoother over RateFilter's steps (docs/estimators.md,
// "Filter", *Smoother*). The forward pass's openings of the process noise persist forward in
// time (halving per step, up to the sustained crackle's cover); the steps before an alarm,
// where the lag was building below the alarm point, keep their small Q. The smoother first
// lets the openings persist backward in time too, o_k <- max(o_k, min(16 cap_k, o_{k+1} / 2))
// per axis (kBackwardCover below), runs the Kalman recursion again with them from the first
// step of a segment where one grew, and then,
// for step k followed by step k+1 (transition F over dt_{k+1}, process noise Q(dt_{k+1},
// q_{k+1}) with those openings):
//   x-_{k+1} = F x_k,  P-_{k+1} = F P_k F^T + Q,  C = P_k F^T (P-_{k+1})^-1,
//   xs_k = x_k + C (xs_{k+1} - x-_{k+1}),  Ps_k = P_k + C (Ps_{k+1} - P-_{k+1}) C^T.
// A restart ends a segment: the step before it keeps its (re-)filtered value. P-_{k+1} spans
// many orders of magnitude (roll angle to jerk), so it is solved after scaling by its diagonal.
#include "gyroless/estimator/filter.hpp"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>

namespace gyroless {

namespace {

using StateVec = RateFilter::StateVec;
using StateMat = RateFilter::StateMat;

/// Backward, an opening persists up to this multiple of the forward pass's cap c^2 dt / q: the
/// cover of 4 times the sustained crackle c (1.2e12 rad/s^5 at the default), which is what a
/// minimum-jerk spin-up of the design's size sustains (its crackle is a ramp between
/// +-360 dw / T^4 = 2.3e12, 1.3e12 RMS). Forward, a larger cap costs the filtering after every
/// event (the forward pass must claim it back with the samples it has, estimators.md section
/// 7); backward it costs little: on 24 seeds (5000-5023, not the tests'), 1 / 2 clusters, the
/// smoothed p-dot over a minimum-jerk spin-up went from 0.96 / 0.85 of per-sample on the mean
/// (worst 1.19 / 1.02) to 0.74 / 0.75 (worst 0.90 / 0.88), over a smoothstep from 0.53 / 0.54 to
/// 0.57 / 0.58. 64 (the peak's cover) gives the minimum-jerk worst flight 0.91 / 0.89 and the
/// smoothstep 0.60 / 0.61.
constexpr double kBackwardCover = 16.0;

/// C = P F^T (P-)^-1 from the scaled system D P- D (D^-1 C^T) = D F P, D = diag(P-)^-1/2.
StateMat smoother_gain(const StateMat& p, const StateMat& f, const StateMat& p_pred) {
  const StateVec d = p_pred.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  const StateMat scaled = d.asDiagonal() * p_pred * d.asDiagonal();
  const Eigen::LDLT<StateMat> ldlt(scaled);
  const StateMat ct = d.asDiagonal() * ldlt.solve(d.asDiagonal() * (f * p));
  return ct.transpose();
}

}  // namespace

RtsSmoother::RtsSmoother(const FilterOptions& options) : filter_(options) {}

const FilteredEstimate& RtsSmoother::add(const Estimate& measurement) {
  outputs_.push_back(filter_.update(measurement));
  if (filter_.last_fused()) {
    step_of_.push_back(static_cast<std::int64_t>(steps_.size()));
    steps_.push_back(filter_.last_step());
  } else {
    step_of_.push_back(-1);
  }
  return outputs_.back();
}

std::vector<FilteredEstimate> RtsSmoother::smooth() {
  const std::size_t n = steps_.size();
  // The forward pass's openings, persisting backward in time as they persist forward: halving
  // per step, never above kBackwardCover times the sustained crackle's cover (a larger opening
  // stays in its step).
  std::vector<Vec3> opening(n);
  for (std::size_t i = n; i-- > 0;) {
    opening[i] = steps_[i].opening;
    if (i + 1 < n && !steps_[i + 1].reset)
      opening[i] = opening[i].cwiseMax((0.5 * opening[i + 1]).cwiseMin(kBackwardCover * steps_[i].persist_cap));
  }
  const auto q_of = [&](std::size_t i) {
    return steps_[i].q.cwiseQuotient(steps_[i].opening).cwiseProduct(opening[i]);
  };
  // The forward pass again where an opening grew, in place in the steps (each step's x and p
  // become the re-filtered ones): the forward pass's own up to the first step whose opening
  // grew in each segment, a Kalman step with the fused measurement from there on.
  bool again = false;
  for (std::size_t i = 0; i < n; ++i) {
    RateFilter::Step& k = steps_[i];
    if (k.reset || i == 0) again = false;
    again = again || (!k.reset && i > 0 && opening[i] != k.opening);
    if (!again) continue;
    const RateFilter::Step& prev = steps_[i - 1];
    const StateMat f = RateFilter::transition(k.dt);
    const StateVec x_pred = f * prev.x;
    const StateMat p_pred = f * prev.p * f.transpose() + RateFilter::process_noise(k.dt, q_of(i));
    const Eigen::LLT<Mat6> llt(p_pred.block<6, 6>(1, 1) + k.r);
    // S is positive definite where the forward pass's was (Q only grew); where it is not all
    // the same, the forward pass's step stands, and the steps after it follow from it.
    if (llt.info() != Eigen::Success) {
      again = false;
      continue;
    }
    const Eigen::Matrix<double, kFilterStates, 6> gain = llt.solve(p_pred.middleRows<6>(1)).transpose();
    k.x = x_pred + gain * (k.z - x_pred.segment<6>(1));
    k.p = p_pred - gain * p_pred.middleRows<6>(1);
    k.p = 0.5 * (k.p + k.p.transpose());
  }
  // The backward pass, in place: step i's filtered x and p become the smoothed ones, from
  // step i + 1's smoothed ones.
  for (std::size_t i = n; i-- > 0;) {
    if (i + 1 == n || steps_[i + 1].reset) continue;  // a segment's last step: its filtered value
    RateFilter::Step& k = steps_[i];
    const RateFilter::Step& next = steps_[i + 1];
    const StateMat f = RateFilter::transition(next.dt);
    const StateVec x_pred = f * k.x;
    const StateMat p_pred = f * k.p * f.transpose() + RateFilter::process_noise(next.dt, q_of(i + 1));
    const StateMat c = smoother_gain(k.p, f, p_pred);
    k.x += c * (next.x - x_pred);
    k.p += c * (next.p - p_pred) * c.transpose();
    k.p = 0.5 * (k.p + k.p.transpose());
  }
  for (std::size_t j = 0; j < outputs_.size(); ++j) {
    if (step_of_[j] < 0) continue;
    const RateFilter::Step& k = steps_[static_cast<std::size_t>(step_of_[j])];
    FilteredEstimate& o = outputs_[j];
    o.estimate.w = k.x.segment<3>(1);
    o.estimate.alpha = k.x.segment<3>(4);
    o.estimate.cov = k.p.block<6, 6>(1, 1) + k.cov_static;
    o.roll_rad = k.x[0];
    o.roll_sigma_rad = std::sqrt(std::max(0.0, k.p(0, 0)) + k.roll_static_sigma * k.roll_static_sigma);
  }
  steps_.clear();
  step_of_.clear();
  return std::move(outputs_);
}

}  // namespace gyroless
