// Shared pieces of the estimators (not installed).
#pragma once

#include "gyroless/core/cluster.hpp"
#include "gyroless/core/sensor_model.hpp"
#include "gyroless/estimator/estimate.hpp"
#include "gyroless/estimator/estimator.hpp"

#include <Eigen/Cholesky>

#include <array>
#include <cmath>
#include <cstddef>
#include <memory>

namespace gyroless::detail {

class StaticShare;  // static_share.hpp

/// vec(M) index of M(row, col) in column-major order.
constexpr int vec_index(int row, int col) noexcept { return 3 * col + row; }

inline bool all_finite(const ClusterSample& s) noexcept {
  return s.y.allFinite() && s.phase_rad.allFinite() && std::isfinite(s.t);
}

/// A measured specific force beyond this is not an accelerometer output (MEMS parts saturate
/// far below; the paper's along-axis V channels reach ~1e5 m/s^2).
inline constexpr double kAbsurdSpecificForce = 1e8;

inline bool plausible(const ClusterSample& s) noexcept {
  return all_finite(s) && s.y.cwiseAbs().maxCoeff() < kAbsurdSpecificForce;
}

/// M = [alpha]x + [w]x^2 from the fixed sensors: M e_j = (y_Fj - y_F0) / D_j (equations.md s.5).
inline Mat3 fixed_sensor_matrix(const ClusterGeometry& g, const Channels& y) noexcept {
  Mat3 m;
  for (int j = 0; j < 3; ++j)
    m.col(j) = (sensor_of(y, fixed_sensor(j)) - sensor_of(y, 0)) / g.spacing_m[j];
  return m;
}

/// The linear map vec(M) = K y of fixed_sensor_matrix (9 x 21).
inline Eigen::Matrix<double, 9, kChannels> fixed_sensor_matrix_map(const ClusterGeometry& g) noexcept {
  Eigen::Matrix<double, 9, kChannels> k = Eigen::Matrix<double, 9, kChannels>::Zero();
  for (int j = 0; j < 3; ++j)
    for (int r = 0; r < 3; ++r) {
      k(vec_index(r, j), channel_index(fixed_sensor(j), r)) = 1.0 / g.spacing_m[j];
      k(vec_index(r, j), channel_index(0, r)) = -1.0 / g.spacing_m[j];
    }
  return k;
}

/// Channel covariance propagated through a linear map K (rows x 21): K Sigma K^T with Sigma the
/// block-diagonal per-sensor covariance of `u` evaluated at the measured outputs y.
template <int Rows>
Eigen::Matrix<double, Rows, Rows> propagate(const Eigen::Matrix<double, Rows, kChannels>& k,
                                            const Channels& y, const SensorUncertainty& u,
                                            double white_scale = 1.0) noexcept {
  Eigen::Matrix<double, Rows, Rows> cov = Eigen::Matrix<double, Rows, Rows>::Zero();
  for (int i = 0; i < kSensors; ++i) {
    Mat3 c = u.covariance(sensor_of(y, i));
    c.diagonal().array() -= (1.0 - white_scale) * u.white_variance();
    const Eigen::Matrix<double, Rows, 3> ki = k.template middleCols<3>(3 * i);
    cov.noalias() += (ki * c).lazyProduct(ki.transpose());
  }
  return cov;
}

/// Inverse of a symmetric positive-definite 6x6 matrix by 3x3 blocks with closed-form 3x3
/// inverses (several times cheaper than a general 6x6 solve at this size).
/// Inverses of N symmetric positive-definite 6x6 matrices (in[l] -> out[l]; out may be in),
/// blockwise with 3x3 cofactor inverses and the Schur complement of the top-left block:
///   A^-1, S = D - B^T A^-1 B, [[A^-1 + A^-1 B S^-1 B^T A^-1, -A^-1 B S^-1], [., S^-1]].
/// Only the upper triangles of the inputs are read. Every step is a loop over the N lanes,
/// which the compiler vectorises, and which keeps N independent dependency chains (two
/// divisions deep) in flight: the fusion inverts one covariance per cluster.
template <std::size_t N>
void inverse_spd6_batch(const Mat6* const* in, Mat6* const* out) noexcept {
  constexpr std::size_t kSym[3][3] = {{0, 3, 4}, {3, 1, 5}, {4, 5, 2}};  // (00, 11, 22, 01, 02, 12)
  constexpr std::size_t kRow[6] = {0, 1, 2, 0, 0, 1};
  constexpr std::size_t kCol[6] = {0, 1, 2, 1, 2, 2};
  const auto idx = [](std::size_t k) noexcept { return static_cast<Eigen::Index>(k); };
  double a[6][N], b[9][N], d[6][N];
  for (std::size_t l = 0; l < N; ++l) {
    const Mat6& m = *in[l];
    for (std::size_t e = 0; e < 6; ++e) {
      a[e][l] = m(idx(kRow[e]), idx(kCol[e]));
      d[e][l] = m(idx(3 + kRow[e]), idx(3 + kCol[e]));
    }
    for (std::size_t r = 0; r < 3; ++r)
      for (std::size_t c = 0; c < 3; ++c) b[3 * r + c][l] = m(idx(r), idx(3 + c));
  }
  const auto sym_inverse = [](const double (&m)[6][N], double (&o)[6][N]) noexcept {
    for (std::size_t l = 0; l < N; ++l) {
      const double m00 = m[0][l], m11 = m[1][l], m22 = m[2][l];
      const double m01 = m[3][l], m02 = m[4][l], m12 = m[5][l];
      const double c00 = m11 * m22 - m12 * m12, c01 = m02 * m12 - m01 * m22;
      const double c02 = m01 * m12 - m02 * m11, c11 = m00 * m22 - m02 * m02;
      const double c12 = m01 * m02 - m00 * m12, c22 = m00 * m11 - m01 * m01;
      const double inv_det = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02);
      o[0][l] = c00 * inv_det;
      o[1][l] = c11 * inv_det;
      o[2][l] = c22 * inv_det;
      o[3][l] = c01 * inv_det;
      o[4][l] = c02 * inv_det;
      o[5][l] = c12 * inv_det;
    }
  };
  double a_inv[6][N], ab[9][N], schur[6][N], s_inv[6][N], off[9][N], top[6][N];
  sym_inverse(a, a_inv);
  for (std::size_t r = 0; r < 3; ++r)  // ab = A^-1 B
    for (std::size_t c = 0; c < 3; ++c)
      for (std::size_t l = 0; l < N; ++l)
        ab[3 * r + c][l] = a_inv[kSym[r][0]][l] * b[c][l] + a_inv[kSym[r][1]][l] * b[3 + c][l] +
                           a_inv[kSym[r][2]][l] * b[6 + c][l];
  for (std::size_t e = 0; e < 6; ++e)  // S = D - B^T ab
    for (std::size_t l = 0; l < N; ++l)
      schur[e][l] = d[e][l] - (b[kRow[e]][l] * ab[kCol[e]][l] + b[3 + kRow[e]][l] * ab[3 + kCol[e]][l] +
                               b[6 + kRow[e]][l] * ab[6 + kCol[e]][l]);
  sym_inverse(schur, s_inv);
  for (std::size_t r = 0; r < 3; ++r)  // off = -ab S^-1
    for (std::size_t c = 0; c < 3; ++c)
      for (std::size_t l = 0; l < N; ++l)
        off[3 * r + c][l] = -(ab[3 * r][l] * s_inv[kSym[0][c]][l] + ab[3 * r + 1][l] * s_inv[kSym[1][c]][l] +
                              ab[3 * r + 2][l] * s_inv[kSym[2][c]][l]);
  for (std::size_t e = 0; e < 6; ++e)  // top = A^-1 - off ab^T
    for (std::size_t l = 0; l < N; ++l)
      top[e][l] = a_inv[e][l] - (off[3 * kRow[e]][l] * ab[3 * kCol[e]][l] +
                                 off[3 * kRow[e] + 1][l] * ab[3 * kCol[e] + 1][l] +
                                 off[3 * kRow[e] + 2][l] * ab[3 * kCol[e] + 2][l]);
  for (std::size_t l = 0; l < N; ++l) {
    Mat6& o = *out[l];
    for (std::size_t r = 0; r < 3; ++r)
      for (std::size_t c = 0; c < 3; ++c) {
        o(idx(r), idx(c)) = top[kSym[r][c]][l];
        o(idx(3 + r), idx(3 + c)) = s_inv[kSym[r][c]][l];
        o(idx(r), idx(3 + c)) = off[3 * r + c][l];
        o(idx(3 + c), idx(r)) = off[3 * r + c][l];
      }
  }
}

