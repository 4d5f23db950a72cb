// Maximum likelihood on all 21 channels of one sample (equations.md s.11-12).
//
// Model, for each sensor i at its position r_i, body-relative velocity v_i and acceleration a~_i:
//   h_i(theta) = f0 + alpha x r_i + w x (w x r_i) + 2 w x v_i + a~_i,  theta = (f0, alpha, w).
// It is exactly linear in 15 parameters (the linear stage):
//   y_i - a~_i = A_i x,  x = (f0, alpha, s, c),  A_i = [ I, -[r_i]x, B(r_i), -2 [v_i]x ],
//   s = (W11, W22, W33, W12, W13, W23) of W2 = w w^T - |w|^2 I, c = w (the Coriolis part).
// For fixed weights W the likelihood therefore factors without approximation:
//   |y - a~ - A x(theta)|^2_W = |y - a~ - A x^|^2_W + |x^ - x(theta)|^2_N,   N = A^T W A,
// and f0, alpha (which map to x one to one) are profiled out by a Schur complement, leaving a
// 3-unknown problem in w alone:
//   q(w) = v(w)^T S v(w) - 2 v(w)^T b_S + const,  v(w) = (s(w), w),
//   S = N_vv - N_vu N_uu^-1 N_uv,  b_S = b_v - N_vu N_uu^-1 b_u.
// Newton on q (the exact ML, not a linearisation; solve_rate) starts from the better of
// w_sym = +-sqrt(lambda_max(P)) u_max (P = W2 - tr(W2)/2 I = w w^T, signed by c) and c itself.
// A is sparse (every row has at most 4 entries: all sensors lie on the cluster axes), so the
// whole estimate costs a few thousand flops. ML weights every channel by the white variance;
// GLS by the error-aware covariance of eq 47, first at the measurements, then re-evaluated at
// h_i(theta) `gls_reweights` times. The global sign is a likelihood-ratio test of w against
// -w: q(-w) - q(w), which only the Coriolis terms make non-zero.
#include "internal.hpp"
#include "static_share.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <bit>
#include <type_traits>
#include <utility>

