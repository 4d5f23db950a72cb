#include "gyroless/calibration/calibration.hpp"

#include <spdlog/fmt/fmt.h>

#include <cmath>

namespace gyroless::calibration {

std::string format_report(const TestPlan& plan, const RecordingReport& rec,
                          const CalibrationResult& r) {
  static const char* const kNames[kSensors] = {"F0", "F1", "F2", "F3", "V1", "V2", "V3"};
  std::string s;
  s += fmt::format("# Calibration report: cluster {}\n\n", r.cluster_id);
  s += fmt::format("- recording: `{}`, SHA-256 `{}`\n", rec.file, rec.sha256);
  s += fmt::format("- plan: `{}` ({} mounts, {} segments)\n", plan.file, plan.mounts.size(),
                   plan.segments.size());
  s += fmt::format("- frames of cluster {}: {} ({} accepted, {} rejected, {} outside every "
                   "segment); encoder frames: {}\n",
                   r.cluster_id, rec.frames_of_cluster, rec.accepted, rec.rejected,
                   rec.outside_segments, rec.encoder_frames);
  s += fmt::format("- samples fitted: {}, parameters: {} (tangent space)\n", r.samples,
                   r.parameters);
  s += fmt::format("- chi2/dof: {:.4f} (chi2 {:.1f}, dof {:.0f}); sigmas scaled by {:.4f}\n",
                   r.chi2_per_dof(), r.chi2, r.dof, r.sigma_scale);
  s += fmt::format("- model check: harmonic chi2/dof {:.4f} on {:.0f} dof (p {:.2g}), measured "
                   "noise {:.3f} x the plan's, {} of {} tests fail\n",
                   r.model.ratio(), r.model.harmonic_dof, r.model.p_value, r.model.noise_ratio,
                   r.model.failures.size(), r.model.tests);
  s += fmt::format("- Ceres: {} iterations in {} pass(es) (statistics rebuilt at the fitted "
                   "rates between passes), termination {}, {:.3f} s\n\n",
                   r.iterations, r.passes, r.termination, r.solve_seconds);
  s += "## Residual RMS per sensor and axis (m/s^2)\n\n";
  s += "| sensor | before x | before y | before z | after x | after y | after z |\n";
  s += "|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < kSensors; ++i)
    s += fmt::format("| {} | {:.4g} | {:.4g} | {:.4g} | {:.4f} | {:.4f} | {:.4f} |\n", kNames[i],
                     r.rms_before[i].x(), r.rms_before[i].y(), r.rms_before[i].z(),
                     r.rms_after[i].x(), r.rms_after[i].y(), r.rms_after[i].z());
  s += fmt::format("\nThe noise assumed by the plan is {:.4f} m/s^2 per channel.\n\n",
                   plan.noise_mps2);
  s += "## Sensors (1 sigma)\n\n";
  s += "| sensor | scale factor - 1 (ppm) x, y, z | cross-axis xy, xz, yz (mrad) | "
       "misalignment x, y, z (mrad) | bias x, y, z (mg) |\n|---|---|---|---|---|\n";
  constexpr double kMg = 1000.0 / kStandardGravity;
  for (std::size_t i = 0; i < kSensors; ++i) {
    const SensorCalibration& c = r.sensors[i];
    std::string cell[4];
    for (int a = 0; a < 3; ++a) {
      const char* sep = a < 2 ? ", " : "";
      cell[0] += fmt::format("{:.0f} ± {:.0f}{}", (c.scale_factor[a] - 1.0) * 1e6,
                             c.scale_factor_sigma[a] * 1e6, sep);
      cell[1] += fmt::format("{:.3f} ± {:.3f}{}", c.cross_axis[a] * 1e3,
                             c.cross_axis_sigma[a] * 1e3, sep);
      cell[2] += fmt::format("{:.3f} ± {:.3f}{}", c.misalignment_rad[a] * 1e3,
                             c.misalignment_sigma_rad[a] * 1e3, sep);
      cell[3] += fmt::format("{:.3f} ± {:.3f}{}", c.bias_mps2[a] * kMg,
                             c.bias_sigma_mps2[a] * kMg, sep);
    }
    s += fmt::format("| {} | {} | {} | {} | {} |\n", kNames[i], cell[0], cell[1], cell[2], cell[3]);
  }
  s += "\nVibration amplitude x frequency factors (effective / nominal): ";
  for (int j = 0; j < 3; ++j)
    s += fmt::format("V{} {:.6f} ± {:.6f}{}", j + 1, r.vibration_factor[j],
                     r.vibration_factor_sigma[j], j < 2 ? ", " : "\n\n");
  s += "## Mounts\n\n| mount | quaternion w, x, y, z | rotation sigma (mrad) | offset x, y (mm) |\n"
       "|---|---|---|---|\n";
  for (const MountCalibration& m : r.mounts) {
    const Eigen::Quaterniond& q = m.table_from_cluster;
    s += fmt::format("| {} | {:.6f}, {:.6f}, {:.6f}, {:.6f} | {:.3f}, {:.3f}, {:.3f} | "
                     "{:.3f} ± {:.3f}, {:.3f} ± {:.3f} |\n",
                     m.name, q.w(), q.x(), q.y(), q.z(), m.rotation_sigma_rad.x() * 1e3,
                     m.rotation_sigma_rad.y() * 1e3, m.rotation_sigma_rad.z() * 1e3,
                     m.offset_m.x() * 1e3, m.offset_sigma_m.x() * 1e3, m.offset_m.y() * 1e3,
                     m.offset_sigma_m.y() * 1e3);
  }
  s += "\n## Table axis and lever arms (1 sigma)\n\n| | planned | fitted |\n|---|---|---|\n";
  for (const TiltFit& t : r.tilts)
    s += fmt::format("| axis tilt from the vertical (deg) | {:.4f} | {} |\n",
                     t.planned_rad * 180.0 / kPi,
                     t.fitted ? fmt::format("{:.4f} ± {:.4f}", t.tilt_rad * 180.0 / kPi,
                                            t.sigma_rad * 180.0 / kPi)
                              : std::string("held (axis near the vertical)"));
  for (int j = 0; j < 3 && r.spacing_m; ++j)
    s += fmt::format("| spacing D_{} F0 to F{} (mm) | {:.3f} | {:.3f} ± {:.3f} |\n", "xyz"[j],
                     j + 1, plan.geometry.spacing_m[j] * 1e3, (*r.spacing_m)[j] * 1e3,
                     r.spacing_sigma_m[j] * 1e3);
  s += "\n## Segments\n\n| segment | plan line | mount | tilt (deg) | planned rate (rad/s) | "
       "encoder rate (rad/s) | fitted rate (rad/s, 1 sigma) | samples | angle (deg) | "
       "calibrated abs(g) (m/s^2) |\n|---|---|---|---|---|---|---|---|---|---|\n";
  for (std::size_t k = 0; k < r.segments.size(); ++k) {
    const SegmentFit& f = r.segments[k];
    const PlanSegment& ps = plan.segments[k];
    const std::string enc =
        f.encoder_rate_radps
            ? fmt::format("{:.7g} ± {:.2g}", *f.encoder_rate_radps, f.encoder_rate_sigma_radps)
            : std::string("-");
    const std::string fitted =
        f.rate_fitted ? fmt::format("{:.7g} ± {:.2g}", f.rate_radps, f.rate_sigma_radps)
                      : fmt::format("{:.7g} (held: {})", f.rate_radps,
                                    ps.is_static() ? "static"
                                    : f.encoder_rate_radps ? "encoder, axis vertical"
                                                           : "plan, axis vertical");
    s += fmt::format("| {} | {} | {} | {:.1f} | {:.7g} | {} | {} | {} | {:.2f}{} | {} |\n", k + 1,
                     ps.line, plan.mounts[ps.mount].name, ps.tilt_rad * 180.0 / kPi,
                     f.planned_rate_radps, enc, fitted, f.samples, f.angle_rad * 180.0 / kPi,
                     f.held ? " (held)" : fmt::format(" ± {:.3f}", f.angle_sigma_rad * 180.0 / kPi),
                     f.g_mps2 ? fmt::format("{:.5f}", *f.g_mps2) : std::string("-"));
  }
  s += fmt::format("\nLocal g in the plan: {:.5f} m/s^2.\n", plan.local_g_mps2);
  if (!rec.warnings.empty() || !r.warnings.empty()) {
    s += "\n## Warnings\n\n";
    for (const std::string& w : rec.warnings) s += "- " + w + "\n";
    for (const std::string& w : r.warnings) s += "- " + w + "\n";
  }
  return s;
}

}  // namespace gyroless::calibration
