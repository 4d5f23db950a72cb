// The calibration fit's parameters: which of them the plan lets move (layout_of), and where
// the fit starts (initial_values): the nominal sensors and the plan's mounts and angles, refined
// on a grid with the fixed sensors, or a previous pass's solution.
#include "fit_pass.hpp"

#include <Eigen/Geometry>

#include <cmath>

namespace gyroless::calibration::fit {

namespace {
/// Whether gravity has a part across the table axis that turns with the table (|sin tilt| of
/// at least 0.2): what fixes a rotating segment's rate, the tilt itself and, on the grid, a
/// mount's rotation and a segment's angle.
bool gravity_turns(double tilt_rad) noexcept { return std::abs(std::sin(tilt_rad)) >= 0.2; }
}  // namespace

Layout layout_of(const TestPlan& plan) {
  const std::size_t nm = plan.mounts.size();
  const std::size_t ns = plan.segments.size();
  Layout l;
  l.held.assign(ns, false);
  std::vector<bool> mount_seen(nm, false);
  // A rotating segment's rate is fitted where gravity turns in the cluster frame (tilted axis);
  // elsewhere it is held at the statistics' rate (the encoder's, else the plan's).
  l.fit_rate.assign(ns, false);
  for (std::size_t s = 0; s < ns; ++s) {
    const PlanSegment& ps = plan.segments[s];
    l.fit_rate[s] = !ps.is_static() && gravity_turns(ps.tilt_rad);
    if (!mount_seen[ps.mount]) {
      l.held[s] = true;
      mount_seen[ps.mount] = true;
    }
  }
  // The table axis' tilt: one parameter per planned tilt (a table has one axis, however often
  // the cluster is re-mounted), fitted where gravity has both an axial and a turning part.
  l.tilt_group.assign(ns, 0);
  for (std::size_t s = 0; s < ns; ++s) {
    const double t = plan.segments[s].tilt_rad;
    std::size_t g = 0;
    while (g < l.group_tilt.size() && l.group_tilt[g] != t) ++g;
    if (g == l.group_tilt.size()) l.group_tilt.push_back(t);
    l.tilt_group[s] = g;
  }
  l.fit_tilt.resize(l.group_tilt.size());
  for (std::size_t g = 0; g < l.group_tilt.size(); ++g) l.fit_tilt[g] = gravity_turns(l.group_tilt[g]);
  return l;
}

Params initial_values(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                      const std::vector<BlockData>& blocks, const Layout& layout, const Params* warm) {
  const ClusterGeometry& geo = plan.geometry;
  Params p;
  for (int i = 0; i < kSensors; ++i) {
    auto& s = p.s[static_cast<std::size_t>(i)];
    s.fill(0.0);
    s[0] = s[4] = s[8] = 1.0;
    p.b[static_cast<std::size_t>(i)].fill(0.0);
  }
  for (int j = 0; j < 3; ++j) p.spacing[static_cast<std::size_t>(j)] = geo.spacing_m[j];
  const std::size_t nm = plan.mounts.size();
  p.q.resize(nm);
  p.o.resize(nm);
  for (std::size_t m = 0; m < nm; ++m) {
    const Eigen::Quaterniond q(plan.mounts[m].table_from_cluster);
    p.q[m] = {q.x(), q.y(), q.z(), q.w()};
    const Vec3& o = plan.mounts[m].offset_m;
    p.o[m] = {o.x(), o.y(), o.z()};
  }
  const std::size_t ns = plan.segments.size();
  p.theta.assign(ns, 0.0);
  p.rate.assign(ns, 0.0);
  for (std::size_t s = 0; s < ns; ++s) {
    const PlanSegment& ps = plan.segments[s];
    if (data[s].encoder_angle_rad)
      p.theta[s] = *data[s].encoder_angle_rad;
    else if (ps.angle_rad)
      p.theta[s] = *ps.angle_rad;
    p.rate[s] = data[s].rate_radps;
  }
  p.tilt = layout.group_tilt;
  if (warm) {  // a later pass: the previous solution, the rates the statistics were rebuilt at
    p = *warm;
    for (std::size_t s = 0; s < ns; ++s) p.rate[s] = data[s].rate_radps;
  }
  // Grid initialisation with the nominal sensors (fixed sensors only): the mount rotation about
  // the table axis from its held segment, then every other segment's angle.
  const Mat3 I3 = Mat3::Identity();
  const double zero3[3] = {0.0, 0.0, 0.0};
  auto fixed_cost = [&](std::size_t s, const double* q, const double* o, double th) {
    double c = 0.0;
    for (int i = 0; i < 4; ++i)
      c += block_cost(blocks[s * kSensors + static_cast<std::size_t>(i)], I3, zero3, q, o,
                      p.spacing.data(), p.tilt[layout.tilt_group[s]], th, 1.0);
    return c;
  };
  constexpr int kGrid = 72;
  for (std::size_t m = 0; m < nm && !warm; ++m) {
    std::size_t hs = ns;
    for (std::size_t s = 0; s < ns; ++s)
      if (layout.held[s] && plan.segments[s].mount == m) hs = s;
    if (hs == ns || !gravity_turns(plan.segments[hs].tilt_rad)) continue;
    const Mat3 r_nom = plan.mounts[m].table_from_cluster;
    double best = HUGE_VAL;
    std::array<double, 4> best_q = p.q[m];
    for (int k = 0; k < kGrid; ++k) {
      const double psi = 2.0 * kPi * k / kGrid;
      const Eigen::Quaterniond q(Eigen::AngleAxisd(psi, Vec3::UnitZ()).toRotationMatrix() * r_nom);
      const std::array<double, 4> qa = {q.x(), q.y(), q.z(), q.w()};
      const double c = fixed_cost(hs, qa.data(), p.o[m].data(), p.theta[hs]);
      if (c < best) {
        best = c;
        best_q = qa;
      }
    }
    p.q[m] = best_q;
  }
  for (std::size_t s = 0; s < ns; ++s) {
    const PlanSegment& ps = plan.segments[s];
    if (warm || layout.held[s] || data[s].encoder_angle_rad || !gravity_turns(ps.tilt_rad))
      continue;
    double best = HUGE_VAL;
    double best_th = p.theta[s];
    for (int k = 0; k < kGrid; ++k) {
      const double th = 2.0 * kPi * k / kGrid;
      const double c = fixed_cost(s, p.q[ps.mount].data(), p.o[ps.mount].data(), th);
      if (c < best) {
        best = c;
        best_th = th;
      }
    }
    p.theta[s] = best_th;
  }
  return p;
}

}  // namespace gyroless::calibration::fit