namespace gyroless {

namespace {

using detail::Vec9;
using Mat9 = Eigen::Matrix<double, 9, 9>;
using Mat39 = Eigen::Matrix<double, 3, 9>;
using Mat93 = Eigen::Matrix<double, 9, 3>;
using Vec15 = Eigen::Matrix<double, 15, 1>;
using Mat15 = Eigen::Matrix<double, 15, 15>;
using Mat69 = Eigen::Matrix<double, 6, 9>;

/// Index of the symmetric 3x3 entry (a, b) in the order (00, 11, 22, 01, 02, 12).
constexpr int sym6(int a, int b) noexcept { return a == b ? a : a + b + 2; }

/// The GLS weights (inverse covariances) of the 7 sensors, stored entry by entry across the
/// sensors (e[k][i]: entry k = sym6(a, b) of sensor i) so that the 7 inverses are computed
/// together in vector lanes. Lane 7 is padding.
constexpr std::size_t kLanes = 8;
struct Weights {
  alignas(16) std::array<std::array<double, kLanes>, 6> e{};
  double at(int i, int a, int b) const noexcept {
    return e[static_cast<std::size_t>(sym6(a, b))][static_cast<std::size_t>(i)];
  }
  Vec3 times(int i, const Vec3& r) const noexcept {
    return {at(i, 0, 0) * r[0] + at(i, 0, 1) * r[1] + at(i, 0, 2) * r[2],
            at(i, 0, 1) * r[0] + at(i, 1, 1) * r[1] + at(i, 1, 2) * r[2],
            at(i, 0, 2) * r[0] + at(i, 1, 2) * r[1] + at(i, 2, 2) * r[2]};
  }
  void set_isotropic(double w) noexcept {
    for (std::size_t k = 0; k < 6; ++k) e[k].fill(k < 3 ? w : 0.0);
  }
};

/// The specific force at each sensor at which its weight is evaluated, one lane per sensor.
struct Forces {
  alignas(16) std::array<std::array<double, kLanes>, 3> f{};
  void set(int i, const Vec3& v) noexcept {
    for (std::size_t a = 0; a < 3; ++a) f[a][static_cast<std::size_t>(i)] = v[static_cast<Eigen::Index>(a)];
  }
};

/// The inverse of SensorUncertainty::covariance(f) (the GLS weight) of every sensor, written
/// out and inverted by cofactors:
///   C^2 (|f|^2 I + f f^T) + (S^2 - 2 C^2) diag(f o f) + white I.
/// One branch-free loop over the lanes, which the compiler vectorises.
void set_weights(Weights& wt, const SensorUncertainty& u, const Forces& f) noexcept {
  const double c2 = u.cross_axis_sigma * u.cross_axis_sigma;
  const double diag = u.scale_sigma * u.scale_sigma - c2;  // C^2 + (S^2 - 2 C^2)
  const double white = u.white_variance();
  for (std::size_t i = 0; i < kLanes; ++i) {
    const double x = f.f[0][i], y = f.f[1][i], z = f.f[2][i];
    const double x2 = x * x, y2 = y * y, z2 = z * z;
    const double base = c2 * (x2 + y2 + z2) + white;
    const double m00 = base + diag * x2, m11 = base + diag * y2, m22 = base + diag * z2;
    const double m01 = c2 * x * y, m02 = c2 * x * z, m12 = c2 * y * z;
    const double c00 = m11 * m22 - m12 * m12;
    const double c01 = m02 * m12 - m01 * m22;
    const double c02 = m01 * m12 - m02 * m11;
    const double inv_det = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02);
    wt.e[0][i] = c00 * inv_det;
    wt.e[1][i] = (m00 * m22 - m02 * m02) * inv_det;
    wt.e[2][i] = (m00 * m11 - m01 * m01) * inv_det;
    wt.e[3][i] = c01 * inv_det;
    wt.e[4][i] = c02 * inv_det;
    wt.e[5][i] = (m01 * m02 - m00 * m12) * inv_det;
  }
}

/// Channels excluded from the fit (FDIR, the frame's status bits): bit 3 i + a is axis a of
/// sensor i. A whole sensor gets weight 0; a single axis the inverse of the covariance of the
/// sensor's other axes (the 2x2 or 1x1 sub-block), so its correlation with them is dropped too.
/// `f` (GLS) gives the covariance at each sensor's force; null: the white variance (ML). Does
/// nothing for an empty mask (the unmasked path stays bit for bit what it was).
void apply_exclusions(Weights& wt, const SensorUncertainty& u, const Forces* f,
                      std::uint32_t excluded) noexcept {
  if (excluded == 0) return;
  for (int i = 0; i < kSensors; ++i) {
    const std::uint32_t axes = (excluded >> (3 * i)) & 7u;
    if (axes == 0) continue;
    const auto ui = static_cast<std::size_t>(i);
    for (std::size_t k = 0; k < 6; ++k) wt.e[k][ui] = 0.0;
    if (axes == 7u) continue;
    Mat3 c = Mat3::Identity() * u.white_variance();
    if (f != nullptr) c = u.covariance(Vec3(f->f[0][ui], f->f[1][ui], f->f[2][ui]));
    std::array<int, 3> keep{};
    int n = 0;
    for (int a = 0; a < 3; ++a)
      if ((axes & (1u << a)) == 0) keep[static_cast<std::size_t>(n++)] = a;
    if (n == 1) {
      const int a = keep[0];
      wt.e[static_cast<std::size_t>(sym6(a, a))][ui] = 1.0 / c(a, a);
    } else {  // n == 2
      const int a = keep[0], b = keep[1];
      const double det = c(a, a) * c(b, b) - c(a, b) * c(a, b);
      wt.e[static_cast<std::size_t>(sym6(a, a))][ui] = c(b, b) / det;
      wt.e[static_cast<std::size_t>(sym6(b, b))][ui] = c(a, a) / det;
      wt.e[static_cast<std::size_t>(sym6(a, b))][ui] = -c(a, b) / det;
    }
  }
}

// ---- the sparse linear design ---------------------------------------------------------------

/// Index of W2(a, b) in s = (W11, W22, W33, W12, W13, W23), offset 6 in x.
constexpr int sym_index(int a, int b) noexcept {
  if (a == b) return 6 + a;
  const int lo = a < b ? a : b;
  const int hi = a < b ? b : a;
  return lo == 0 ? (hi == 1 ? 9 : 10) : 11;
}
/// Levi-Civita symbol for distinct a, b, c.
constexpr double levi(int a, int b) noexcept { return (b - a + 3) % 3 == 1 ? 1.0 : -1.0; }

/// Inverse of a symmetric 3x3 matrix by cofactors, reading its upper triangle only. A
/// singular input gives non-finite entries, which the callers test for.
template <typename M>
Mat3 sym_inverse(const Eigen::MatrixBase<M>& m) noexcept {
  const double m00 = m(0, 0), m01 = m(0, 1), m02 = m(0, 2);
  const double m11 = m(1, 1), m12 = m(1, 2), m22 = m(2, 2);
  const double c00 = m11 * m22 - m12 * m12;
  const double c01 = m02 * m12 - m01 * m22;
  const double c02 = m01 * m12 - m02 * m11;
  const double c11 = m00 * m22 - m02 * m02;
  const double c12 = m01 * m02 - m00 * m12;
  const double c22 = m00 * m11 - m01 * m01;
  const double inv_det = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02);
  Mat3 out;
  out << c00, c01, c02, c01, c11, c12, c02, c12, c22;
  return out * inv_det;
}