inline Mat6 inverse_spd6(const Mat6& m) noexcept {
  Mat6 out;
  const Mat6* in = &m;
  Mat6* o = &out;
  inverse_spd6_batch<1>(&in, &o);
  return out;
}

inline Quality quality_from_flags(std::uint32_t flags) noexcept {
  constexpr std::uint32_t invalid = kFlagInvalidInput | kFlagNoRate | kFlagWarmingUp;
  constexpr std::uint32_t degraded = kFlagSignAmbiguous | kFlagSignFromHint | kFlagOffPhaseLock |
                                     kFlagIllConditioned | kFlagNotConverged | kFlagDegraded |
                                     kFlagPoorFit | kFlagSensorIsolated;
  if (flags & invalid) return Quality::kInvalid;
  if (flags & degraded) return Quality::kDegraded;
  return Quality::kGood;
}

inline Estimate invalid_estimate(double t, std::uint32_t flags) noexcept {
  Estimate e;
  e.t = t;
  e.flags = flags;
  e.quality = Quality::kInvalid;
  return e;
}

/// Chooses the global sign of an ambiguous rate: agree with the hint when there is one;
/// otherwise keep the caller's choice if it has one (`keep`, e.g. the better-fitting sign of the
/// ML fit) or make the largest component positive. Returns the flags that describe the choice.
inline std::uint32_t resolve_ambiguous_sign(Vec3& w, const Vec3* hint, bool keep) noexcept {
  if (hint != nullptr && hint->allFinite() && hint->squaredNorm() > 0.0) {
    if (w.dot(*hint) < 0.0) w = -w;
    return kFlagSignAmbiguous | kFlagSignFromHint;
  }
  if (!keep) {
    Eigen::Index k = 0;
    w.cwiseAbs().maxCoeff(&k);
    if (w[k] < 0.0) w = -w;
  }
  return kFlagSignAmbiguous;
}

