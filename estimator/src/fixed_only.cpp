// Fixed sensors only (Costello & Jitpraphai; equations.md s.5-6): the rate up to its global sign.
//
// Start: M = [alpha]x + [w]x^2 from the four fixed sensors. alpha = vee(M). The symmetric part
// gives P = M_s - tr(M_s)/2 I = w w^T, so w = +-sqrt(lambda_max) u_max: the magnitude and
// direction of the rate, but never its global sign (w and -w give identical fixed readings).
// The eigenvector form replaces the paper's eqs 32-34, whose radicands are differences of O(p^2)
// numbers (equations.md s.6: 1.96 vs 0.10 rad/s RMS on r for the rocket).
//
// That start is not efficient (1.1-1.4x the Cramer-Rao bound of the four fixed sensors): every
// entry of M shares F0's noise, which the eigenvector fit of M_s ignores, and alpha = vee(M)
// ignores alpha's correlation with the symmetric residual. The estimate is therefore the
// maximum-likelihood fit of (f0, alpha, w) to the 12 fixed channels, by the same reduced Newton
// solver as ML/GLS (ml.cpp) with the vibrating sensors left out and the start above: on the
// bound within its sampling error (docs/estimators.md, "fixed-only"). Below the resolution of
// the symmetric part (|w|^2 under the standard deviation of M) the likelihood is flat in w and
// the start is returned, flagged ill-conditioned.
#include "internal.hpp"

#include <Eigen/Eigenvalues>

namespace gyroless {

using detail::vec_index;

namespace {

/// d w / d vec(M) at the rate w (3 x 9), from P = w w^T:
///   dw = (dP w - w (w^T dP w) / (2 |w|^2)) / |w|^2,  dP = sym(dM) - tr(dM)/2 I.
Eigen::Matrix<double, 3, 9> rate_jacobian(const Vec3& w) noexcept {
  Eigen::Matrix<double, 3, 9> j;
  const double w2 = w.squaredNorm();
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) {
      Mat3 dm = Mat3::Zero();
      dm(r, c) = 1.0;
      const Mat3 dp = 0.5 * (dm + dm.transpose()) - 0.5 * dm.trace() * Mat3::Identity();
      const Vec3 dpw = dp * w;
      j.col(vec_index(r, c)) = (dpw - w * (w.dot(dpw) / (2.0 * w2))) / w2;
    }
  return j;
}

Eigen::Matrix<double, 3, 9> alpha_jacobian() noexcept {
  Eigen::Matrix<double, 3, 9> j = Eigen::Matrix<double, 3, 9>::Zero();
  j(0, vec_index(2, 1)) = 0.5;
  j(0, vec_index(1, 2)) = -0.5;
  j(1, vec_index(0, 2)) = 0.5;
  j(1, vec_index(2, 0)) = -0.5;
  j(2, vec_index(1, 0)) = 0.5;
  j(2, vec_index(0, 1)) = -0.5;
  return j;
}

}  // namespace

namespace {

/// The closed-form start (eigenvector of P, alpha = vee(M)) with its linearised covariance.
Estimate eigenvector_solution(const ClusterGeometry& g, const ClusterSample& s,
                              const EstimatorOptions& o, const Vec3* hint) noexcept {
  const Mat3 m = detail::fixed_sensor_matrix(g, s.y);
  const Mat3 ms = 0.5 * (m + m.transpose());
  const Mat3 p = ms - 0.5 * ms.trace() * Mat3::Identity();

  Eigen::SelfAdjointEigenSolver<Mat3> eig;
  eig.computeDirect(p);
  const double lambda = eig.eigenvalues()[2];

  Estimate e;
  e.t = s.t;
  e.alpha = vee(m);
  std::uint32_t flags = 0;
  if (lambda > 0.0) {
    e.w = std::sqrt(lambda) * eig.eigenvectors().col(2);
  } else {
    e.w.setZero();  // the noise made P negative: |w| is below what the data resolve
  }

  const Eigen::Matrix<double, 9, kChannels> km = detail::fixed_sensor_matrix_map(g);
  Eigen::Matrix<double, 6, 9> jac;
  jac.bottomRows<3>() = alpha_jacobian();
  const double w2 = e.w.squaredNorm();
  // Linearisation of sqrt(lambda) u breaks down as |w| -> 0: report the rate as unresolved
  // when it is below the resolution of the symmetric part.
  const Eigen::Matrix<double, 9, 9> cov_m = detail::propagate<9>(km, s.y, o.sensor);
  const double resolution = std::sqrt(cov_m.diagonal().maxCoeff());
  if (w2 > resolution) {
    jac.topRows<3>() = rate_jacobian(e.w);
    e.cov = jac * cov_m * jac.transpose();
  } else {
    jac.topRows<3>().setZero();
    e.cov = jac * cov_m * jac.transpose();
    e.cov.topLeftCorner<3, 3>() = Mat3::Identity() * resolution;  // |w|^2 <~ resolution
    flags |= kFlagIllConditioned;
  }
  flags |= detail::resolve_ambiguous_sign(e.w, hint, false);
  e.flags = flags;
  e.quality = detail::quality_from_flags(flags);
  return e;
}

constexpr std::uint32_t kFixedChannels = detail::sensor_channels(0) | detail::sensor_channels(1) |
                                         detail::sensor_channels(2) | detail::sensor_channels(3);

}  // namespace

Estimate estimate_fixed_only(const ClusterGeometry& g, const ClusterSample& s,
                             const EstimatorOptions& o, const Vec3* hint) noexcept {
  if (!detail::plausible(s)) return detail::invalid_estimate(s.t, kFlagInvalidInput);
  // All four fixed sensors are needed (excluded channels: status bits); the vibrating ones are
  // not used, so their exclusion changes nothing.
  if ((s.excluded_channels & kFixedChannels) != 0) {
    return detail::invalid_estimate(s.t, kFlagNoRate | kFlagSensorIsolated);
  }
  const Estimate start = eigenvector_solution(g, s, o, hint);
  if ((start.flags & kFlagIllConditioned) != 0) return start;

  // ML (with the error-aware weights of o.sensor, as the start's covariance) on the fixed
  // channels alone: the vibrating sensors are left out by design, not as a fault.
  detail::MlRequest req;
  req.excluded = detail::kAllChannels & ~kFixedChannels;
  req.start = &start.w;
  req.static_part = false;  // fixed-only reports no static part (docs/estimators.md §7)
  ClusterSample fixed = s;
  fixed.excluded_channels = 0;
  Estimate e = detail::estimate_ml_masked(g, fixed, o, true, req, nullptr, nullptr);
  if (!e.usable() || (e.flags & kFlagNotConverged) != 0) return start;
  e.excluded_channels = 0;
  std::uint32_t flags =
      e.flags & ~(kFlagSensorIsolated | kFlagSignAmbiguous | kFlagSignFromHint | kFlagIllConditioned);
  // The likelihood is even in w: the sign is chosen exactly as the start's was. Flipping w
  // flips its correlation with alpha.
  const Vec3 before = e.w;
  flags |= detail::resolve_ambiguous_sign(e.w, hint, false);
  if (e.w.dot(before) < 0.0) {
    e.cov.topRightCorner<3, 3>() *= -1.0;
    e.cov.bottomLeftCorner<3, 3>() *= -1.0;
  }
  e.flags = flags;
  e.quality = detail::quality_from_flags(flags);
  return e;
}

}  // namespace gyroless
