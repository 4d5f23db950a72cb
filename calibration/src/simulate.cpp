#include "gyroless/calibration/simulate.hpp"

#include "gyroless/can/candump.hpp"
#include "gyroless/can/sample.hpp"
#include "gyroless/sim/cluster_layout.hpp"
#include "gyroless/sim/random.hpp"
#include "gyroless/sim/spin_table.hpp"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace gyroless::calibration {
namespace {

constexpr std::uint64_t kTableDomain = 3;  // seed path {3, trial, cluster, what}
constexpr std::uint64_t kTagNoise = 1;
constexpr std::uint64_t kTagAngle = 2;
constexpr std::uint64_t kTagMount = 3;
constexpr std::uint64_t kTagVibration = 4;

Mat3 small_rotation(sim::Rng& rng, double sigma) {
  const Vec3 v(sigma * rng.normal(), sigma * rng.normal(), sigma * rng.normal());
  const double a = v.norm();
  return a > 0.0 ? Mat3(Eigen::AngleAxisd(a, v / a).toRotationMatrix()) : Mat3::Identity();
}

}  // namespace

TableTruth draw_table_truth(const TestPlan& plan, const sim::ErrorModel& model,
                            std::uint64_t seed, std::uint64_t trial, const TruthOptions& o) {
  TableTruth t;
  t.cluster_id = plan.cluster_id;
  sim::SimCluster cluster;
  cluster.id = plan.cluster_id;
  cluster.geometry = plan.geometry;
  const sim::ClusterErrorTruth e = sim::draw_cluster_errors(model, cluster, seed, trial);
  for (std::size_t i = 0; i < kSensors; ++i) {
    t.sensitivity[i] = e.sensors[i].scale;
    t.bias_mps2[i] = e.sensors[i].bias;
  }
  if (const double a = o.f0_misalignment_rad.norm(); a > 0.0)
    t.sensitivity[0] = t.sensitivity[0] *
                       Mat3(Eigen::AngleAxisd(a, o.f0_misalignment_rad / a).toRotationMatrix());
  if (!o.spacing_error_m.isZero()) t.spacing_m = plan.geometry.spacing_m + o.spacing_error_m;
  t.noise_mps2 = model.enabled.on(sim::ErrorSource::kNoise) ? model.noise_mps2 : 1e-9;
  sim::Rng rng(sim::derive_seed(seed, {kTableDomain, trial, plan.cluster_id, kTagMount}));
  for (const PlanMount& m : plan.mounts) {
    t.mount_rotation.push_back(m.table_from_cluster * small_rotation(rng, o.mount_sigma_rad));
    Vec3 off = m.offset_m;
    off.x() += o.offset_sigma_m * rng.normal();
    off.y() += o.offset_sigma_m * rng.normal();
    t.mount_offset_m.push_back(off);
  }
  sim::Rng vr(sim::derive_seed(seed, {kTableDomain, trial, plan.cluster_id, kTagVibration}));
  for (int j = 0; j < 3; ++j) t.vibration_factor[j] = 1.0 + o.vibration_sigma * vr.normal();
  return t;
}

