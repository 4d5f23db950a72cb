// The rate filter's measurement (filter.cpp; docs/estimators.md section 7): the fused (w,
// alpha) and the white part of its covariance, the innovation's whitening (one axis's in closed
// form, all six through one Cholesky factor) and the sign flip of an ambiguous estimate.
// Internal: included by filter.cpp alone, after filter_model.hpp.
#pragma once

#include "filter_model.hpp"

#include <Eigen/Cholesky>

#include <cmath>
#include <limits>

namespace gyroless {
namespace {

Vec6 measurement_of(const Estimate& m) noexcept {
  Vec6 z;
  z << m.w, m.alpha;
  return z;
}

Mat6 symmetric(const Mat6& c) noexcept { return 0.5 * (c + c.transpose()); }

/// The measurement covariance the filter fuses with: the part of the estimate's covariance
/// that is new at every sample (noise, quantisation). The static part (Estimate::cov_static)
/// is not: where it is common to consecutive samples the filter cannot tell it from motion,
/// and where it is not (at 2 kHz on a 1 kHz drive, consecutive samples see the vibrators'
/// Coriolis signal with opposite signs, so a share of it alternates, and its angular
/// acceleration is not the derivative of its rate) it contradicts the motion model. Fused as
/// white noise it was averaged away on paper, and the filter integrated the static error of
/// alpha into the rate. Fused as what it is, it is added to the output's covariance
/// (RateFilter::output); where it is large (uncalibrated sensors) the innovations say so, the
/// filter opens, and its output follows the per-sample estimates with their sigma.
/// At least a thousandth of the whole covariance: a sensor model without noise has no
/// uncorrelated part, and its estimates are then all static (the filter opens and follows
/// them). cov - cov_static is positive semi-definite as the estimators make it (GLS's exact
/// split is a sandwich of u W^2, its carried split a scaled copy of one, ML's a multiple of
/// cov, and fusion and averaging keep that), so the floor makes it definite; where a variance
/// of it is not positive all the same (an input from elsewhere), the whole covariance is used.
constexpr double kWhiteFloor = 1e-3;
Mat6 fused_covariance(const Estimate& m) noexcept {
  if (!m.has_static()) return symmetric(m.cov);
  const Mat6 white = symmetric((1.0 + kWhiteFloor) * m.cov - m.cov_static);
  return (white.diagonal().array() > 0.0).all() ? white : symmetric(m.cov);
}

/// One axis's whitened (w_a, alpha_a) innovation v = L^-1 nu (L the Cholesky factor of its
/// 2x2 block of S), in closed form: it is computed every step. False where that block is not
/// positive definite.
bool axis_innovation(const StateMat& p_pred, const Mat6& r, const Vec6& z, const StateVec& x_pred, int a,
                     Eigen::Vector2d& v) noexcept {
  const int iw = kW + a, ia = kAlpha + a;
  const double s11 = p_pred(iw, iw) + r(a, a);
  const double s12 = p_pred(iw, ia) + r(a, 3 + a);
  const double s22 = p_pred(ia, ia) + r(3 + a, 3 + a);
  if (!(s11 > 0.0)) return false;
  const double l11 = std::sqrt(s11), l21 = s12 / l11, d = s22 - l21 * l21;
  if (!(d > 0.0)) return false;
  v[0] = (z[a] - x_pred[iw]) / l11;
  v[1] = (z[3 + a] - x_pred[ia] - l21 * v[0]) / std::sqrt(d);
  return true;
}

/// b := L^-1 b, L the lower triangle of a Cholesky factorisation's matrixLLT().
template <int Cols>
void forward_substitute(const Mat6& l, Eigen::Matrix<double, 6, Cols>& b) noexcept {
  for (int i = 0; i < 6; ++i) {
    for (int k = 0; k < i; ++k) b.row(i) -= l(i, k) * b.row(k);
    b.row(i) *= 1.0 / l(i, i);
  }
}

/// nu^T S^-1 nu with v = L^-1 nu kept, or +inf when S is not positive definite.
double mahalanobis(Eigen::LLT<Mat6>& llt, const Mat6& s, const Vec6& nu, Vec6& v) noexcept {
  llt.compute(s);
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  v = nu;
  forward_substitute(llt.matrixLLT(), v);
  return v.squaredNorm();
}

double mahalanobis(const Mat6& s, const Vec6& nu) noexcept {
  Eigen::LLT<Mat6> llt;
  Vec6 v;
  return mahalanobis(llt, s, nu, v);
}

/// The measurement with the opposite global sign of w: (-w, alpha), and the cross covariance
/// of w and alpha flipped with it.
void flip_cross(Mat6& r) noexcept {
  r.topRightCorner<3, 3>() = -r.topRightCorner<3, 3>();
  r.bottomLeftCorner<3, 3>() = -r.bottomLeftCorner<3, 3>();
}
void flip_sign(Vec6& z, Mat6& r) noexcept {
  z.head<3>() = -z.head<3>();
  flip_cross(r);
}

}  // namespace
}  // namespace gyroless
