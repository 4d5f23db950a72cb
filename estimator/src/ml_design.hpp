// The ML fit's weights and its sparse linear design: the per-sensor GLS weights in vector
// lanes, the linear stage y_i - a~_i = A_i x through the constant pattern of A_i, and the
// normal equations N = sum A_i^T W_i A_i, b = sum A_i^T W_i (y_i - a~_i).
//
// For ml.cpp alone, as are ml_reduced.hpp and ml_static_covariance.hpp: the fit's pieces, one
// concern per file, in one translation unit (an unnamed namespace) so that the compiler
// inlines them into the fit as it did when they were one file. As translation units of their
// own they cost the estimate 2 % more instructions (callgrind, gyrolessd --replay).
#pragma once

#include "internal.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <utility>

namespace gyroless::detail::ml {
namespace {

using Mat9 = Eigen::Matrix<double, 9, 9>;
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

}  // namespace
}  // namespace gyroless::detail::ml