void simulate_table(const TestPlan& plan, const TableTruth& truth, const TableSimOptions& o,
                    const std::function<void(const SimulatedSample&)>& sink) {
  if (plan.segments.empty()) return;
  std::vector<std::size_t> order(plan.segments.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return plan.segments[a].start_s < plan.segments[b].start_s;
  });
  const double lsb = plan.adc.range_v / std::ldexp(1.0, plan.adc.bits) /
                     (plan.adc.sensitivity_v_per_g / kStandardGravity);
  const double lo = -std::ldexp(1.0, plan.adc.bits - 1);
  const double hi = std::ldexp(1.0, plan.adc.bits - 1) - 1.0;
  ClusterGeometry true_geo = plan.geometry;
  true_geo.amplitude_m = plan.geometry.amplitude_m.cwiseProduct(truth.vibration_factor);
  if (truth.spacing_m) true_geo.spacing_m = *truth.spacing_m;
  sim::Rng noise(sim::derive_seed(o.seed, {kTableDomain, o.trial, plan.cluster_id, kTagNoise}));
  sim::Rng angles(sim::derive_seed(o.seed, {kTableDomain, o.trial, plan.cluster_id, kTagAngle}));

  std::size_t k = 0;
  double prev_end = 0.0;
  double prev_rate = 0.0;
  SimulatedSample out;
  for (const std::size_t s : order) {
    const PlanSegment& ps = plan.segments[s];
    const double rate = ps.rate_radps * (1.0 + o.rate_error);
    const double gap = ps.start_s - prev_end;
    sim::SpinTableConfig cfg;
    cfg.profile.clear();
    // The ramp ends a little before the segment starts (the table settles), so no sample of
    // the segment sees the ramp's angular acceleration.
    const double settle = std::min(0.05, 0.25 * gap);
    if (gap > 0.0) cfg.profile.push_back({gap - settle, rate});
    cfg.profile.push_back({ps.end_s - ps.start_s + settle, rate});
    cfg.initial_rate_radps = gap > 0.0 ? prev_rate : rate;
    const double theta_start =
        ps.is_static() ? ps.angle_rad.value_or(0.0) : 2.0 * kPi * angles.uniform();
    cfg.initial_angle_rad = theta_start - 0.5 * (cfg.initial_rate_radps + rate) * std::max(gap - settle, 0.0) -
                            rate * settle;
    cfg.axis_tilt_rad = ps.tilt_rad;
    cfg.table_from_body = truth.mount_rotation[ps.mount];
    cfg.offset_m = truth.mount_offset_m[ps.mount];
    cfg.gravity_mps2 = plan.local_g_mps2;
    const sim::SpinTableTrajectory traj(cfg);
    for (;; ++k) {
      // The recording's time base: the frames carry microseconds, so the simulation samples at
      // exactly those instants (and the segment membership agrees with the reader's).
      const double t = static_cast<double>(std::llround(static_cast<double>(k) * 1e6 / o.rate_hz)) * 1e-6;
      if (t > ps.end_s) break;
      const double tau = t - prev_end;
      const sim::BodyState body = traj.state(tau);
      const Channels exact = sim::exact_outputs(body, Mount{}, true_geo, t);
      out.t = t;
      out.phase_rad = plan.geometry.phase_at(t);
      out.saturated = false;
      out.status = can::kStatusDriveLocked | can::kStatusClockSynced;
      out.table_angle_rad = traj.angle(tau);
      out.table_rate_radps = traj.rate(tau);
      for (int i = 0; i < kSensors; ++i) {
        const auto u = static_cast<std::size_t>(i);
        Vec3 y = truth.sensitivity[u] * exact.segment<3>(3 * i) + truth.bias_mps2[u];
        for (int a = 0; a < 3; ++a) {
          double c = std::nearbyint((y[a] + truth.noise_mps2 * noise.normal()) / lsb);
          if (!(c >= lo && c <= hi)) {
            c = c < 0.0 ? lo : hi;
            out.saturated = true;
            out.status = static_cast<std::uint16_t>(out.status | can::status_saturated(u));
          }
          out.counts[static_cast<std::size_t>(3 * i + a)] = static_cast<std::int16_t>(c);
          out.y[3 * i + a] = c * lsb;
        }
      }
      sink(out);
    }
    prev_end = ps.end_s;
    prev_rate = rate;
  }
}

