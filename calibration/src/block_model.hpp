// The residual model of one (segment, sensor) block of the calibration fit (docs/calibration.md):
// the whitened statistics of a block, its residual as a template on the scalar (double for the
// initialisation grid, Ceres' Jets for the fit) and the Ceres cost functors. Internal to
// gyroless::calibration; the functors are instantiated with Jets only in solver.cpp, where
// every AutoDiff residual lives (they compile slowly).
#pragma once

#include "gyroless/calibration/calibration.hpp"

#include <Eigen/Geometry>

#include <cmath>
#include <cstddef>

namespace gyroless::calibration::fit {

using Mat5 = Eigen::Matrix<double, kMaxBasis, kMaxBasis>;
using Mat53 = Eigen::Matrix<double, kMaxBasis, 3>;

/// One (segment, sensor) block: whitened r = A beta - c per channel (rows past the rank are 0).
struct BlockData {
  Mat5 a{Mat5::Zero()};
  Mat53 c{Mat53::Zero()};
  int rank{0};
  int basis{kFixedBasis};
  int sensor{0};
  double omega{0.0};      // the rate the statistics were built with (tau terms: the correction)
  double g{kStandardGravity};
  int axis{-1};           // the spacing D_axis the sensor's position is on (-1: F0, the origin)
  double lever{0.0};      // position = lever * D_axis * e_axis (F_j: 1, V_j's centre: 1/2)
  Vec3 e{Vec3::Zero()};   // V: vibration axis
  double n{0.0};          // V: nominal amplitude (m)
  double wv{0.0};         // V: nominal angular frequency (rad/s)
  Vec3 perp{Vec3::Zero()};  // per channel: y^T y / sigma^2 - |c|^2 (the part no model explains)
  std::size_t samples{0};
  std::size_t segment{0};
};

template <typename T>
using V3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using M3 = Eigen::Matrix<T, 3, 3>;

/// Whitened residuals (3 * kMaxBasis, channel-major) of one block. `rate` is the segment's
/// rate; the statistics were built at d.omega, and gravity's first-order change with the rate
/// difference lands on the tau cos / tau sin basis (docs/calibration.md, "Table rates").
template <typename T>
void block_residual(const BlockData& d, const M3<T>& S, const T* b, const T* q, const T* o,
                    const T* theta, const T& rate, const T* spacing, const T& tilt, const T& k,
                    T* res) {
  Eigen::Quaternion<T> qq(q[3], q[0], q[1], q[2]);
  qq.normalize();
  const M3<T> R = qq.toRotationMatrix();  // table <- cluster
  const M3<T> SRt = S * R.transpose();
  const V3<T> w(T(0.0), T(0.0), rate);
  const T delta = rate - T(d.omega);
  V3<T> r0 = V3<T>::Zero();
  if (d.axis >= 0) r0[d.axis] = T(d.lever) * spacing[d.axis];
  const V3<T> pos = V3<T>(o[0], o[1], o[2]) + R * r0;
  const V3<T> cen = w.cross(w.cross(pos));
  const T gs = T(d.g) * sin(tilt);
  const V3<T> gz(T(0.0), T(0.0), T(d.g) * cos(tilt));
  const T c0 = cos(theta[0]);
  const T s0 = sin(theta[0]);
  Eigen::Matrix<T, kMaxBasis, 3> beta;
  beta.setZero();
  beta.row(0) = (SRt * (cen - gz) + V3<T>(b[0], b[1], b[2])).transpose();
  const V3<T> g1 = SRt * V3<T>(gs * c0, -gs * s0, T(0.0));   // on cos(omega tau)
  const V3<T> g2 = SRt * V3<T>(-gs * s0, -gs * c0, T(0.0));  // on sin(omega tau)
  beta.row(1) = g1.transpose();
  beta.row(2) = g2.transpose();
  beta.row(3) = (delta * g2).transpose();   // on tau cos: d/d(omega) of the rows above
  beta.row(4) = (-delta * g1).transpose();  // on tau sin
  if (d.basis == kMaxBasis) {
    const V3<T> e_t = R * d.e.cast<T>();
    const T kn = k * T(d.n);
    beta.row(5) = (SRt * (T(2.0 * d.wv) * kn * w.cross(e_t))).transpose();
    beta.row(6) = (SRt * (kn * w.cross(w.cross(e_t))) - S * d.e.cast<T>() * (kn * T(d.wv * d.wv)))
                      .transpose();
  }
  for (int ch = 0; ch < 3; ++ch) {
    for (int r = 0; r < kMaxBasis; ++r) {
      T acc = T(-d.c(r, ch));
      for (int j = 0; j < d.basis; ++j) acc += T(d.a(r, j)) * beta(j, ch);
      res[ch * kMaxBasis + r] = acc;
    }
  }
}

template <typename T>
M3<T> full_s(const T* p) {
  M3<T> S;
  S << p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8];
  return S;
}

constexpr int kResiduals = 3 * kMaxBasis;

struct FixedCost {
  const BlockData* d;
  template <typename T>
  bool operator()(const T* s, const T* b, const T* q, const T* o, const T* th, const T* w,
                  const T* sp, const T* tilt, T* r) const {
    block_residual(*d, full_s(s), b, q, o, th, w[0], sp, tilt[0], T(1.0), r);
    return true;
  }
};
struct VibratingCost {
  const BlockData* d;
  template <typename T>
  bool operator()(const T* s, const T* b, const T* q, const T* o, const T* th, const T* w,
                  const T* sp, const T* tilt, const T* k, T* r) const {
    block_residual(*d, full_s(s), b, q, o, th, w[0], sp, tilt[0], k[0], r);
    return true;
  }
};
/// The encoder's mean rate over a segment, a measurement of the segment's rate.
struct EncoderRateCost {
  double value;
  double sigma;
  template <typename T>
  bool operator()(const T* w, T* r) const {
    r[0] = (w[0] - T(value)) / T(sigma);
    return true;
  }
};

/// Plain double evaluation of a block's squared residual norm (initialisation grid).
inline double block_cost(const BlockData& d, const Mat3& S, const double* b, const double* q,
                         const double* o, const double* spacing, double tilt, double theta,
                         double k) {
  double r[kResiduals];
  block_residual(d, S, b, q, o, &theta, d.omega, spacing, tilt, k, r);
  double s = 0.0;
  for (const double x : r) s += x * x;
  return s;
}

}  // namespace gyroless::calibration::fit
