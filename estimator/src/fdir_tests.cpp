#include "fdir_tests.hpp"

#include <Eigen/Cholesky>

namespace gyroless::detail {
namespace {

/// x^T m^-1 x for a symmetric positive-definite 3x3 m (0 when it is not).
double quadratic(const Mat3& m, const Vec3& x) noexcept {
  const Eigen::LLT<Mat3> llt(m);
  if (llt.info() != Eigen::Success) return 0.0;
  return x.dot(llt.solve(x));
}

}  // namespace

SensorTests sensor_tests(const ClusterGeometry& g, const ClusterSample& s,
                         const SensorUncertainty& u, bool error_aware, std::uint32_t excluded,
                         const Vec9& theta) noexcept {
  SensorTests out;
  const SensorKinematics k = sensor_kinematics(g, s.phase_rad);
  const Vec3 f0 = theta.head<3>(), alpha = theta.segment<3>(3), w = theta.tail<3>();
  std::array<Vec3, kSensors> r;
  std::array<Mat3, kSensors> c, wt;
  std::array<Eigen::Matrix<double, 3, 9>, kSensors> jac;
  Mat9 n = Mat9::Zero();
  for (int i = 0; i < kSensors; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const Vec3 h = exact_model(k, ui, f0, alpha, w);
    r[ui] = sensor_of(s.y, i) - h;
    c[ui] = error_aware ? u.covariance(h) : Mat3(Mat3::Identity() * u.white_variance());
    jac[ui] = exact_jacobian(k, ui, w);
    const std::uint32_t axes = (excluded >> (3 * i)) & 7u;
    wt[ui] = axes == 7u ? Mat3::Zero() : embedded_inverse(c[ui], axes);
    if (axes != 7u) n.noalias() += (jac[ui].transpose() * wt[ui]).lazyProduct(jac[ui]);
  }
  const Eigen::LDLT<Mat9> ldlt(n);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 1e-12 * n.diagonal().maxCoeff()).all()) {
    return out;
  }
  const Mat9 p = ldlt.solve(Mat9::Identity());
  for (int i = 0; i < kSensors; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const Mat3 q = jac[ui] * p * jac[ui].transpose();
    const std::uint32_t axes = (excluded >> (3 * i)) & 7u;
    if (axes == 0) {
      const Mat3 sdel = c[ui] - q;
      out.triad[ui] = quadratic(sdel, r[ui]);
      const Vec3 wr = wt[ui] * r[ui];
      const Mat3 wsw = wt[ui] * sdel * wt[ui];
      for (int a = 0; a < 3; ++a)
        out.axis[ui][a] = wsw(a, a) > 0.0 ? wr[a] * wr[a] / wsw(a, a) : 0.0;
    } else {
      const Mat3 spred = c[ui] + q;
      if (axes == 7u) out.triad[ui] = quadratic(spred, r[ui]);
      double sum = 0.0;
      for (int a = 0; a < 3; ++a) {
        out.axis[ui][a] = r[ui][a] * r[ui][a] / spred(a, a);
        if (axes & (1u << a)) sum += out.axis[ui][a];
      }
      if (axes != 7u) out.triad[ui] = sum;
    }
  }
  out.ok = true;
  return out;
}

}  // namespace gyroless::detail
