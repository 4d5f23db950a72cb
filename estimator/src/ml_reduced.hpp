// The ML fit's reduced problem in w, for ml.cpp alone (ml_design.hpp says why): f0 and alpha
// profiled out of the normal equations by a Schur complement (reduce), the cost
// q(w) = v^T S v - 2 v^T b_S with v = v(w), Newton on it (solve_rate) from the eigenvector
// start (starting_rate), and the (w, alpha) covariance at the solution.
#pragma once

#include "ml_design.hpp"

namespace gyroless::detail::ml {
namespace {

/// The upper triangle of out = src - y z^T (y, z: N x 3), column by column on contiguous
/// blocks of compile-time size, which vectorise: out(0..C, C) = src(0..C, C) - y(0..C, :) z(C, :)^T.
/// out may be src.
template <int C, int N, typename Out, typename Src, typename Y>
void subtract_upper(Out&& out, const Src& src, const Y& y, const Y& z) noexcept {
  if constexpr (C < N) {
    out.template block<C + 1, 1>(0, C) =
        src.template block<C + 1, 1>(0, C) - y.template topRows<C + 1>().lazyProduct(z.row(C).transpose());
    subtract_upper<C + 1, N>(out, src, y, z);
  }
}

/// With channels excluded, the remaining sensors may not determine f0 or alpha: a pivot of an
/// LDL^T below 1e-10 of its diagonal says so.
bool well_determined(const Mat3& m) noexcept {
  const double d0 = m(0, 0);
  if (!(d0 > 0.0)) return false;
  const double l10 = m(0, 1) / d0, l20 = m(0, 2) / d0;
  const double d1 = m(1, 1) - l10 * l10 * d0;
  if (!(d1 > 1e-10 * m(1, 1))) return false;
  const double l21 = (m(1, 2) - l20 * l10 * d0) / d1;
  const double d2 = m(2, 2) - l20 * l20 * d0 - l21 * l21 * d1;
  return d2 > 1e-10 * m(2, 2);
}

Vec9 v_of(const Vec3& w) noexcept {
  Vec9 v;
  const double p = w.x(), q = w.y(), r = w.z();
  v << -(q * q + r * r), -(p * p + r * r), -(p * p + q * q), p * q, p * r, q * r, p, q, r;
  return v;
}
/// G = dv/dw, for v = (-(q^2 + r^2), -(p^2 + r^2), -(p^2 + q^2), pq, pr, qr, p, q, r):
///   G = [ 0 -2q -2r; -2p 0 -2r; -2p -2q 0; q p 0; r 0 p; 0 r q; 1 0 0; 0 1 0; 0 0 1 ].
/// M G from G's sparsity (5 non-zeros a column): 135 multiply-adds on whole columns instead of
/// 243 scattered ones.
Mat93 times_jacobian(const Mat9& m, const Vec3& w) noexcept {
  const double p = w.x(), q = w.y(), r = w.z();
  Mat93 out;
  out.col(0) = -2.0 * p * (m.col(1) + m.col(2)) + q * m.col(3) + r * m.col(4) + m.col(6);
  out.col(1) = -2.0 * q * (m.col(0) + m.col(2)) + p * m.col(3) + r * m.col(5) + m.col(7);
  out.col(2) = -2.0 * r * (m.col(0) + m.col(1)) + p * m.col(4) + q * m.col(5) + m.col(8);
  return out;
}
/// G^T x for a 9-vector or the columns of a 9x3 matrix x.
template <typename X>
Eigen::Matrix<double, 3, X::ColsAtCompileTime> jacobian_transpose_times(const X& x,
                                                                        const Vec3& w) noexcept {
  const double p = w.x(), q = w.y(), r = w.z();
  Eigen::Matrix<double, 3, X::ColsAtCompileTime> out;
  out.row(0) = -2.0 * p * (x.row(1) + x.row(2)) + q * x.row(3) + r * x.row(4) + x.row(6);
  out.row(1) = -2.0 * q * (x.row(0) + x.row(2)) + p * x.row(3) + r * x.row(5) + x.row(7);
  out.row(2) = -2.0 * r * (x.row(0) + x.row(1)) + p * x.row(4) + q * x.row(5) + x.row(8);
  return out;
}

struct Reduced {
  Mat15 n;    // information of x, upper triangle only
  Mat3 aa_inv;  // (N_uu^-1)_(alpha alpha): alpha's covariance at fixed v
  Mat69 x_uv; // N_uu^-1 N_uv
  Eigen::Matrix<double, 12, 3> xf_t;  // (N_ff^-1 N_f,rest)^T: b1 = b_rest - xf_t b_f
  Eigen::Matrix<double, 9, 3> xa_t;   // (N_aa^-1 N_av)^T: b_S = b1_v - xa_t b1_alpha
  Eigen::Matrix<double, 6, 1> x_u;  // N_uu^-1 b_u
  Mat9 s;     // Schur complement on v = (s, c)
  Vec9 b;     // b_S
  bool ok{false};
};

/// Profiles f0 and alpha out of the normal equations of (d, wt). red.ok is false where an
/// elimination step's inverse is not finite, and (with check_determined) where the remaining
/// channels do not determine f0 or alpha.
void reduce(const Design& d, const Weights& wt, Reduced& red, bool check_determined) noexcept {
  Vec15 b;
  accumulate(d, wt, red.n, b);
  // The Coriolis part is unobservable where fewer than two vibrators move (cos ~ 0): a weak
  // prior c ~ 0 keeps the algebra defined; q(w) then carries no sign information, as it must.
  red.n.diagonal().tail<3>().array() += 1e-12 * red.n.diagonal().maxCoeff();
  // Eliminate u = (f0, alpha) in two 3x3 steps with closed-form inverses (no blocked solvers
  // on this path): first f0 from (alpha, v), then alpha from v. Each step is a rank-3 update
  // of an upper triangle (subtract_upper); N's lower triangle is never formed or read.
  if (check_determined && !well_determined(red.n.topLeftCorner<3, 3>())) {
    red.ok = false;  // some channels excluded: the rest does not determine f0
    return;
  }
  const Mat3 ff_inv = sym_inverse(red.n.topLeftCorner<3, 3>());
  const Eigen::Matrix<double, 12, 3> nrf = red.n.block<3, 12>(0, 3).transpose();
  const Eigen::Matrix<double, 12, 3> xf_t = nrf.lazyProduct(ff_inv);  // (N_ff^-1 N_f,rest)^T
  // n1 = N_rest - N_f,rest^T xf, in place in N.
  auto n1 = red.n.bottomRightCorner<12, 12>();
  subtract_upper<0, 12>(n1, n1, nrf, xf_t);
  const Vec3 bf = ff_inv.lazyProduct(b.head<3>());
  Eigen::Matrix<double, 12, 1> b1 = b.tail<12>();
  b1.noalias() -= nrf.lazyProduct(bf);
  if (check_determined && !well_determined(n1.topLeftCorner<3, 3>())) {
    red.ok = false;  // ... or alpha
    return;
  }
  red.aa_inv = sym_inverse(n1.topLeftCorner<3, 3>());
  const Mat3& aa_inv = red.aa_inv;
  if (!ff_inv.allFinite() || !aa_inv.allFinite()) {
    red.ok = false;
    return;
  }
  const Eigen::Matrix<double, 9, 3> nva = n1.topRightCorner<3, 9>().transpose();
  const Eigen::Matrix<double, 9, 3> xa_t = nva.lazyProduct(aa_inv);  // (N_aa^-1 N_av)^T
  const Vec3 ba = aa_inv.lazyProduct(b1.head<3>());
  // S likewise. Non-finite entries need no check here: they make the Gauss-Newton Hessian fail
  // its LDLT test (singular -> no rate), and the result is checked again.
  subtract_upper<0, 9>(red.s, n1.bottomRightCorner<9, 9>(), nva, xa_t);
  red.s.triangularView<Eigen::StrictlyLower>() = red.s.transpose();
  red.b = b1.tail<9>();
  red.b.noalias() -= nva.lazyProduct(ba);
  // Back-substitution maps for the profiled u(v) = x_u - x_uv v:
  //   alpha = ba - xa v,  f0 = bf - xf (alpha, v).
  red.x_uv.bottomRows<3>() = xa_t.transpose();
  red.xf_t = xf_t;
  red.xa_t = xa_t;
  red.x_u.tail<3>() = ba;
  red.x_uv.topRows<3>() =
      xf_t.bottomRows<9>().transpose() - xf_t.topRows<3>().transpose().lazyProduct(xa_t.transpose());
  red.x_u.head<3>() = bf - xf_t.topRows<3>().transpose().lazyProduct(ba);
  red.ok = true;
}

/// q(w) up to a constant.
double reduced_cost(const Reduced& red, const Vec3& w) noexcept {
  const Vec9 v = v_of(w);
  return v.dot(red.s.lazyProduct(v)) - 2.0 * v.dot(red.b);
}

/// q(w) and q(-w) together: v(-w) = (s(w), -c), so only the terms linear in c change sign.
struct CostPair {
  double plus{0.0};   // q(w)
  double minus{0.0};  // q(-w)
};
CostPair reduced_cost_pair(const Reduced& red, const Vec3& w) noexcept {
  const Vec9 v = v_of(w);
  const auto sv = v.head<6>();
  const auto cv = v.tail<3>();
  const double ss = sv.dot(red.s.topLeftCorner<6, 6>().lazyProduct(sv)) - 2.0 * sv.dot(red.b.head<6>());
  const double cc = cv.dot(red.s.bottomRightCorner<3, 3>().lazyProduct(cv));
  const double odd =
      2.0 * sv.dot(red.s.topRightCorner<6, 3>().lazyProduct(cv)) - 2.0 * cv.dot(red.b.tail<3>());
  return {ss + cc + odd, ss + cc - odd};
}

struct WSolution {
  Vec3 w;
  Vec3 w_lin{Vec3::Zero()};  // the last linearisation point (within the tolerance of w)
  Mat3 h{Mat3::Zero()};      // G^T S G there: the information of w
  int iterations{0};
  bool converged{false};
  bool singular{false};
};

/// Newton on q(w) = v^T S v - 2 v^T b. With rho = S v - b, the gradient is 2 G^T rho and the
/// Hessian 2 (G^T S G + E), where E = sum_m rho_m d2v_m/dw2 is constant in form because v is
/// quadratic in w:
///   E = [ -2 (rho1 + rho2)  rho3  rho4;  rho3  -2 (rho0 + rho2)  rho5;  rho4  rho5  -2 (rho0 + rho1) ].
/// Newton converges quadratically where Gauss-Newton (E dropped) converges only linearly; where
/// G^T S G + E is not positive definite (far from a minimum) the Gauss-Newton step is taken.
/// Convergence: the step is below 1e-2 standard deviations (step^T H step < 1e-4, H = G^T S G
/// the information of w), after which the quadratic rate leaves an error far below that.
/// S v comes from S G: G w = (2 s, c) for v = (s, c) (s is homogeneous of degree 2), so
/// S v = (S G w + S_c c) / 2.
WSolution solve_rate(const Reduced& red, const Vec3& w0, int max_iterations) noexcept {
  WSolution sol{w0};
  for (int it = 0; it < max_iterations; ++it) {
    const Vec3 w = sol.w;
    const Mat93 sg = times_jacobian(red.s, w);
    const Mat3 h = jacobian_transpose_times(sg, w);
    const Vec9 rho = 0.5 * (sg.lazyProduct(w) + red.s.rightCols<3>().lazyProduct(w)) - red.b;
    const Vec3 grad = jacobian_transpose_times(rho, w);
    Mat3 hn = h;
    hn(0, 0) -= 2.0 * (rho[1] + rho[2]);
    hn(1, 1) -= 2.0 * (rho[0] + rho[2]);
    hn(2, 2) -= 2.0 * (rho[0] + rho[1]);
    hn(0, 1) = hn(1, 0) = h(0, 1) + rho[3];
    hn(0, 2) = hn(2, 0) = h(0, 2) + rho[4];
    hn(1, 2) = hn(2, 1) = h(1, 2) + rho[5];
    const Ldlt3 ldlt(h);
    sol.iterations = it + 1;
    sol.w_lin = w;
    sol.h = h;
    if (!ldlt.ok()) {
      sol.singular = true;
      return sol;
    }
    const Ldlt3 newton(hn);
    const Vec3 step = newton.ok() ? Vec3(-newton.solve(grad)) : Vec3(-ldlt.solve(grad));
    sol.w = w + step;
    if (step.dot(h.lazyProduct(step)) < 1e-4 + 1e-12 * std::abs(w.dot(h.lazyProduct(w)))) {
      sol.converged = true;
      return sol;
    }
  }
  return sol;
}

/// Starting point, from a direct (unweighted) solution of the linear stage: M from the fixed
/// sensors (M e_j = (y_Fj - y_F0)/D_j), w_sym from its symmetric part (P = w w^T, the column of P
/// with the largest diagonal), c from the Coriolis residual of each vibrator; then whichever of
/// w_sym signed by c, or c itself (better at low rates), lies nearer the rate of the recent fit
/// (f0, alpha, w) on a stream (`recent`), else the one the data prefer (the lower q: two
/// evaluations of v^T S v).
Vec3 starting_rate(const Reduced& red, const SensorKinematics& k, const Channels& y,
                   const Vec9* recent) noexcept {
  Mat3 m;
  for (int j = 0; j < 3; ++j)
    m.col(j) = (sensor_of(y, fixed_sensor(j)) - sensor_of(y, 0)) / k.r[static_cast<std::size_t>(fixed_sensor(j))][j];
  const Mat3 ms = 0.5 * (m + m.transpose());
  const Mat3 p = ms - 0.5 * ms.trace() * Mat3::Identity();
  Eigen::Index col = 0;
  const double pkk = p.diagonal().maxCoeff(&col);
  Vec3 w_sym = pkk > 0.0 ? Vec3(p.col(col) / std::sqrt(pkk)) : Vec3::Zero();
  // Coriolis: y_Vj - a~_j - y_F0 - M r_Vj = 2 nu_j (c x e_j); accumulate sum nu^2 per component.
  Vec3 num = Vec3::Zero();
  Vec3 den = Vec3::Zero();
  for (int j = 0; j < 3; ++j) {
    const auto vj = static_cast<std::size_t>(vibrating_sensor(j));
    const double nu = k.v[vj][j];
    if (nu == 0.0) continue;
    const Vec3 d = sensor_of(y, vibrating_sensor(j)) - k.a_rel[vj] - sensor_of(y, 0) - m * k.r[vj];
    // (c x e_j)_kk = levi(kk, l) c_l for l = 3 - kk - j
    for (int kk = 0; kk < 3; ++kk) {
      if (kk == j) continue;
      const int l = 3 - kk - j;
      num[l] += 2.0 * nu * levi(kk, l) * d[kk];
      den[l] += 4.0 * nu * nu;
    }
  }
  const Vec3 c = (den.array() > 0.0).select(num.cwiseQuotient(den.cwiseMax(1e-300)), 0.0);
  if (w_sym.dot(c) < 0.0) w_sym = -w_sym;
  if (recent != nullptr) {
    const Vec3 w_recent = recent->tail<3>();
    return (c - w_recent).squaredNorm() < (w_sym - w_recent).squaredNorm() ? c : w_sym;
  }
  return reduced_cost(red, c) < reduced_cost(red, w_sym) ? c : w_sym;
}

/// x = (f0, alpha, v(w)) with f0 and alpha profiled at w.
Vec15 full_state(const Reduced& red, const Vec3& w) noexcept {
  Vec15 x;
  const Vec9 v = v_of(w);
  x.head<6>() = red.x_u - red.x_uv.lazyProduct(v);  // the profiled f0, alpha
  x.tail<9>() = v;
  return x;
}

/// (w, alpha) covariance from the reduced problem at the last linearisation point of
/// solve_rate (within 0.01 standard deviations of the solution, so the matrix differs from the
/// one at the solution by a relative 1e-2 sigma / |w|, 1e-5 here). Marginalising f0 and alpha
/// from the information J^T N J (J = diag(I6, G), G = dv/dw) leaves G^T S G for w, so
///   cov_ww = (G^T S G)^-1,
/// and the profiled alpha = ba - xa v(w) gives
///   cov_aw = -xa G cov_ww,  cov_aa = aa_inv + xa G cov_ww G^T xa^T,
/// algebraically identical to inverting the 9x9 information (rate_covariance in crb.cpp, which the
/// Cramer-Rao bound uses), at a fraction of the cost.
Mat6 reduced_covariance(const Reduced& red, const WSolution& sol) noexcept {
  const Mat3 cov_ww = sym_inverse(sol.h);
  const Eigen::Matrix<double, 9, 3> xa_t = red.x_uv.bottomRows<3>().transpose();
  const Mat3 xg = jacobian_transpose_times(xa_t, sol.w_lin).transpose();
  const Mat3 cov_aw = -xg * cov_ww;
  Mat6 out;
  out.topLeftCorner<3, 3>() = cov_ww;
  out.topRightCorner<3, 3>() = cov_aw.transpose();
  out.bottomLeftCorner<3, 3>() = cov_aw;
  out.bottomRightCorner<3, 3>() = red.aa_inv - cov_aw * xg.transpose();
  return out;
}

}  // namespace
}  // namespace gyroless::detail::ml
