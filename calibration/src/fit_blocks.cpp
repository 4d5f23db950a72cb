// The calibration fit's blocks: each (segment, sensor)'s sufficient statistics, whitened by
// the channels' noise and reduced to the rows of its basis that carry information
// (docs/calibration.md, "Sufficient statistics").
#include "fit_pass.hpp"

#include <spdlog/fmt/fmt.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>

namespace gyroless::calibration::fit {

std::vector<BlockData> whitened_blocks(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                                       double sigma) {
  const ClusterGeometry& geo = plan.geometry;
  std::vector<BlockData> blocks;
  blocks.reserve(data.size() * kSensors);
  for (const SegmentStatistics& st : data) {
    if (st.samples < 10)
      fail(CalibrationError::Kind::kData,
           fmt::format("{} has {} samples: too few to fit", plan.describe_segment(st.segment),
                       st.samples));
    for (int i = 0; i < kSensors; ++i) {
      const SensorStatistics& ss = st.sensors[static_cast<std::size_t>(i)];
      BlockData d;
      d.sensor = i;
      d.segment = st.segment;
      d.samples = st.samples;
      d.basis = ss.basis;
      d.omega = st.rate_radps;
      d.g = plan.local_g_mps2;
      if (i >= 1 && i <= 3) {
        d.axis = i - 1;
        d.lever = 1.0;
      }
      if (i >= 4) {
        const int j = i - 4;
        d.e = Vec3::Unit(j);
        d.axis = j;
        d.lever = 0.5;
        d.n = geo.amplitude_m[j];
        d.wv = 2.0 * kPi * geo.frequency_hz[j];
      }
      const int k = ss.basis;
      Eigen::MatrixXd gram = ss.gram.topLeftCorner(k, k);
      Eigen::MatrixXd moment = ss.moment.topRows(k);
      if (k == kMaxBasis && st.samples > 0) {
        // Phase-locked sampling (sin theta_j ~ 0): the sin basis carries only the phase
        // quantisation. Below 5 % of the noise it is dropped, so it cannot pose as information
        // on k_j (docs/calibration.md, "Sufficient statistics").
        const double rms_sin = std::sqrt(std::max(0.0, gram(6, 6)) / static_cast<double>(st.samples));
        if (d.n * d.wv * d.wv * rms_sin < 0.05 * sigma) {
          gram.row(6).setZero();
          gram.col(6).setZero();
          moment.row(6).setZero();
        }
      }
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(gram);
      const Eigen::VectorXd lam = eig.eigenvalues();
      const double lmax = lam[k - 1];  // the eigenvalues come in increasing order
      int row = 0;
      d.perp = ss.sum_sq / (sigma * sigma);
      for (int j = k - 1; j >= 0; --j) {
        if (!(lam[j] > 1e-9 * lmax) || lmax <= 0.0) continue;
        const Eigen::VectorXd v = eig.eigenvectors().col(j);
        const double sl = std::sqrt(lam[j]);
        d.a.row(row).head(k) = (sl / sigma) * v.transpose();
        const Eigen::RowVector3d cm = v.transpose() * moment / (sl * sigma);
        d.c.row(row) = cm;
        d.perp -= cm.transpose().cwiseAbs2();
        ++row;
      }
      d.rank = row;
      blocks.push_back(d);
    }
  }
  return blocks;
}

}  // namespace gyroless::calibration::fit
