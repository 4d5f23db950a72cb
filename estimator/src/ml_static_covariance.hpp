// GLS's static share of the (w, alpha) covariance, for ml.cpp alone (see ml_design.hpp for
// why its pieces are headers of one translation unit).
#pragma once

#include "ml_reduced.hpp"

namespace gyroless::detail::ml {
namespace {

/// The part of the GLS (w, alpha) covariance that the sensors' static errors make. Linearised
/// at the solution, the estimate is linear in the fit's right-hand side b = H^T W y through
/// the elimination of reduce() and the Gauss-Newton step of solve_rate():
///   b1 = b_rest - xf_t b_f,  b_S = b1_v - xa_t b1_alpha,  ba = aa_inv b1_alpha,
///   dw = cov_ww G^T db_S,  dalpha = dba - xa G dw,
/// so (dw, dalpha) = A db with A (6 x 15) from those maps. Under the sensor model C = W^-1,
/// A (H^T W H) A^T is the estimate's covariance; the share of it that the uncorrelated
/// variance u I of C makes is A (H^T u W^2 H) A^T (one more normal matrix, of the weights
/// u W^2), and the rest,
///   cov_static = cov - A (H^T u W^2 H) A^T  (= A H^T W C_static W H A^T),
/// is what the static errors make. (Equal, to 1e-12 of itself, to forming the 9 x 9
/// information of (f0, alpha, w) and its sandwich, at a fraction of the cost.) Zero where it
/// is not finite.
Mat6 gls_static_covariance(const Design& d, const Weights& wt, const Reduced& red, const Mat6& cov,
                                const Vec3& w_lin, double u) noexcept {
  Weights w2;
  for (std::size_t i = 0; i < kLanes; ++i) {
    const double a00 = wt.e[0][i], a11 = wt.e[1][i], a22 = wt.e[2][i];
    const double a01 = wt.e[3][i], a02 = wt.e[4][i], a12 = wt.e[5][i];
    w2.e[0][i] = u * (a00 * a00 + a01 * a01 + a02 * a02);
    w2.e[1][i] = u * (a01 * a01 + a11 * a11 + a12 * a12);
    w2.e[2][i] = u * (a02 * a02 + a12 * a12 + a22 * a22);
    w2.e[3][i] = u * (a00 * a01 + a01 * a11 + a02 * a12);
    w2.e[4][i] = u * (a00 * a02 + a01 * a12 + a02 * a22);
    w2.e[5][i] = u * (a01 * a02 + a11 * a12 + a12 * a22);
  }
  Mat15 nu;
  Vec15 unused;
  accumulate(d, w2, nu, unused);
  nu.triangularView<Eigen::StrictlyLower>() = nu.transpose();
  // L_S (9 x 15) and L_a (3 x 15): b_S = L_S b, ba = L_a b; b = (b_f, b_alpha, b_v).
  Eigen::Matrix<double, 9, 15> ls = Eigen::Matrix<double, 9, 15>::Zero();
  ls.leftCols<3>() = red.xa_t * red.xf_t.topRows<3>() - red.xf_t.bottomRows<9>();
  ls.middleCols<3>(3) = -red.xa_t;
  ls.rightCols<9>().setIdentity();
  Eigen::Matrix<double, 6, 15> a;
  const Mat3 cov_ww = cov.topLeftCorner<3, 3>();
  a.topRows<3>() = cov_ww * jacobian_transpose_times(ls, w_lin);
  const Mat3 xg = jacobian_transpose_times(red.xa_t, w_lin).transpose();  // xa G
  a.bottomRows<3>().leftCols<3>() = -red.aa_inv * red.xf_t.topRows<3>();
  a.bottomRows<3>().middleCols<3>(3) = red.aa_inv;
  a.bottomRows<3>().rightCols<9>().setZero();
  a.bottomRows<3>() -= xg * a.topRows<3>();
  // Coefficient-based products: at these sizes Eigen's blocked GEMM path costs twice the
  // arithmetic in packing.
  const Eigen::Matrix<double, 6, 15> an = a.lazyProduct(nu);
  Mat6 out = cov - an.lazyProduct(a.transpose());
  out = 0.5 * (out + out.transpose());
  return out.allFinite() ? out : Mat6::Zero();
}

}  // namespace
}  // namespace gyroless::detail::ml