std::string simulate_recording(const TestPlan& plan, const TableTruth& truth,
                               const TableSimOptions& o) {
  std::string text;
  can::LogRecord rec;
  if (!rec.set_interface(o.iface))
    throw CalibrationError(CalibrationError::Kind::kPlan,
                           fmt::format("\"{}\" is not an interface name", o.iface));
  const auto every = static_cast<std::size_t>(
      std::max(1.0, std::round(o.rate_hz / std::max(o.encoder_rate_hz, 1e-3))));
  std::size_t k = 0;
  std::uint16_t enc_counter = 0;
  char line[can::kMaxCandumpLine];
  simulate_table(plan, truth, o, [&](const SimulatedSample& s) {
    can::SamplePayload p;
    p.counter = static_cast<std::uint16_t>(k & 0xFFFFu);
    const auto us = static_cast<std::uint64_t>(std::llround(s.t * 1e6));
    p.timestamp_us = static_cast<std::uint32_t>(us & 0xFFFFFFFFu);
    for (int j = 0; j < 3; ++j)
      p.phase[static_cast<std::size_t>(j)] = can::phase_to_fraction(s.phase_rad[j]);
    p.status = s.status;
    for (std::size_t c = 0; c < can::kSampleChannels; ++c) p.counts[c] = s.counts[c];
    rec.timestamp_us = us;
    rec.frame = can::make_sample_frame(plan.cluster_id, p);
    text.append(line, can::format_candump_line(rec, line));
    text += '\n';
    if (o.encoder && k % every == 0) {
      EncoderReading r;
      r.counter = enc_counter++;
      r.angle_valid = true;
      r.rate_valid = true;
      r.angle_rad = s.table_angle_rad;
      r.rate_radps = s.table_rate_radps;
      rec.frame = make_encoder_frame(plan.encoder_table_id, r);
      text.append(line, can::format_candump_line(rec, line));
      text += '\n';
    }
    ++k;
  });
  return text;
}

StatisticsAtRates simulated_statistics_source(const TestPlan& plan, const TableTruth& truth,
                                              const TableSimOptions& o) {
  auto rec = std::make_shared<Recording>();
  rec->samples.resize(plan.segments.size());
  rec->encoder.resize(plan.segments.size());
  simulate_table(plan, truth, o, [&](const SimulatedSample& x) {
    if (x.saturated) return;
    for (std::size_t s = 0; s < plan.segments.size(); ++s)
      if (x.t >= plan.segments[s].start_s && x.t <= plan.segments[s].end_s)
        rec->samples[s].push_back({x.t, x.y, x.phase_rad});
  });
  auto pl = std::make_shared<TestPlan>(plan);
  return [pl, rec](const std::vector<double>& rates) { return statistics_at(*pl, *rec, rates); };
}

std::vector<SegmentStatistics> simulate_statistics(const TestPlan& plan, const TableTruth& truth,
                                                   const TableSimOptions& o) {
  std::vector<double> rates;
  for (const PlanSegment& ps : plan.segments) rates.push_back(ps.rate_radps);
  return simulated_statistics_source(plan, truth, o)(rates);
}

std::string format_truth(const TableTruth& t, const TestPlan& plan) {
  auto vec = [](const Vec3& v) { return fmt::format("[{:.17g}, {:.17g}, {:.17g}]", v.x(), v.y(), v.z()); };
  static const char* const kNames[kSensors] = {"F0", "F1", "F2", "F3", "V1", "V2", "V3"};
  std::string s = "# The true errors of a simulated spin-table recording (gyroless-cal simulate)\n";
  s += fmt::format("cluster_id = {}\nnoise_mps2 = {:.17g}\n", t.cluster_id, t.noise_mps2);
  s += fmt::format("vibration_factor = {}\n", vec(t.vibration_factor));
  s += fmt::format("spacing_m = {}\n\n", vec(t.spacing_m.value_or(plan.geometry.spacing_m)));
  for (std::size_t i = 0; i < kSensors; ++i) {
    const Mat3& S = t.sensitivity[i];
    s += fmt::format("[sensor.{}]\nsensitivity = [{:.17g}, {:.17g}, {:.17g}, {:.17g}, {:.17g}, "
                     "{:.17g}, {:.17g}, {:.17g}, {:.17g}]\nbias_mps2 = {}\n\n",
                     kNames[i], S(0, 0), S(0, 1), S(0, 2), S(1, 0), S(1, 1), S(1, 2), S(2, 0),
                     S(2, 1), S(2, 2), vec(t.bias_mps2[i]));
  }
  for (std::size_t m = 0; m < t.mount_rotation.size(); ++m) {
    const Eigen::Quaterniond q(t.mount_rotation[m]);
    s += fmt::format("[[mount]]\nname = \"{}\"\nquaternion_wxyz = [{:.17g}, {:.17g}, {:.17g}, "
                     "{:.17g}]\noffset_m = {}\n\n",
                     plan.mounts[m].name, q.w(), q.x(), q.y(), q.z(), vec(t.mount_offset_m[m]));
  }
  return s;
}

}  // namespace gyroless::calibration
