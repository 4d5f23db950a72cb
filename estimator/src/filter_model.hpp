// The motion model of the rate filter (filter.cpp; docs/estimators.md section 7): the state's
// layout, the transition F(dt) of the integrator chains applied by their structure (F x, and
// F P F^T as column then row operations: about 400 multiplications, not 4 400), and the
// process noise opened per body axis. Internal: included by filter.cpp alone, so that the hot
// path's helpers stay in its translation unit (inlined).
#pragma once

#include "gyroless/estimator/filter.hpp"

#include <array>
#include <cstddef>

namespace gyroless {
namespace {

using StateVec = RateFilter::StateVec;
using StateMat = RateFilter::StateMat;

constexpr int kPhi = 0, kW = 1, kAlpha = 4;
constexpr int kTop = kFilterTopOrder;
/// The state index of derivative order l (1: w ... kTop) on body axis a.
constexpr int at_order(int l, int a) noexcept { return 1 + 3 * (l - 1) + a; }
/// dt^m / m!, m = 0 .. kTop.
std::array<double, kTop + 1> taylor(double dt) noexcept {
  std::array<double, kTop + 1> c{};
  c[0] = 1.0;
  for (int m = 1; m <= kTop; ++m) c[static_cast<std::size_t>(m)] = c[static_cast<std::size_t>(m - 1)] * dt / m;
  return c;
}
/// Every off-diagonal entry of F(dt), F(to, from) = dt^m / m!: on each axis's chain, order l
/// gains order l + m; phi gains each order of the x axis. fn(to, from, m), constant bounds, so
/// the loops unroll where fn is inlined.
template <typename Fn>
void for_each_chain_term(Fn&& fn) noexcept {
  for (int l = 1; l <= kTop; ++l) fn(kPhi, at_order(l, 0), l);
  for (int a = 0; a < 3; ++a)
    for (int l = 1; l < kTop; ++l)
      for (int m = 1; l + m <= kTop; ++m) fn(at_order(l, a), at_order(l + m, a), m);
}

/// F x over dt, by the chain (transition() is F itself).
StateVec predict_state(const StateVec& x, double dt) noexcept {
  const auto c = taylor(dt);
  StateVec out = x;
  for_each_chain_term([&](int to, int from, int m) { out[to] += c[static_cast<std::size_t>(m)] * x[from]; });
  return out;
}

/// F P F^T over dt: A = P F^T by columns of the chain (column i of P F^T is the sum over j of
/// F(i, j) P.col(j), contiguous in Eigen's column-major storage), then F A by rows on the
/// lower triangle; the upper triangle is its mirror (symmetric by construction).
StateMat predict_covariance(const StateMat& p, double dt) noexcept {
  const auto c = taylor(dt);
  StateMat a = p;
  for_each_chain_term([&](int to, int from, int m) { a.col(to) += c[static_cast<std::size_t>(m)] * p.col(from); });
  // Rows, on the lower triangle only (columns 0 .. the row's own index): a chain term adds
  // a row of a higher index, whose entries there are all computed.
  StateMat b = a;
  for_each_chain_term([&](int to, int from, int m) {
    b.row(to).head(to + 1) += c[static_cast<std::size_t>(m)] * a.row(from).head(to + 1);
  });
  b.triangularView<Eigen::StrictlyUpper>() = b.transpose();
  return b;
}

/// Which body axis each state is on (phi, the integral of p, is on x's chain).
constexpr int axis_of(int i) noexcept { return i == kPhi ? 0 : (i - 1) % 3; }

/// Q with axis a's chain scaled by o[a] (Q is zero across axes).
StateMat opened(const StateMat& q, const Vec3& o) noexcept {
  StateMat out = q;
  for (int j = 0; j < kFilterStates; ++j)
    for (int i = 0; i < kFilterStates; ++i) out(i, j) *= o[axis_of(i)];
  return out;
}

}  // namespace
}  // namespace gyroless
