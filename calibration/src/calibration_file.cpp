#include "gyroless/calibration/calibration_file.hpp"

#include "gyroless/fileio/read.hpp"

#include "toml_util.hpp"

#include <spdlog/fmt/fmt.h>

#include <Eigen/LU>
#include <Eigen/SVD>

#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <sstream>

namespace gyroless::calibration {
namespace {

const char* const kNames[kSensors] = {"F0", "F1", "F2", "F3", "V1", "V2", "V3"};

std::string num(double v) { return fmt::format("{:.17g}", v); }
std::string vec(const Vec3& v) { return fmt::format("[{}, {}, {}]", num(v.x()), num(v.y()), num(v.z())); }
std::string mat(const Mat3& m) {
  return fmt::format("[{}, {}, {}, {}, {}, {}, {}, {}, {}]", num(m(0, 0)), num(m(0, 1)),
                     num(m(0, 2)), num(m(1, 0)), num(m(1, 1)), num(m(1, 2)), num(m(2, 0)),
                     num(m(2, 1)), num(m(2, 2)));
}
double rms(const std::array<Vec3, kSensors>& a) {
  double s = 0.0;
  for (const Vec3& v : a) s += v.squaredNorm();
  return std::sqrt(s / (3.0 * kSensors));
}

}  // namespace

void ClusterCalibration::correct(Channels& y) const noexcept {
  apply_sensor_correction(sensitivity_inverse, bias_mps2, y);
}

SensorCorrection ClusterCalibration::sensor_correction() const noexcept {
  SensorCorrection c;
  c.matrix = sensitivity_inverse;
  c.bias = bias_mps2;
  return c;
}

ClusterGeometry ClusterCalibration::corrected_geometry(const ClusterGeometry& nominal) const noexcept {
  ClusterGeometry g = nominal;
  g.amplitude_m = nominal.amplitude_m.cwiseProduct(vibration_factor);
  if (spacing_m) g.spacing_m = *spacing_m;
  return g;
}

SensorUncertainty ClusterCalibration::residual_uncertainty(const SensorUncertainty& raw) const noexcept {
  SensorUncertainty u = raw;
  u.scale_sigma = rms(scale_factor_sigma);
  double s = 0.0;
  for (int i = 0; i < kSensors; ++i) {
    const auto k = static_cast<std::size_t>(i);
    s += cross_axis_sigma[k].squaredNorm() + misalignment_sigma_rad[k].squaredNorm();
  }
  u.cross_axis_sigma = std::sqrt(s / (6.0 * kSensors));
  u.bias_sigma_mps2 = rms(bias_sigma_mps2);
  return u;
}

ClusterCalibration to_cluster_calibration(const CalibrationResult& r,
                                          const std::string& recording_sha256,
                                          const std::string& created_utc) {
  ClusterCalibration c;
  c.cluster_id = r.cluster_id;
  for (std::size_t i = 0; i < kSensors; ++i) {
    const SensorCalibration& s = r.sensors[i];
    c.sensitivity[i] = s.sensitivity;
    c.sensitivity_inverse[i] = s.sensitivity.inverse();
    c.bias_mps2[i] = s.bias_mps2;
    c.scale_factor_sigma[i] = s.scale_factor_sigma;
    c.cross_axis_sigma[i] = s.cross_axis_sigma;
    c.misalignment_sigma_rad[i] = s.misalignment_sigma_rad;
    c.bias_sigma_mps2[i] = s.bias_sigma_mps2;
  }
  c.vibration_factor = r.vibration_factor;
  c.vibration_factor_sigma = r.vibration_factor_sigma;
  c.spacing_m = r.spacing_m;
  c.spacing_sigma_m = r.spacing_sigma_m;
  c.recording_sha256 = recording_sha256;
  c.created_utc = created_utc;
  return c;
}

std::string format_calibration_file(const CalibrationResult& r, const CalibrationFileInfo& info) {
  std::string s;
  s += "# gyroless cluster calibration (docs/calibration.md). Every value has its 1 sigma.\n";
  s += "# Correction: a = S^-1 (y - b) per sensor, in the cluster frame in which F0's\n";
  s += "# sensitivity matrix is symmetric. S is row-major: [Sxx, Sxy, Sxz, Syx, ...].\n";
  s += fmt::format("format_version = {}\n", kCalibrationFormatVersion);
  s += fmt::format("cluster_id = {}\n", r.cluster_id);
  s += fmt::format("created_utc = \"{}\"\n", info.created_utc);
  s += fmt::format("tool = \"gyroless-cal {}\"\n", info.tool_version);
  s += fmt::format("recording = \"{}\"\n", info.recording);
  s += fmt::format("recording_sha256 = \"{}\"\n", info.recording_sha256);
  s += fmt::format("plan = \"{}\"\n", info.plan);
  s += fmt::format("plan_sha256 = \"{}\"\n", info.plan_sha256);
  s += "frame = \"lever-arms\"  # the cluster frame is fixed by the lever arms D_j\n\n";
  s += fmt::format("[fit]\nsamples = {}\nparameters = {}\nchi2_per_dof = {}\n"
                   "sigma_scale = {}\niterations = {}\ntermination = \"{}\"\n\n",
                   r.samples, r.parameters, num(r.chi2_per_dof()), num(r.sigma_scale),
                   r.iterations, r.termination);
  s += fmt::format("[vibration]\n# effective n*omega of V1 V2 V3 relative to the nominal geometry\n"
                   "amplitude_frequency_factor = {}\namplitude_frequency_factor_sigma = {}\n\n",
                   vec(r.vibration_factor), vec(r.vibration_factor_sigma));
  if (r.spacing_m)
    s += fmt::format("[geometry]\n# fitted F0 -> Fj spacings D_x, D_y, D_z (V_j vibrates about D_j / 2)\n"
                     "spacing_m = {}\nspacing_sigma_m = {}\n\n",
                     vec(*r.spacing_m), vec(r.spacing_sigma_m));
  for (std::size_t i = 0; i < kSensors; ++i) {
    const SensorCalibration& c = r.sensors[i];
    s += fmt::format("[sensor.{}]\n", kNames[i]);
    s += fmt::format("sensitivity = {}\n", mat(c.sensitivity));
    s += fmt::format("sensitivity_sigma = {}\n", mat(c.sensitivity_sigma));
    s += fmt::format("bias_mps2 = {}\n", vec(c.bias_mps2));
    s += fmt::format("bias_sigma_mps2 = {}\n", vec(c.bias_sigma_mps2));
    s += fmt::format("scale_factor = {}\n", vec(c.scale_factor));
    s += fmt::format("scale_factor_sigma = {}\n", vec(c.scale_factor_sigma));
    s += fmt::format("cross_axis = {}  # xy, xz, yz\n", vec(c.cross_axis));
    s += fmt::format("cross_axis_sigma = {}\n", vec(c.cross_axis_sigma));
    s += fmt::format("misalignment_rad = {}  # about x, y, z\n", vec(c.misalignment_rad));
    s += fmt::format("misalignment_sigma_rad = {}\n\n", vec(c.misalignment_sigma_rad));
  }
  for (const MountCalibration& m : r.mounts) {
    const Eigen::Quaterniond& q = m.table_from_cluster;
    s += fmt::format("[[mount]]\nname = \"{}\"\nquaternion_wxyz = [{}, {}, {}, {}]\n"
                     "rotation_sigma_rad = {}\noffset_m = {}\noffset_sigma_m = {}\n\n",
                     m.name, num(q.w()), num(q.x()), num(q.y()), num(q.z()),
                     vec(m.rotation_sigma_rad), vec(m.offset_m), vec(m.offset_sigma_m));
  }
  return s;
}

ClusterCalibration load_calibration_text(const std::string& text, const std::string& name,
                                         std::uint16_t expected_cluster_id) {
  detail::TomlReader r(name, CalibrationError::Kind::kFile);
  const toml::table root = r.parse(text);
  ClusterCalibration c;
  const toml::node* fv = root.get("format_version");
  if (fv == nullptr) r.fail(1, "missing key \"format_version\"");
  c.format_version = static_cast<int>(r.integer(root, "format_version", 1, 0, 1 << 30));
  if (c.format_version != kCalibrationFormatVersion)
    r.fail(detail::key_line(root, "format_version", 1),
           fmt::format("format_version {} is not supported (this gyroless reads {})",
                       c.format_version, kCalibrationFormatVersion));
  c.cluster_id = static_cast<std::uint16_t>(r.integer(root, "cluster_id", 1, 0, 65535));
  if (c.cluster_id != expected_cluster_id)
    r.fail(detail::key_line(root, "cluster_id", 1),
           fmt::format("calibration of cluster {}, but it is configured for cluster {}",
                       c.cluster_id, expected_cluster_id));
  if (const toml::node* h = root.get("recording_sha256"); h && h->is_string())
    c.recording_sha256 = h->as_string()->get();
  if (const toml::node* h = root.get("created_utc"); h && h->is_string())
    c.created_utc = h->as_string()->get();
  const toml::table* vib = r.table(root, "vibration");
  if (vib == nullptr) r.fail(1, "missing table [vibration]");
  const int vline = detail::line_of(*vib, 1);
  c.vibration_factor = r.vec3(*vib, "amplitude_frequency_factor", vline);
  c.vibration_factor_sigma = r.vec3(*vib, "amplitude_frequency_factor_sigma", vline);
  if ((c.vibration_factor.array() <= 0.0).any())
    r.fail(vline, "amplitude_frequency_factor must be > 0");
  // [geometry] (optional: files written before the spacings were fitted have none; the
  // configured geometry is used then).
  if (const toml::table* geo = r.table(root, "geometry")) {
    const int gline = detail::line_of(*geo, 1);
    const Vec3 sp = r.vec3(*geo, "spacing_m", gline);
    if ((sp.array() <= 0.0).any() || (sp.array() > 10.0).any())
      r.fail(detail::key_line(*geo, "spacing_m", gline),
             "spacing_m must be > 0 and <= 10 m on every axis");
    c.spacing_m = sp;
    c.spacing_sigma_m = r.vec3(*geo, "spacing_sigma_m", gline);
  }
  const toml::table* sensors = r.table(root, "sensor");
  if (sensors == nullptr) r.fail(1, "missing tables [sensor.F0] ... [sensor.V3]");
  for (std::size_t i = 0; i < kSensors; ++i) {
    const toml::table* t = r.table(*sensors, kNames[i]);
    if (t == nullptr) r.fail(detail::line_of(*sensors, 1), fmt::format("missing table [sensor.{}]", kNames[i]));
    const int line = detail::line_of(*t, 1);
    Mat3 S;
    r.numbers(*t, "sensitivity", line, 9, [&](int k, double v) { S(k / 3, k % 3) = v; });
    const Eigen::FullPivLU<Mat3> lu(S);
    const Eigen::JacobiSVD<Mat3> svd(S);
    const double cond = svd.singularValues()[2] / svd.singularValues()[0];
    if (!lu.isInvertible() || !(cond > 1e-6))
      r.fail(detail::key_line(*t, "sensitivity", line),
             fmt::format("sensor {}: the sensitivity matrix is singular (1/condition {:.3g})",
                         kNames[i], cond));
    c.sensitivity[i] = S;
    c.sensitivity_inverse[i] = S.inverse();
    c.bias_mps2[i] = r.vec3(*t, "bias_mps2", line);
    c.bias_sigma_mps2[i] = r.vec3(*t, "bias_sigma_mps2", line);
    c.scale_factor_sigma[i] = r.vec3(*t, "scale_factor_sigma", line);
    c.cross_axis_sigma[i] = r.vec3(*t, "cross_axis_sigma", line);
    c.misalignment_sigma_rad[i] = r.vec3(*t, "misalignment_sigma_rad", line);
  }
  return c;
}

ClusterCalibration load_calibration(const std::filesystem::path& file,
                                    std::uint16_t expected_cluster_id) {
  std::string text;
  try {
    text = fileio::read_regular_file(file, "calibration file").text;
  } catch (const fileio::FileError& e) {
    throw CalibrationError(CalibrationError::Kind::kInput, e.what());
  }
  return load_calibration_text(text, file.string(), expected_cluster_id);
}

std::string utc_now() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace gyroless::calibration
