#include "gyroless/calibration/plan.hpp"

#include "gyroless/calibration/sha256.hpp"
#include "gyroless/fileio/read.hpp"

#include "gyroless/core/mount.hpp"
#include "toml_util.hpp"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace gyroless::calibration {

std::string TestPlan::where(int line) const { return fmt::format("{}:{}", file, line); }

std::string TestPlan::describe_segment(std::size_t index) const {
  if (index >= segments.size()) return fmt::format("segment {}", index + 1);
  return fmt::format("segment {} ({})", index + 1, where(segments[index].line));
}

std::optional<Mat3> axis_mount_rotation(std::string_view axis) noexcept {
  using Eigen::AngleAxisd;
  if (axis == "+z") return Mat3::Identity();
  if (axis == "-z") return AngleAxisd(kPi, Vec3::UnitX()).toRotationMatrix();
  if (axis == "+x") return AngleAxisd(-kPi / 2.0, Vec3::UnitY()).toRotationMatrix();
  if (axis == "-x") return AngleAxisd(kPi / 2.0, Vec3::UnitY()).toRotationMatrix();
  if (axis == "+y") return AngleAxisd(kPi / 2.0, Vec3::UnitX()).toRotationMatrix();
  if (axis == "-y") return AngleAxisd(-kPi / 2.0, Vec3::UnitX()).toRotationMatrix();
  return std::nullopt;
}

namespace {

constexpr double kDeg = kPi / 180.0;

using detail::TomlReader;

void read_mounts(TomlReader& r, const toml::table& root, TestPlan& plan) {
  const toml::array* mounts = r.array_of_tables(root, "mount");
  if (mounts == nullptr || mounts->empty())
    r.fail(1, "the plan has no [[mount]]: every segment names the mount it was recorded on");
  std::set<std::string> names;
  for (const toml::node& n : *mounts) {
    const toml::table* tp = n.as_table();
    if (tp == nullptr) r.fail(detail::line_of(n, 1), "[[mount]] must be a table");
    const toml::table& t = *tp;
    const int line = detail::line_of(t);
    r.only_keys(t, {"name", "axis", "rotation_deg", "offset_m"});
    PlanMount m;
    m.line = line;
    m.name = r.string(t, "name", line);
    if (!names.insert(m.name).second) r.fail(line, fmt::format("mount \"{}\" defined twice", m.name));
    const bool has_axis = t.contains("axis");
    const bool has_rot = t.contains("rotation_deg");
    if (has_axis == has_rot)
      r.fail(line, fmt::format("mount \"{}\": give exactly one of axis = \"+x\"|\"-x\"|... "
                               "(the cluster axis on the table axis) or rotation_deg = "
                               "[roll, pitch, yaw] (table <- cluster, z-y-x)", m.name));
    if (has_axis) {
      m.axis = r.string(t, "axis", line);
      const auto rot = axis_mount_rotation(m.axis);
      if (!rot)
        r.fail(detail::key_line(t, "axis", line),
               fmt::format("mount \"{}\": axis \"{}\" is not one of +x -x +y -y +z -z", m.name,
                           m.axis));
      m.table_from_cluster = *rot;
    } else {
      const Vec3 deg = r.vec3(t, "rotation_deg", line);
      m.table_from_cluster = rotation_zyx(deg.x() * kDeg, deg.y() * kDeg, deg.z() * kDeg);
    }
    if (t.contains("offset_m")) m.offset_m = r.vec3(t, "offset_m", line);
    plan.mounts.push_back(m);
  }
}

void read_segments(TomlReader& r, const toml::table& root, TestPlan& plan) {
  const toml::array* segs = r.array_of_tables(root, "segment");
  if (segs == nullptr || segs->empty()) r.fail(1, "the plan has no [[segment]]");
  for (const toml::node& n : *segs) {
    const toml::table* tp = n.as_table();
    if (tp == nullptr) r.fail(detail::line_of(n, 1), "[[segment]] must be a table");
    const toml::table& t = *tp;
    const int line = detail::line_of(t);
    r.only_keys(t, {"mount", "start_s", "end_s", "tilt_deg", "tilt_rad", "rate_deg_s",
                    "rate_rad_s", "angle_deg", "angle_rad"});
    PlanSegment s;
    s.line = line;
    const std::string mount = r.string(t, "mount", line);
    const auto it = std::find_if(plan.mounts.begin(), plan.mounts.end(),
                                 [&](const PlanMount& m) { return m.name == mount; });
    if (it == plan.mounts.end())
      r.fail(detail::key_line(t, "mount", line),
             fmt::format("segment names mount \"{}\", which no [[mount]] defines", mount));
    s.mount = static_cast<std::size_t>(it - plan.mounts.begin());
    s.start_s = r.number(t, "start_s", line);
    s.end_s = r.number(t, "end_s", line);
    if (!(s.start_s >= 0.0) || !(s.end_s > s.start_s))
      r.fail(line, fmt::format("segment needs 0 <= start_s < end_s (got {} .. {})", s.start_s,
                               s.end_s));
    s.tilt_rad = r.one_of(t, "tilt_deg", kDeg, "tilt_rad", 1.0, line, "the table axis tilt "
                          "from the vertical (90 = horizontal)");
    s.rate_radps = r.one_of(t, "rate_deg_s", kDeg, "rate_rad_s", 1.0, line,
                            "the table rate (0 for a static position)");
    if (t.contains("angle_deg") || t.contains("angle_rad"))
      s.angle_rad = r.one_of(t, "angle_deg", kDeg, "angle_rad", 1.0, line, "the table angle");
    plan.segments.push_back(s);
  }
  // Overlaps: sort a copy by start.
  std::vector<std::size_t> order(plan.segments.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return plan.segments[a].start_s < plan.segments[b].start_s;
  });
  for (std::size_t k = 1; k < order.size(); ++k) {
    const PlanSegment& a = plan.segments[order[k - 1]];
    const PlanSegment& b = plan.segments[order[k]];
    if (b.start_s < a.end_s)
      r.fail(b.line, fmt::format("segment [{}, {}] s overlaps the segment of line {} ([{}, {}] s)",
                                 b.start_s, b.end_s, a.line, a.start_s, a.end_s));
  }
  for (std::size_t m = 0; m < plan.mounts.size(); ++m) {
    const bool used = std::any_of(plan.segments.begin(), plan.segments.end(),
                                  [&](const PlanSegment& s) { return s.mount == m; });
    if (!used)
      r.fail(plan.mounts[m].line,
             fmt::format("mount \"{}\" is used by no segment", plan.mounts[m].name));
  }
}

}  // namespace

