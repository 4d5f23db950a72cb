// The fixed-interval Rauch-Tung-Striebel smoother over RateFilter's steps (docs/estimators.md,
// "Filter"). Between two restarts of the forward filter the backward pass is, for step k
// followed by step k+1 (transition F over dt_{k+1}, process noise Q(dt_{k+1}, q_{k+1}), the
// opened one where the forward pass opened it):
//   x-_{k+1} = F x_k,  P-_{k+1} = F P_k F^T + Q,  C = P_k F^T (P-_{k+1})^-1,
//   xs_k = x_k + C (xs_{k+1} - x-_{k+1}),  Ps_k = P_k + C (Ps_{k+1} - P-_{k+1}) C^T.
// A restart ends a segment: the step before it keeps its forward value. P-_{k+1} spans many
// orders of magnitude (roll angle to jerk), so it is solved after scaling by its diagonal.
#include "gyroless/estimator/filter.hpp"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>

namespace gyroless {

namespace {

using StateVec = RateFilter::StateVec;
using StateMat = RateFilter::StateMat;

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

std::vector<FilteredEstimate> RtsSmoother::smooth() const {
  const std::size_t n = steps_.size();
  std::vector<StateVec> xs(n);
  std::vector<StateMat> ps(n);
  for (std::size_t i = n; i-- > 0;) {
    const RateFilter::Step& k = steps_[i];
    if (i + 1 == n || steps_[i + 1].reset) {
      xs[i] = k.x;
      ps[i] = k.p;
      continue;
    }
    const RateFilter::Step& next = steps_[i + 1];
    const StateMat f = RateFilter::transition(next.dt);
    const StateVec x_pred = f * k.x;
    const StateMat p_pred = f * k.p * f.transpose() + RateFilter::process_noise(next.dt, next.q);
    const StateMat c = smoother_gain(k.p, f, p_pred);
    xs[i] = k.x + c * (xs[i + 1] - x_pred);
    ps[i] = k.p + c * (ps[i + 1] - p_pred) * c.transpose();
    ps[i] = 0.5 * (ps[i] + ps[i].transpose());
  }
  std::vector<FilteredEstimate> out = outputs_;
  for (std::size_t j = 0; j < out.size(); ++j) {
    if (step_of_[j] < 0) continue;
    const auto i = static_cast<std::size_t>(step_of_[j]);
    FilteredEstimate& o = out[j];
    o.estimate.w = xs[i].segment<3>(1);
    o.estimate.alpha = xs[i].segment<3>(4);
    o.estimate.cov = ps[i].block<6, 6>(1, 1) + steps_[i].cov_static;
    o.roll_rad = xs[i][0];
    o.roll_sigma_rad = std::sqrt(std::max(0.0, ps[i](0, 0)) +
                                 steps_[i].roll_static_sigma * steps_[i].roll_static_sigma);
  }
  return out;
}

}  // namespace gyroless
