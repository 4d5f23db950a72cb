// The Cramer-Rao bound of (w, alpha) and the exact sensor model it is computed from
// (equations.md s.12), independently of the reduced algebra the estimators use, so the two
// check each other. The fault tests (fdir_tests.cpp) use the same model and Jacobian.
#include "internal.hpp"

#include <Eigen/Cholesky>

namespace gyroless {

Vec3 detail::exact_model(const SensorKinematics& k, std::size_t i, const Vec3& f0,
                         const Vec3& alpha, const Vec3& w) noexcept {
  const Vec3& r = k.r[i];
  return f0 + alpha.cross(r) + w.cross(w.cross(r)) + 2.0 * w.cross(k.v[i]) + k.a_rel[i];
}

Eigen::Matrix<double, 3, 9> detail::exact_jacobian(const SensorKinematics& k, std::size_t i,
                                                   const Vec3& w) noexcept {
  const Vec3& r = k.r[i];
  Eigen::Matrix<double, 3, 9> h;
  h.leftCols<3>().setIdentity();
  h.middleCols<3>(3) = -skew(r);
  h.rightCols<3>() = w.dot(r) * Mat3::Identity() + w * r.transpose() - 2.0 * r * w.transpose() -
                     2.0 * skew(k.v[i]);
  return h;
}

Mat3 detail::embedded_inverse(const Mat3& c, std::uint32_t out) noexcept {
  if (out == 0) return c.inverse();
  Mat3 sub = c;
  for (int a = 0; a < 3; ++a)
    if (out & (1u << a)) {
      sub.row(a).setZero();
      sub.col(a).setZero();
      sub(a, a) = 1.0;
    }
  Mat3 w = sub.inverse();
  for (int a = 0; a < 3; ++a)
    if (out & (1u << a)) w(a, a) = 0.0;
  return w;
}

namespace {

using detail::Mat9;

/// (w, alpha) covariance from a 9x9 information of (f0, alpha, w): f0 is marginalised by its
/// Schur complement, then the 2x2-block information of (alpha, w) is inverted blockwise with
/// closed-form 3x3 inverses.
Mat6 rate_covariance(const Mat9& n) noexcept {
  const Mat3 ff_inv = n.topLeftCorner<3, 3>().inverse();
  const Eigen::Matrix<double, 3, 6> x = ff_inv.lazyProduct(n.topRightCorner<3, 6>());
  Mat6 info = n.bottomRightCorner<6, 6>();  // (alpha, w)
  info.noalias() -= n.topRightCorner<3, 6>().transpose().lazyProduct(x);
  const Mat3 aa_inv = info.topLeftCorner<3, 3>().inverse();
  const Mat3 aw = info.topRightCorner<3, 3>();
  const Mat3 cov_ww = (info.bottomRightCorner<3, 3>() - aw.transpose() * aa_inv * aw).inverse();
  const Mat3 cov_aw = -aa_inv * aw * cov_ww;
  Mat6 out;
  out.topLeftCorner<3, 3>() = cov_ww;
  out.topRightCorner<3, 3>() = cov_aw.transpose();
  out.bottomLeftCorner<3, 3>() = cov_aw;
  out.bottomRightCorner<3, 3>() = aa_inv - cov_aw * aw.transpose() * aa_inv;
  return out;
}

}  // namespace

Mat6 cramer_rao_bound(const ClusterGeometry& g, const Vec3& phase, const Vec3& f0, const Vec3& w,
                      const Vec3& alpha, const SensorUncertainty& u, bool error_aware,
                      std::uint32_t excluded_channels) noexcept {
  const SensorKinematics k = sensor_kinematics(g, phase);
  Mat9 n = Mat9::Zero();
  for (std::size_t i = 0; i < kSensors; ++i) {
    const Mat3 cov = error_aware ? u.covariance(detail::exact_model(k, i, f0, alpha, w))
                                 : Mat3(Mat3::Identity() * u.white_variance());
    const Eigen::Matrix<double, 3, 9> h = detail::exact_jacobian(k, i, w);
    const std::uint32_t axes = (excluded_channels >> (3 * i)) & 7u;
    if (axes == 7u) continue;
    const Mat3 weight = detail::embedded_inverse(cov, axes);
    n.noalias() += (h.transpose() * weight).lazyProduct(h);
  }
  return rate_covariance(n);
}

}  // namespace gyroless