TestPlan parse_plan_text(std::string_view text, const std::string& name) {
  TestPlan plan;
  plan.file = name;
  TomlReader r(name);
  const toml::table root = r.parse(text);
  r.only_keys(root, {"format_version", "cluster_id", "encoder_table_id", "local_g_mps2",
                     "noise_mps2", "adc", "geometry", "mount", "segment"});
  plan.format_version = static_cast<int>(r.integer(root, "format_version", 1, 1, 1));
  plan.cluster_id = static_cast<std::uint16_t>(r.integer(root, "cluster_id", 1, 0, 65535));
  if (root.contains("encoder_table_id"))
    plan.encoder_table_id =
        static_cast<std::uint8_t>(r.integer(root, "encoder_table_id", 1, 0, 255));
  if (root.contains("local_g_mps2")) plan.local_g_mps2 = r.number(root, "local_g_mps2", 1);
  if (!(plan.local_g_mps2 > 9.7 && plan.local_g_mps2 < 9.9))
    r.fail(detail::key_line(root, "local_g_mps2", 1),
           fmt::format("local_g_mps2 = {} is not a local gravity on Earth (9.7 .. 9.9)",
                       plan.local_g_mps2));
  if (root.contains("noise_mps2")) plan.noise_mps2 = r.number(root, "noise_mps2", 1);
  if (!(plan.noise_mps2 > 0.0))
    r.fail(detail::key_line(root, "noise_mps2", 1), "noise_mps2 must be > 0");
  if (const toml::table* adc = r.table(root, "adc")) {
    const int line = detail::line_of(*adc);
    r.only_keys(*adc, {"bits", "range_v", "sensitivity_v_per_g"});
    if (adc->contains("bits")) plan.adc.bits = static_cast<int>(r.integer(*adc, "bits", line, 2, 16));
    if (adc->contains("range_v")) plan.adc.range_v = r.positive(*adc, "range_v", line);
    if (adc->contains("sensitivity_v_per_g"))
      plan.adc.sensitivity_v_per_g = r.positive(*adc, "sensitivity_v_per_g", line);
  }
  if (const toml::table* g = r.table(root, "geometry")) {
    const int line = detail::line_of(*g);
    r.only_keys(*g, {"spacing_m", "amplitude_m", "frequency_hz", "phase_rad"});
    if (g->contains("spacing_m")) plan.geometry.spacing_m = r.vec3(*g, "spacing_m", line);
    if (g->contains("amplitude_m")) plan.geometry.amplitude_m = r.vec3(*g, "amplitude_m", line);
    if (g->contains("frequency_hz")) plan.geometry.frequency_hz = r.vec3(*g, "frequency_hz", line);
    if (g->contains("phase_rad")) plan.geometry.phase_rad = r.vec3(*g, "phase_rad", line);
    if ((plan.geometry.spacing_m.array() <= 0.0).any() ||
        (plan.geometry.amplitude_m.array() <= 0.0).any() ||
        (plan.geometry.frequency_hz.array() <= 0.0).any())
      r.fail(line, "[geometry] spacing_m, amplitude_m and frequency_hz must be > 0");
  }
  read_mounts(r, root, plan);
  read_segments(r, root, plan);
  return plan;
}