/// LDL^T of a symmetric 3x3 matrix (no pivoting: the Gauss-Newton Hessian is positive
/// semi-definite, and a Newton Hessian that is not is meant to fail) and the solve. ok() is false when a pivot is not positive against the
/// largest diagonal entry (1e-14): the rate is not determined.
struct Ldlt3 {
  double d0{0}, d1{0}, d2{0}, l10{0}, l20{0}, l21{0};
  bool positive{false};
  explicit Ldlt3(const Mat3& h) noexcept {
    const double scale = 1e-14 * std::max({std::abs(h(0, 0)), std::abs(h(1, 1)), std::abs(h(2, 2))});
    d0 = h(0, 0);
    if (!(d0 > scale)) return;
    l10 = h(1, 0) / d0;
    l20 = h(2, 0) / d0;
    d1 = h(1, 1) - l10 * l10 * d0;
    if (!(d1 > scale)) return;
    l21 = (h(2, 1) - l20 * l10 * d0) / d1;
    d2 = h(2, 2) - l20 * l20 * d0 - l21 * l21 * d1;
    positive = d2 > scale;
  }
  bool ok() const noexcept { return positive; }
  Vec3 solve(const Vec3& b) const noexcept {
    const double z0 = b[0];
    const double z1 = b[1] - l10 * z0;
    const double z2 = b[2] - l20 * z0 - l21 * z1;
    const double x2 = z2 / d2;
    const double x1 = z1 / d1 - l21 * x2;
    const double x0 = z0 / d0 - l10 * x1 - l20 * x2;
    return {x0, x1, x2};
  }
};

/// The linear stage, y_i - a~_i = A_i x, for a sensor at rho e_j moving at nu e_j (F0: rho =
/// nu = 0). Row k of A_i is
///   f0_k (1),  W2(k, j) (rho),  and for k != j, with l = 3 - k - j:
///   alpha_l (rho levi(k, l): alpha x r),  c_l (2 nu levi(k, l): 2 c x v).
/// Every column of A_i therefore has at most one non-zero: A_i = B_j diag(g_i), with B_j a
/// constant 0/+-1 pattern of 10 active columns (AxisPattern) and g_i = (1, rho, rho, 2 nu)
/// per column group. All products with A_i below go through that pattern.
struct Design {
  std::array<double, kSensors> rho{};  // coordinate of sensor i on its axis
  std::array<double, kSensors> nu{};   // its body-relative velocity along it
  Channels rhs;                        // y - a~
};

/// The axis sensor i lies on (F0: 0, with rho = 0 it only has the f0 columns).
constexpr int sensor_axis(int i) noexcept { return i == 0 ? 0 : (i - 1) % 3; }

Design make_design(const SensorKinematics& k, const Channels& y) noexcept {
  Design d;
  for (int i = 0; i < kSensors; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const int j = sensor_axis(i);
    d.rho[ui] = k.r[ui][j];
    d.nu[ui] = k.v[ui][j];
  }
  d.rhs = y;
  for (int i = 0; i < kSensors; ++i) d.rhs.segment<3>(3 * i) -= k.a_rel[static_cast<std::size_t>(i)];
  return d;
}

