// The calibration fit's result: the fitted values with their 1-sigma from the covariance
// (scale factors, cross-axis and misalignment from each sensitivity matrix), the mounts, tilts
// and segments, and how far a fitted rate moved from the statistics' (docs/calibration.md).
#include "fit_pass.hpp"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>

namespace gyroless::calibration::fit {

void fill_results(const TestPlan& plan, const std::vector<SegmentStatistics>& data, const Layout& layout,
                  const Covariance& C, PassOutput& pass) {
  CalibrationResult& out = pass.result;
  const Params& p = pass.params;
  const std::size_t nm = plan.mounts.size();
  const std::size_t ns = plan.segments.size();
  Eigen::Index col = 0;
  for (int i = 0; i < kSensors; ++i) {
    SensorCalibration& sc = out.sensors[static_cast<std::size_t>(i)];
    const Mat3 S = s_matrix(p, i);
    sc.sensitivity = S;
    const Eigen::Matrix<double, 9, 9> cs = C.block(col, col, 9, 9);  // cov of S row-major
    col += 9;
    for (int a = 0; a < 9; ++a) sc.sensitivity_sigma(a / 3, a % 3) = std::sqrt(std::max(0.0, cs(a, a)));
    sc.bias_mps2 = Vec3(p.b[static_cast<std::size_t>(i)][0], p.b[static_cast<std::size_t>(i)][1], p.b[static_cast<std::size_t>(i)][2]);
    for (int a = 0; a < 3; ++a) sc.bias_sigma_mps2[a] = std::sqrt(std::max(0.0, C(col + a, col + a)));
    col += 3;
    auto idx = [](int r, int c) { return 3 * r + c; };
    auto var_comb = [&](int x, int y, double sy) {  // var((S_x + sy S_y) / 2)
      return 0.25 * (cs(x, x) + cs(y, y) + 2.0 * sy * cs(x, y));
    };
    const int pr[3][2] = {{0, 1}, {0, 2}, {1, 2}};
    for (int a = 0; a < 3; ++a) {
      sc.scale_factor[a] = S(a, a);
      sc.scale_factor_sigma[a] = sc.sensitivity_sigma(a, a);
      const int r = pr[a][0];
      const int c = pr[a][1];
      sc.cross_axis[a] = 0.5 * (S(r, c) + S(c, r));
      sc.cross_axis_sigma[a] = std::sqrt(std::max(0.0, var_comb(idx(r, c), idx(c, r), 1.0)));
    }
    const Vec3 mis = vee(S);
    sc.misalignment_rad = mis;
    // vee: x = (S21 - S12)/2, y = (S02 - S20)/2, z = (S10 - S01)/2
    const int vi[3][2] = {{idx(2, 1), idx(1, 2)}, {idx(0, 2), idx(2, 0)}, {idx(1, 0), idx(0, 1)}};
    for (int a = 0; a < 3; ++a)
      sc.misalignment_sigma_rad[a] = std::sqrt(std::max(0.0, var_comb(vi[a][0], vi[a][1], -1.0)));
  }
  for (int j = 0; j < 3; ++j) {
    out.vibration_factor[j] = p.k[static_cast<std::size_t>(j)];
    out.vibration_factor_sigma[j] = std::sqrt(std::max(0.0, C(col, col)));
    ++col;
  }
  out.spacing_m = Vec3(p.spacing[0], p.spacing[1], p.spacing[2]);
  for (int j = 0; j < 3; ++j) {
    out.spacing_sigma_m[j] = std::sqrt(std::max(0.0, C(col, col)));
    ++col;
  }
  for (std::size_t g = 0; g < layout.group_tilt.size(); ++g) {
    TiltFit t;
    t.planned_rad = layout.group_tilt[g];
    t.tilt_rad = p.tilt[g];
    t.fitted = layout.fit_tilt[g];
    if (layout.fit_tilt[g]) {
      t.sigma_rad = std::sqrt(std::max(0.0, C(col, col)));
      ++col;
    }
    out.tilts.push_back(t);
  }
  for (std::size_t m = 0; m < nm; ++m) {
    MountCalibration mc;
    mc.name = plan.mounts[m].name;
    mc.table_from_cluster = Eigen::Quaterniond(p.q[m][3], p.q[m][0], p.q[m][1], p.q[m][2]).normalized();
    for (int a = 0; a < 3; ++a) mc.rotation_sigma_rad[a] = std::sqrt(std::max(0.0, C(col + a, col + a)));
    col += 3;
    mc.offset_m = Vec3(p.o[m][0], p.o[m][1], p.o[m][2]);
    for (int a = 0; a < 2; ++a) mc.offset_sigma_m[a] = std::sqrt(std::max(0.0, C(col + a, col + a)));
    col += 2;
    out.mounts.push_back(mc);
  }
  std::array<Mat3, kSensors> s_inv;
  for (int i = 0; i < kSensors; ++i) s_inv[static_cast<std::size_t>(i)] = out.sensors[static_cast<std::size_t>(i)].sensitivity.inverse();
  for (std::size_t s = 0; s < ns; ++s) {
    SegmentFit f;
    f.angle_rad = p.theta[s];
    f.held = layout.held[s];
    if (!layout.held[s]) {
      f.angle_sigma_rad = std::sqrt(std::max(0.0, C(col, col)));
      ++col;
    }
    out.segments.push_back(f);
  }
  for (std::size_t s = 0; s < ns; ++s) {  // the rate columns follow every angle column
    SegmentFit& f = out.segments[s];
    f.planned_rate_radps = plan.segments[s].rate_radps;
    f.encoder_rate_radps = data[s].encoder_rate_radps;
    f.encoder_rate_sigma_radps = data[s].encoder_rate_sigma_radps;
    f.rate_radps = p.rate[s];
    f.rate_fitted = layout.fit_rate[s];
    if (layout.fit_rate[s]) {
      f.rate_sigma_radps = std::sqrt(std::max(0.0, C(col, col)));
      ++col;
      const double reach = std::abs(p.rate[s] - data[s].rate_radps) * data[s].half_length_s;
      if (reach > pass.reach) {
        pass.reach = reach;
        pass.reach_segment = s;
      }
    }
    f.samples = data[s].samples;
    if (plan.segments[s].is_static() && data[s].samples > 0 && data[s].rate_radps == 0.0) {
      double gsum = 0.0;
      for (int i = 0; i < 4; ++i) {
        const SensorStatistics& ss = data[s].sensors[static_cast<std::size_t>(i)];
        const Vec3 mean = ss.moment.row(0).transpose() / ss.gram(0, 0);
        gsum += (s_inv[static_cast<std::size_t>(i)] * (mean - out.sensors[static_cast<std::size_t>(i)].bias_mps2)).norm();
      }
      f.g_mps2 = gsum / 4.0;
    }
  }
}

}  // namespace gyroless::calibration::fit
