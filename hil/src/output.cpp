#include "gyroless/hil/output.hpp"

#include "gyroless/can/candump.hpp"
#include "gyroless/can/sample.hpp"

#include <charconv>
#include <cmath>
#include <system_error>

#include <unistd.h>

namespace gyroless::hil {

void append_number(std::string& out, double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, r.ptr);
}

void append_toml_float(std::string& out, double v) {
  if (std::isnan(v)) {
    out += "nan";
    return;
  }
  if (std::isinf(v)) {
    out += v > 0 ? "inf" : "-inf";
    return;
  }
  const std::size_t start = out.size();
  append_number(out, v);
  if (out.find_first_of(".e", start) == std::string::npos) out += ".0";
}

void append_time(std::string& out, double t) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, t, std::chars_format::fixed);
  out.append(buf, r.ptr);
}

void append_sample_row(std::string& out, double t, int cluster_id, const Channels& y) {
  append_time(out, t);
  out += ',';
  out += std::to_string(cluster_id);
  for (int c = 0; c < kChannels; ++c) {
    out += ',';
    append_number(out, y[c]);
  }
  out += '\n';
}

void append_truth_row(std::string& out, double t, const Vec3& w, const Vec3& alpha) {
  append_time(out, t);
  for (int i = 0; i < 3; ++i) {
    out += ',';
    append_number(out, w[i]);
  }
  for (int i = 0; i < 3; ++i) {
    out += ',';
    append_number(out, alpha[i]);
  }
  out += '\n';
}

namespace {

void append_array(std::string& out, std::string_view key, const Vec3& v) {
  out += key;
  out += " = [";
  for (int i = 0; i < 3; ++i) {
    if (i) out += ", ";
    append_toml_float(out, v[i]);
  }
  out += "]\n";
}

void append_float(std::string& out, std::string_view key, double v) {
  out += key;
  out += " = ";
  append_toml_float(out, v);
  out += '\n';
}

// Degrees for the config edge: snap to the nearest 1e-9 deg so that 45 deg reads "45.0".
double to_degrees(double rad) {
  const double deg = rad * (180.0 / kPi);
  const double snapped = std::round(deg * 1e9) / 1e9;
  return std::abs(deg - snapped) < 1e-12 * (1.0 + std::abs(deg)) ? snapped : deg;
}

}  // namespace

std::string config_toml(const std::vector<sim::SimCluster>& clusters, const SensorUncertainty& u,
                        const std::vector<std::string>& comment, const CanToml* can) {
  std::string out;
  for (const std::string& line : comment) {
    out += "# ";
    out += line;
    out += '\n';
  }
  out += "\n[estimator]\nmethod = \"gls\"\nfusion = \"information\"\n\n[sensor]\n";
  append_float(out, "noise_mps2", u.noise_mps2);
  append_float(out, "scale_sigma", u.scale_sigma);
  append_float(out, "cross_axis_sigma", u.cross_axis_sigma);
  append_float(out, "bias_sigma_mps2", u.bias_sigma_mps2);
  append_float(out, "adc_lsb_mps2", u.adc_lsb_mps2);
  if (can != nullptr) {
    out += "\n[can]                   # samples.log: its interface and the ADC that quantised it\n";
    out += "interface = \"" + can->interface + "\"\n";
    out += "adc_bits = " + std::to_string(can->adc_bits) + "\n";
    append_float(out, "adc_range_v", can->adc_range_v);
    append_float(out, "sensitivity_v_per_g", can->sensitivity_v_per_g);
  }
  for (const sim::SimCluster& c : clusters) {
    out += "\n[[cluster]]\nid = " + std::to_string(c.id) + "\n";
    append_array(out, "position_m", c.mount.position_m);
    const Vec3 deg(to_degrees(c.orientation_rad.x()), to_degrees(c.orientation_rad.y()),
                   to_degrees(c.orientation_rad.z()));
    append_array(out, "orientation_deg", deg);
    append_array(out, "spacing_m", c.geometry.spacing_m);
    append_array(out, "amplitude_m", c.geometry.amplitude_m);
    append_array(out, "frequency_hz", c.geometry.frequency_hz);
    append_array(out, "phase_rad", c.geometry.phase_rad);
  }
  return out;
}

SampleLogEncoder::SampleLogEncoder(const CanToml& can)
    : iface_(can.interface),
      scale_(can::ChannelScale::uniform(can.adc_bits, can.adc_range_v, can.sensitivity_v_per_g)) {}

void append_record(std::string& out, const can::LogRecord& r) {
  char line[can::kMaxCandumpLine];
  const std::size_t len = can::format_candump_line(r, line);
  out.append(line, len);
  out += '\n';
}

void SampleLogEncoder::append(std::string& out, std::size_t k, double t, std::uint16_t id,
                              const Vec3& phase_rad, const Channels& y) {
  append_record(out, record(k, t, id, phase_rad, y));
}

can::LogRecord SampleLogEncoder::record(std::size_t k, double t, std::uint16_t id,
                                        const Vec3& phase_rad, const Channels& y) {
  can::SamplePayload p;
  p.counter = static_cast<std::uint16_t>(k & 0xFFFFu);
  const double us = std::round(t * 1e6);
  const auto ts = us > 0.0 && std::isfinite(us) ? static_cast<std::uint64_t>(us) : 0;
  p.timestamp_us = static_cast<std::uint32_t>(ts & 0xFFFFFFFFu);
  for (Eigen::Index j = 0; j < 3; ++j) {
    p.phase[static_cast<std::size_t>(j)] = can::phase_to_fraction(phase_rad[j]);
  }
  bool saturated = false;
  for (std::size_t c = 0; c < can::kSampleChannels; ++c) {
    const double v = y[static_cast<Eigen::Index>(c)] / scale_.lsb_mps2[c];
    const double lo = scale_.min_count[c];
    const double hi = scale_.max_count[c];
    double n = std::nearbyint(v);
    if (!(n >= lo && n <= hi)) {  // beyond the ADC (and int16) range, or not finite
      n = v < 0.0 ? lo : hi;
      p.status = static_cast<std::uint16_t>(p.status | can::status_saturated(c / 3));
      saturated = true;
      ++clipped_;
    }
    p.counts[c] = static_cast<std::int16_t>(n);
  }
  if (saturated) ++saturated_frames_;
  can::LogRecord r;
  r.timestamp_us = ts;
  r.set_interface(iface_);
  r.frame = can::make_sample_frame(id, p);
  ++frames_;
  return r;
}

}  // namespace gyroless::hil