/// B_j of Design: active column a sits on row row[a] with sign sign[a].
struct AxisPattern {
  std::array<int, 10> col;
  std::array<int, 10> row;
  std::array<double, 10> sign;
};
constexpr AxisPattern axis_pattern(int j) noexcept {
  AxisPattern p{};
  for (int kk = 0; kk < 3; ++kk) {
    p.col[static_cast<std::size_t>(kk)] = kk;  // f0_k
    p.row[static_cast<std::size_t>(kk)] = kk;
    p.sign[static_cast<std::size_t>(kk)] = 1.0;
    p.col[static_cast<std::size_t>(3 + kk)] = sym_index(kk, j);  // W2(k, j)
    p.row[static_cast<std::size_t>(3 + kk)] = kk;
    p.sign[static_cast<std::size_t>(3 + kk)] = 1.0;
  }
  for (int a = 0; a < 2; ++a) {
    const int l = (j + 1 + a) % 3;
    const int kk = 3 - l - j;
    const auto ia = static_cast<std::size_t>(6 + a);
    const auto ic = static_cast<std::size_t>(8 + a);
    p.col[ia] = 3 + l;  // alpha_l
    p.col[ic] = 12 + l;  // c_l
    p.row[ia] = p.row[ic] = kk;
    p.sign[ia] = p.sign[ic] = levi(kk, l);
  }
  return p;
}

/// The signed column scales g_a sign_a of a sensor at rho, nu on axis j.
inline std::array<double, 10> column_scales(const AxisPattern& p, double rho,
                                            double nu) noexcept __attribute__((always_inline));
inline std::array<double, 10> column_scales(const AxisPattern& p, double rho, double nu) noexcept {
  std::array<double, 10> g{};
  for (std::size_t a = 0; a < 3; ++a) g[a] = 1.0;
  for (std::size_t a = 3; a < 6; ++a) g[a] = rho;
  for (std::size_t a = 6; a < 8; ++a) g[a] = rho * p.sign[a];
  for (std::size_t a = 8; a < 10; ++a) g[a] = 2.0 * nu * p.sign[a];
  return g;
}

/// Column group of active column a of AxisPattern: 0 f0 (scale 1), 1 W2 and alpha (rho),
/// 2 Coriolis (2 nu).
constexpr int column_group(std::size_t a) noexcept { return a < 3 ? 0 : (a < 8 ? 1 : 2); }

/// One entry of the upper triangle the sensors on axis j add to:
///   N(lo, hi) += g_a g_c W(ra, rc) = coef * (sum over the axis' sensors of kappa_kind W(ra, rc)),
/// kappa = (1, rho, rho^2, nu, rho nu, nu^2), coef = sign_a sign_c 2^(Coriolis columns).
struct PairTerm {
  int lo, hi, kind, entry;
  double coef;
};
constexpr std::array<PairTerm, 55> pair_terms(int j) noexcept {
  const AxisPattern p = axis_pattern(j);
  constexpr int kinds[3][3] = {{0, 1, 3}, {1, 2, 4}, {3, 4, 5}};
  std::array<PairTerm, 55> out{};
  std::size_t n = 0;
  for (std::size_t a = 0; a < 10; ++a)
    for (std::size_t c = a; c < 10; ++c) {
      const int ga = column_group(a), gc = column_group(c);
      const double coef = p.sign[a] * p.sign[c] * (ga == 2 ? 2.0 : 1.0) * (gc == 2 ? 2.0 : 1.0);
      out[n++] = PairTerm{std::min(p.col[a], p.col[c]), std::max(p.col[a], p.col[c]),
                          kinds[ga][gc], sym6(p.row[a], p.row[c]), coef};
    }
  return out;
}
template <int J>
inline constexpr std::array<PairTerm, 55> kPairTerms = pair_terms(J);
template <int J>
inline constexpr AxisPattern kPattern = axis_pattern(J);

/// The weights of the sensors on one axis, combined by kind (PairTerm), and their W r.
struct AxisSums {
  std::array<std::array<double, 6>, 6> m{};  // m[kind][sym6 entry]
  std::array<Vec3, 3> wr{Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};  // sum of (1, rho, 2 nu) W_i r_i
};

