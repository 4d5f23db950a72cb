#include "gyroless/estimator/fusion.hpp"
#include "gyroless/estimator/estimator.hpp"
#include "test_support.hpp"
#include "../src/internal.hpp"

#include <Eigen/Eigenvalues>

#include <gtest/gtest.h>

namespace gyroless {
namespace {

EstimatorOptions white_options() {
  EstimatorOptions o;
  o.sensor.scale_sigma = 0.0;
  o.sensor.cross_axis_sigma = 0.0;
  return o;
}

TEST(Fusion, RotatedClustersReportBodyRates) {
  // Paper Figure 2: clusters in the original and in rotated orientations. Each cluster sees
  // w_c = R^T w_b; after to_body every cluster must agree with the body truth.
  const Vec3 w_b(94.0, 3.0, -2.0), alpha_b(-10.0, 200.0, 50.0);
  const std::array<Mat3, 3> rotations = {rotation_zyx(0, 0, 0),
                                         rotation_zyx(kPi / 4, 0, 0),
                                         rotation_zyx(0.3, -0.7, 2.0)};
  ClusterGeometry g;
  EstimatorOptions o = white_options();
  o.sensor.noise_mps2 = 1e-3;
  std::vector<Estimate> body;
  for (const Mat3& r : rotations) {
    Mount mount;
    mount.body_from_cluster = r;
    mount.position_m = Vec3(0.1, -0.02, 0.0);
    const ClusterSample s = test::exact_sample(g, 0.0, Vec3(0, 0, -9.8), r.transpose() * w_b,
                                               r.transpose() * alpha_b);
    body.push_back(to_body(estimate_ml(g, s, o, false, nullptr), mount));
    EXPECT_LT((body.back().w - w_b).norm(), 1e-8);
    EXPECT_LT((body.back().alpha - alpha_b).norm(), 1e-6);
  }
  Fuser fuser(3, {});
  const Estimate f = fuser.fuse(body, {}, 3);
  EXPECT_EQ(f.clusters, 3);
  EXPECT_EQ(f.quality, Quality::kGood);
  EXPECT_LT((f.w - w_b).norm(), 1e-8);
}

TEST(Fusion, InformationWeightingBeatsTheMeanForUnequalClusters) {
  // Two precise clusters and two noisy ones (e.g. far from the reference or worse parts):
  // information weighting follows the precise ones, the plain mean does not.
  const Vec3 w(50.0, -5.0, 8.0);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  Fuser info(4, {FusionMethod::kInformation, 35.9, 3});
  Fuser mean(4, {FusionMethod::kMean, 35.9, 3});
  double sq_info = 0, sq_mean = 0;
  const std::array<double, 4> sigma = {0.1, 0.1, 1.0, 1.0};
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    std::vector<Estimate> est(4);
    for (std::size_t k = 0; k < 4; ++k) {
      est[k].w = w + sigma[k] * Vec3(n01(rng), n01(rng), n01(rng));
      est[k].cov = Mat6::Identity() * sigma[k] * sigma[k];
      est[k].quality = Quality::kGood;
    }
    sq_info += (info.fuse(est, {}, 4).w - w).squaredNorm();
    sq_mean += (mean.fuse(est, {}, 4).w - w).squaredNorm();
  }
  // Theory: info sigma^2 = 1/(2/0.01 + 2/1) = 4.95e-3; mean sigma^2 = (0.02 + 2)/16 = 0.126.
  EXPECT_NEAR(sq_info / (3 * n), 4.95e-3, 4.95e-3 * 0.1);
  EXPECT_NEAR(sq_mean / (3 * n), 0.12625, 0.12625 * 0.1);
}

TEST(Fusion, RejectsAClusterThatDisagreesBeyondItsCovariance) {
  ClusterGeometry g;
  const EstimatorOptions o = white_options();
  const Vec3 f0(0, 0, -9.8), w(94, 3, -2), alpha(0, 100, 0);
  std::mt19937_64 rng(11);
  Fuser fuser(8, {});
  int false_rejections = 0;
  const int trials = 300;
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<Estimate> est;
    for (int k = 0; k < 8; ++k) {
      ClusterSample s = test::exact_sample(g, trial / 2000.0, f0, w, alpha);
      test::add_white_noise(s.y, rng, o.sensor.noise_mps2);
      if (k == 5) s.y[channel_index(6, 1)] += 60.0;  // V3 y stuck 6 g high: corrupts p
      est.push_back(estimate_ml(g, s, o, false, nullptr));
    }
    std::array<bool, 8> rejected{};
    const Estimate f = fuser.fuse(est, rejected, 8);
    EXPECT_TRUE(rejected[5]) << "trial " << trial;
    EXPECT_TRUE(f.flags & kFlagOutlierRejected);
    EXPECT_TRUE(f.flags & kFlagDegraded);
    for (int k = 0; k < 8; ++k)
      if (k != 5 && rejected[static_cast<std::size_t>(k)]) ++false_rejections;
    EXPECT_LT(std::abs(f.w.x() - w.x()), 5.0 * f.w_sigma().x());
  }
  // Threshold 35.9 on chi^2(6): false-alarm probability 3e-6 per test; 7*300 good tests.
  EXPECT_LE(false_rejections, 1);
}