using Vec9 = Eigen::Matrix<double, 9, 1>;
using Mat9 = Eigen::Matrix<double, 9, 9>;

/// Every channel of a cluster (the mask of bits 3 * sensor + axis).
inline constexpr std::uint32_t kAllChannels = (1u << kChannels) - 1u;
/// The three channels of a sensor in a channel mask.
constexpr std::uint32_t sensor_channels(int sensor) noexcept { return 7u << (3 * sensor); }

/// estimate_ml, optionally weighting (GLS) with the model of a previous fit `prior` =
/// (f0, alpha, w) instead of the measurements, in a single pass; returns this fit in `fitted`.
Estimate estimate_ml_with_prior(const ClusterGeometry& g, const ClusterSample& s,
                                const EstimatorOptions& o, bool error_aware, const Vec3* hint,
                                const Vec9* prior, Vec9* fitted) noexcept;

/// What estimate_ml_masked takes beyond the sample.
struct MlRequest {
  const Vec3* hint{nullptr};   // previous rate, for the sign where the data cannot fix it
  const Vec9* prior{nullptr};  // GLS: weight with this fit's model (single pass)
  std::uint32_t excluded{0};   // channels left out of the fit (bit 3 * sensor + axis)
  /// Starting rate for Newton; null: this sample's direct (unweighted, all-sensor) solution,
  /// which a faulty sensor would spoil, so a masked fit is given a recent fit's rate.
  const Vec3* start{nullptr};
  /// With EstimatorOptions::static_covariance, GLS's static part: false, none (only the rate is
  /// wanted); true, exact unless `share` can carry a recent one to this fit's state, and then
  /// left zero for share->finish() (static_share.hpp), with the slot to carry from in
  /// *static_slot (-1 where it is exact).
  bool static_part{true};
  const StaticShare* share{nullptr};
  int* static_slot{nullptr};
};

/// What a fit leaves for fault detection (fdir.cpp).
struct FitInfo {
  Vec9 theta{Vec9::Zero()};                 // f0, alpha, w
  std::array<double, kSensors> chi2_sensor{};  // r_i^T W_i r_i (0 for excluded sensors)
  Channels prediction{Channels::Zero()};    // h_i(theta) of every sensor, excluded ones too
  int dof{0};                               // included channels - 9
};

/// ML / GLS on the channels not in req.excluded nor s.excluded_channels, with the weights and covariance of that
/// subset; `fitted` and `info` may be null. A subset that does not determine f0, alpha and w
/// gives an invalid estimate (kFlagNoRate | kFlagIllConditioned); an estimate with channels
/// excluded carries kFlagSensorIsolated and Estimate::excluded_channels. With nothing
/// excluded the result is the unmasked one, bit for bit.
Estimate estimate_ml_masked(const ClusterGeometry& g, const ClusterSample& s,
                            const EstimatorOptions& o, bool error_aware, const MlRequest& req,
                            Vec9* fitted, FitInfo* info) noexcept;

/// ML / GLS with sensor fault detection, isolation and recovery (fdir.cpp).
std::unique_ptr<ClusterEstimator> make_fdir_estimator(Method m, const ClusterGeometry& g,
                                                      const EstimatorOptions& o);

/// The exact sensor model of equations.md s.2 and its Jacobian in theta = (f0, alpha, w), for
/// the bound and the fault tests (independent of the estimator's reduced algebra).
Vec3 exact_model(const SensorKinematics& k, std::size_t i, const Vec3& f0, const Vec3& alpha,
                 const Vec3& w) noexcept;
Eigen::Matrix<double, 3, 9> exact_jacobian(const SensorKinematics& k, std::size_t i,
                                           const Vec3& w) noexcept;
/// The inverse of the 3x3 covariance c restricted to the axes not in `out` (bit a: axis a),
/// embedded in 3x3 with zeros for the axes left out: a sensor's weight without those axes.
Mat3 embedded_inverse(const Mat3& c, std::uint32_t out) noexcept;

}  // namespace gyroless::detail