// Fold expressions over the constant tables: every index below is a compile-time constant,
// so each term is one multiply-add (an add where coef is +-1) at a fixed address.
template <int J, std::size_t... I>
void add_pairs(const AxisSums& m, Mat15& t, std::index_sequence<I...>) noexcept {
  ((t(kPairTerms<J>[I].lo, kPairTerms<J>[I].hi) +=
    kPairTerms<J>[I].coef * m.m[static_cast<std::size_t>(kPairTerms<J>[I].kind)]
                               [static_cast<std::size_t>(kPairTerms<J>[I].entry)]),
   ...);
}
template <int J, std::size_t... A>
void add_rhs(const AxisSums& m, Vec15& b, std::index_sequence<A...>) noexcept {
  ((b[kPattern<J>.col[A]] += kPattern<J>.sign[A] *
                             m.wr[static_cast<std::size_t>(column_group(A))][kPattern<J>.row[A]]),
   ...);
}
template <int J, std::size_t... A>
void add_prediction(const Vec15& x, const std::array<double, 10>& g, Vec3& out,
                    std::index_sequence<A...>) noexcept {
  ((out[kPattern<J>.row[A + 3]] += g[A + 3] * x[kPattern<J>.col[A + 3]]), ...);
}

template <int J>
Vec3 predict_on_axis(double rho, double nu, const Vec15& x) noexcept {
  const std::array<double, 10> g = column_scales(kPattern<J>, rho, nu);
  Vec3 out = x.head<3>();
  add_prediction<J>(x, g, out, std::make_index_sequence<7>{});
  return out;
}

/// A_i x, the model prediction of sensor i without a~, for every sensor: f(i, prediction) is
/// called in sensor order, with the axis of each sensor known at compile time.
template <typename F>
inline __attribute__((always_inline)) void for_each_prediction(const Design& d, const Vec15& x,
                                                                F&& f) noexcept {
  f(0, Vec3(x.head<3>()));
  const auto on_axis = [&](auto axis, int i) {
    const auto ui = static_cast<std::size_t>(i);
    f(i, predict_on_axis<decltype(axis)::value>(d.rho[ui], d.nu[ui], x));
  };
  using A0 = std::integral_constant<int, 0>;
  using A1 = std::integral_constant<int, 1>;
  using A2 = std::integral_constant<int, 2>;
  on_axis(A0{}, fixed_sensor(0));
  on_axis(A1{}, fixed_sensor(1));
  on_axis(A2{}, fixed_sensor(2));
  on_axis(A0{}, vibrating_sensor(0));
  on_axis(A1{}, vibrating_sensor(1));
  on_axis(A2{}, vibrating_sensor(2));
}

/// N = sum_i A_i^T W_i A_i and b = sum_i A_i^T W_i (y_i - a~_i) through the pattern:
///   N(col_a, col_c) += g_a g_c W_i(row_a, row_c),  b(col_a) += g_a (W_i r_i)(row_a).
/// The two sensors on an axis share the pattern, so their weights are first combined by the
/// product of column scales they enter with (AxisSums: 72 multiplies), and the 55 entries of
/// the triangle are then added once per axis instead of once per sensor.
template <int J>
void accumulate_axis(const Design& d, const Weights& wt, Mat15& t, Vec15& b) noexcept {
  AxisSums m;
  for (const int i : {fixed_sensor(J), vibrating_sensor(J)}) {
    const auto ui = static_cast<std::size_t>(i);
    const double rho = d.rho[ui], nu = d.nu[ui];
    const std::array<double, 6> kappa{1.0, rho, rho * rho, nu, rho * nu, nu * nu};
    for (std::size_t kind = 0; kind < 6; ++kind)
      for (std::size_t e = 0; e < 6; ++e) m.m[kind][e] += kappa[kind] * wt.e[e][ui];
    const Vec3 wr = wt.times(i, d.rhs.segment<3>(3 * i));
    m.wr[0] += wr;
    m.wr[1] += rho * wr;
    m.wr[2] += (2.0 * nu) * wr;
  }
  add_rhs<J>(m, b, std::make_index_sequence<10>{});
  add_pairs<J>(m, t, std::make_index_sequence<55>{});
}

/// Only N's upper triangle is formed: the elimination in reduce() reads nothing else.
void accumulate(const Design& d, const Weights& wt, Mat15& n, Vec15& b) noexcept {
  n.setZero();
  b.setZero();
  for (int a = 0; a < 3; ++a)
    for (int c = a; c < 3; ++c) n(a, c) = wt.at(0, a, c);
  b.head<3>() = wt.times(0, d.rhs.head<3>());
  accumulate_axis<0>(d, wt, n, b);
  accumulate_axis<1>(d, wt, n, b);
  accumulate_axis<2>(d, wt, n, b);
}