TestPlan parse_plan(const std::filesystem::path& file) {
  std::string text;
  try {
    text = fileio::read_regular_file(file, "plan file").text;
  } catch (const fileio::FileError& e) {
    throw CalibrationError(CalibrationError::Kind::kInput, e.what());
  }
  TestPlan plan = parse_plan_text(text, file.string());
  plan.sha256 = sha256_hex(text);
  return plan;
}

namespace {
std::string vec(const Vec3& v) { return fmt::format("[{}, {}, {}]", v.x(), v.y(), v.z()); }
}  // namespace

std::string format_plan(const TestPlan& p) {
  std::string s;
  s += "# gyroless spin-table test plan (docs/calibration.md)\n";
  s += "format_version = 1\n";
  s += fmt::format("cluster_id = {}\n", p.cluster_id);
  s += fmt::format("encoder_table_id = {}\n", p.encoder_table_id);
  s += fmt::format("local_g_mps2 = {}\n", p.local_g_mps2);
  s += fmt::format("noise_mps2 = {}\n\n", p.noise_mps2);
  s += fmt::format("[adc]\nbits = {}\nrange_v = {}\nsensitivity_v_per_g = {}\n\n", p.adc.bits,
                   p.adc.range_v, p.adc.sensitivity_v_per_g);
  s += fmt::format("[geometry]\nspacing_m = {}\namplitude_m = {}\nfrequency_hz = {}\n"
                   "phase_rad = {}\n\n",
                   vec(p.geometry.spacing_m), vec(p.geometry.amplitude_m),
                   vec(p.geometry.frequency_hz), vec(p.geometry.phase_rad));
  for (const PlanMount& m : p.mounts) {
    s += fmt::format("[[mount]]\nname = \"{}\"\n", m.name);
    if (!m.axis.empty()) {
      s += fmt::format("axis = \"{}\"\n", m.axis);
    } else {
      // z-y-x angles of the rotation (table <- cluster), degrees.
      const Mat3& r = m.table_from_cluster;
      const double pitch = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
      const double roll = std::atan2(r(2, 1), r(2, 2));
      const double yaw = std::atan2(r(1, 0), r(0, 0));
      s += fmt::format("rotation_deg = {}\n", vec(Vec3(roll, pitch, yaw) / kDeg));
    }
    s += fmt::format("offset_m = {}\n\n", vec(m.offset_m));
  }
  for (const PlanSegment& g : p.segments) {
    s += fmt::format("[[segment]]\nmount = \"{}\"\nstart_s = {}\nend_s = {}\ntilt_deg = {}\n"
                     "rate_rad_s = {}\n",
                     p.mounts[g.mount].name, g.start_s, g.end_s, g.tilt_rad / kDeg, g.rate_radps);
    if (g.angle_rad) s += fmt::format("angle_deg = {}\n", *g.angle_rad / kDeg);
    s += '\n';
  }
  return s;
}

TestPlan standard_plan(const StandardPlanOptions& o) {
  TestPlan p;
  p.cluster_id = o.cluster_id;
  static const char* const kAxes[3] = {"+x", "+y", "+z"};
  // Offsets point off the axis in different table directions so the offset fit is well posed.
  const Vec3 offsets[3] = {Vec3(0.06, 0.02, 0.0), Vec3(-0.03, 0.05, 0.0), Vec3(0.02, -0.07, 0.0)};
  double t = o.gap_s;
  int line = 1;
  for (int m = 0; m < std::clamp(o.mounts, 1, 3); ++m) {
    PlanMount pm;
    pm.name = std::string("axis") + kAxes[m];
    pm.axis = kAxes[m];
    pm.table_from_cluster = *axis_mount_rotation(pm.axis);
    pm.offset_m = offsets[m];
    pm.line = line++;
    p.mounts.push_back(pm);
    auto add = [&](double rate, std::optional<double> angle) {
      PlanSegment s;
      s.mount = static_cast<std::size_t>(m);
      s.start_s = t;
      s.end_s = t + o.segment_s;
      s.tilt_rad = o.tilt_rad;
      s.rate_radps = rate;
      s.angle_rad = angle;
      s.line = line++;
      p.segments.push_back(s);
      t = s.end_s + o.gap_s;
    };
    for (int k = 0; k < 4; ++k) add(0.0, k * kPi / 2.0);
    for (const double r : o.rates_radps) {
      add(r, std::nullopt);
      add(-r, std::nullopt);
    }
  }
  return p;
}

}  // namespace gyroless::calibration