TEST(Fusion, AlignsSignAmbiguousClustersAndKeepsTheFlag) {
  Estimate a, b;
  a.w = Vec3(10, 1, 0);
  b.w = Vec3(-10, -1, 0);  // the same rate with the other arbitrary sign
  for (Estimate* e : {&a, &b}) {
    e->cov = Mat6::Identity();
    e->flags = kFlagSignAmbiguous;
    e->quality = Quality::kDegraded;
  }
  Fuser fuser(2, {FusionMethod::kMean, 35.9, 3});
  const std::array<Estimate, 2> est = {a, b};
  const Estimate f = fuser.fuse(est, {}, 2);
  EXPECT_LT((f.w - a.w).norm(), 1e-12);
  EXPECT_TRUE(f.flags & kFlagSignAmbiguous);
  EXPECT_EQ(f.quality, Quality::kDegraded);
}

// The fusion's batched blockwise inverse against the definition, on covariances shaped like
// the estimators' (rate sigmas ~0.1 rad/s, acceleration sigmas ~10 rad/s^2, correlated), with
// condition numbers up to ~1e8. A backward-stable inverse leaves |X M - I| ~ kappa(M) eps.
TEST(Fusion, BatchedCovarianceInverseIsAnInverse) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::array<Mat6, 9> m;
  for (std::size_t k = 0; k < m.size(); ++k) {
    Mat6 a;
    for (Eigen::Index i = 0; i < 36; ++i) a(i) = n01(rng);
    Vec6 scale;
    scale << 0.1, 0.1, 0.1, 10.0, 10.0, 10.0;
    scale *= std::pow(10.0, static_cast<double>(k % 3));
    const Mat6 corr = a * a.transpose() + (k < 6 ? 1e-6 : 1.0) * Mat6::Identity();
    m[k] = scale.asDiagonal() * corr * scale.asDiagonal();
  }
  std::array<Mat6, 9> inv;
  // Eight in two batches of four, the ninth alone (the fuser's tail).
  for (std::size_t start = 0; start < 8; start += 4) {
    const Mat6* in[4];
    Mat6* out[4];
    for (std::size_t l = 0; l < 4; ++l) {
      in[l] = &m[start + l];
      out[l] = &inv[start + l];
    }
    detail::inverse_spd6_batch<4>(in, out);
  }
  inv[8] = detail::inverse_spd6(m[8]);
  for (std::size_t k = 0; k < m.size(); ++k) {
    const Eigen::SelfAdjointEigenSolver<Mat6> eig(m[k]);
    const double kappa = eig.eigenvalues().maxCoeff() / eig.eigenvalues().minCoeff();
    const Mat6 d = inv[k] * m[k] - Mat6::Identity();
    EXPECT_LT(d.cwiseAbs().maxCoeff(), 100.0 * kappa * 2.2e-16) << "matrix " << k << ", kappa " << kappa;
    EXPECT_EQ(inv[k], inv[k].transpose()) << "matrix " << k;
  }
}

TEST(Fusion, NoUsableClusterGivesAnInvalidEstimate) {
  Fuser fuser(2, {});
  std::array<Estimate, 2> est{};  // default: invalid
  std::array<bool, 2> rejected{};
  est[1].flags = kFlagWarmingUp;
  const Estimate f = fuser.fuse(est, rejected, 2);
  EXPECT_EQ(f.quality, Quality::kInvalid);
  EXPECT_TRUE(f.flags & kFlagWarmingUp) << "the clusters' reasons reach the output";
  EXPECT_TRUE(rejected[0] && rejected[1]);
}

TEST(Fusion, TheStaticPartIsFusedWithTheWeightsOfTheEstimates) {
  // Each cluster's static errors are its own (independent between clusters), so the fused
  // static part is sum_k T_k S_k T_k^T with the fusion's weight T_k of cluster k: with two
  // equal covariances T_k = 1/2, for the mean and for information fusion alike, and with
  // covariances C and 3 C, T = 3/4 and 1/4. to_body rotates it as it rotates the covariance.
  Estimate a, b;
  a.quality = b.quality = Quality::kGood;
  a.w = b.w = Vec3(94.0, 1.0, -1.0);
  Mat6 c = Mat6::Identity();
  c(0, 3) = c(3, 0) = 0.3;
  Mat6 s1 = 0.5 * c, s2 = Mat6::Zero();
  s2(1, 1) = 0.7;
  a.cov = b.cov = c;
  a.cov_static = s1;
  b.cov_static = s2;
  for (const FusionMethod m : {FusionMethod::kMean, FusionMethod::kInformation}) {
    FusionOptions fo;
    fo.method = m;
    Fuser fuser(2, fo);
    const std::array<Estimate, 2> in{a, b};
    const Estimate f = fuser.fuse(in, {}, 2);
    EXPECT_LT((f.cov_static - 0.25 * (s1 + s2)).norm(), 1e-12) << static_cast<int>(m);
  }
  b.cov = 3.0 * c;
  Fuser fuser(2, FusionOptions{});
  const std::array<Estimate, 2> in{a, b};
  const Estimate f = fuser.fuse(in, {}, 2);
  EXPECT_LT((f.cov_static - (0.5625 * s1 + 0.0625 * s2)).norm(), 1e-12);
  Mount mount;
  mount.body_from_cluster = rotation_zyx(0.3, -0.7, 2.0);
  Mat6 rr = Mat6::Zero();
  rr.topLeftCorner<3, 3>() = rr.bottomRightCorner<3, 3>() = mount.body_from_cluster;
  EXPECT_LT((to_body(a, mount).cov_static - rr * s1 * rr.transpose()).norm(), 1e-12);
}

}  // namespace
}  // namespace gyroless