// ---- the reduced problem in w ---------------------------------------------------------------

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

Vec15 full_state(const Reduced& red, const Vec3& w) noexcept {
  Vec15 x;
  const Vec9 v = v_of(w);
  x.head<6>() = red.x_u - red.x_uv.lazyProduct(v);  // the profiled f0, alpha
  x.tail<9>() = v;
  return x;
}

void set_weights_at(Weights& wt, const Design& d, const Vec15& x, const SensorUncertainty& u,
                    const SensorKinematics& k, std::uint32_t excluded) noexcept {
  Forces f;
  for_each_prediction(d, x, [&](int i, const Vec3& ax) {
    f.set(i, ax + k.a_rel[static_cast<std::size_t>(i)]);
  });
  set_weights(wt, u, f);
  apply_exclusions(wt, u, &f, excluded);
}

/// The weighted residual sum of squares; with `info`, also each sensor's share and every
/// sensor's model prediction (excluded ones too: their weight is 0, their prediction is not).
double chi_square(const Design& d, const Weights& wt, const Vec15& x, const SensorKinematics& k,
                  detail::FitInfo* info) noexcept {
  double chi2 = 0.0;
  for_each_prediction(d, x, [&](int i, const Vec3& ax) {
    const Vec3 r = d.rhs.segment<3>(3 * i) - ax;
    const double q = r.dot(wt.times(i, r));
    chi2 += q;
    if (info != nullptr) {
      info->chi2_sensor[static_cast<std::size_t>(i)] = q;
      info->prediction.segment<3>(3 * i) = ax + k.a_rel[static_cast<std::size_t>(i)];
    }
  });
  return chi2;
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

Estimate estimate_ml(const ClusterGeometry& g, const ClusterSample& s, const EstimatorOptions& o,
                     bool error_aware, const Vec3* hint) noexcept {
  return detail::estimate_ml_with_prior(g, s, o, error_aware, hint, nullptr, nullptr);
}

Estimate detail::estimate_ml_with_prior(const ClusterGeometry& g, const ClusterSample& s,
                                        const EstimatorOptions& o, bool error_aware,
                                        const Vec3* hint, const Vec9* prior,
                                        Vec9* fitted) noexcept {
  MlRequest req;
  req.hint = hint;
  req.prior = prior;
  return estimate_ml_masked(g, s, o, error_aware, req, fitted, nullptr);
}

Estimate detail::estimate_ml_masked(const ClusterGeometry& g, const ClusterSample& s,
                                    const EstimatorOptions& o, bool error_aware,
                                    const MlRequest& req, Vec9* fitted, FitInfo* info) noexcept {
  if (!detail::plausible(s)) return detail::invalid_estimate(s.t, kFlagInvalidInput);
  const std::uint32_t excluded = (req.excluded | s.excluded_channels) & kAllChannels;
  const int included = excluded == 0 ? kChannels : kChannels - std::popcount(excluded);
  // f0, alpha and w need at least 9 channels; fewer cannot determine them.
  if (included < 9) return detail::invalid_estimate(s.t, kFlagIllConditioned | kFlagNoRate);
  const SensorKinematics k = sensor_kinematics(g, s.phase_rad);
  const Design d = make_design(k, s.y);

  Weights wt;
  bool weights_from_model = false;
  if (error_aware && req.prior != nullptr) {
    // GLS weights from the model of a recent fit, evaluated at this sample's kinematics: they
    // do not depend on this sample's errors, so one pass is as unbiased as a reweighting.
    Vec15 xp;
    xp.head<6>() = req.prior->head<6>();
    xp.tail<9>() = v_of(req.prior->tail<3>());
    set_weights_at(wt, d, xp, o.sensor, k, excluded);
    weights_from_model = true;
  } else if (error_aware) {
    Forces f;
    for (int i = 0; i < kSensors; ++i) f.set(i, sensor_of(s.y, i));
    set_weights(wt, o.sensor, f);
    apply_exclusions(wt, o.sensor, &f, excluded);
  } else {
    wt.set_isotropic(1.0 / o.sensor.white_variance());
    apply_exclusions(wt, o.sensor, nullptr, excluded);
  }

  Reduced red;
  WSolution sol;
  const int passes = error_aware && !weights_from_model ? 1 + std::max(0, o.gls_reweights) : 1;
  CostPair cost;
  for (int pass = 0; pass < passes; ++pass) {
    if (pass > 0) set_weights_at(wt, d, full_state(red, sol.w), o.sensor, k, excluded);
    reduce(d, wt, red, excluded != 0);
    if (!red.ok) return detail::invalid_estimate(s.t, kFlagIllConditioned | kFlagNoRate);
    // Start from the previous pass, else from the direct solution of this sample's linear
    // stage. (The previous sample's fit is a worse start: its distance to this optimum holds
    // both samples' noise, and it takes 3 Newton iterations where this takes 2.) The direct
    // solution uses every sensor: with some excluded, the caller's start (a recent fit) is
    // used instead.
    const Vec3 w_start =
        pass > 0 ? sol.w
        : req.start != nullptr
            ? *req.start
            : starting_rate(red, k, s.y, weights_from_model ? req.prior : nullptr);
    sol = solve_rate(red, w_start, o.max_iterations);
    cost = reduced_cost_pair(red, sol.w);
    // Newton may settle in the mirrored basin when the start was signed wrongly.
    if (cost.minus < cost.plus) {
      const WSolution alt = solve_rate(red, -sol.w, o.max_iterations);
      const CostPair alt_cost = reduced_cost_pair(red, alt.w);
      if (alt_cost.plus < cost.plus) {
        sol = alt;
        cost = alt_cost;
      }
    }
  }

  std::uint32_t flags = excluded != 0 ? kFlagSensorIsolated : 0u;
  if (sol.singular) {
    // Not even the magnitude is determined (w ~ 0 with no vibrator moving): no rate.
    return detail::invalid_estimate(s.t, flags | kFlagIllConditioned | kFlagNoRate);
  }
  const Vec15 x = full_state(red, sol.w);
  Estimate e;
  e.t = s.t;
  e.alpha = x.segment<3>(3);
  e.w = sol.w;
  e.chi2 = chi_square(d, wt, x, k, info);
  e.dof = included - 9;
  e.iterations = sol.iterations;
  e.excluded_channels = excluded;
  if (!sol.converged) flags |= kFlagNotConverged;
  if (e.chi2 > o.poor_fit_ratio * std::max(e.dof, 1)) flags |= kFlagPoorFit;

  e.cov = reduced_covariance(red, sol);
  if (!e.cov.allFinite() || !e.w.allFinite() || !e.alpha.allFinite()) {
    return detail::invalid_estimate(s.t, flags | kFlagIllConditioned | kFlagNoRate);
  }
  if (o.static_covariance) {
    // ML's weights are isotropic, so its static part is the bias's share of the white variance.
    const double uncorrelated = o.sensor.uncorrelated_variance();
    if (error_aware) {
      if (req.static_part) {
        int slot = -1;
        if (req.share != nullptr) {
          Vec9 theta;
          theta << x.head<6>(), sol.w;
          slot = req.share->find(s.t, s.phase_rad, excluded, theta);
        }
        if (req.static_slot != nullptr) *req.static_slot = slot;
        if (slot < 0) {
          e.cov_static = gls_static_covariance(d, wt, red, e.cov, sol.w_lin, uncorrelated);
          e.static_exact = true;
        }
      }
    } else if (o.sensor.white_variance() > uncorrelated) {
      e.cov_static = e.cov * (1.0 - uncorrelated / o.sensor.white_variance());
      e.static_exact = true;
    }
  }
  const double llr = 0.5 * (cost.minus - cost.plus);
  if (!(llr >= o.sign_llr_threshold) && e.w.squaredNorm() > e.cov.topLeftCorner<3, 3>().trace()) {
    // The data cannot tell w from -w well enough (cos ~ 0 on the vibrators that matter, or a
    // Coriolis signal small against the expected cross-axis leak). The magnitude is still
    // right; the sign follows the hint if there is one, else the better fit, and says so.
    flags |= detail::resolve_ambiguous_sign(e.w, req.hint, true);
  }
  e.flags = flags;
  e.quality = detail::quality_from_flags(flags);
  if (fitted != nullptr) *fitted << x.head<6>(), sol.w;
  if (info != nullptr) {
    info->theta << x.head<6>(), e.w;
    info->dof = e.dof;
  }
  return e;
}

}  // namespace gyroless
