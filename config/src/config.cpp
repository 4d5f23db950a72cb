// TOML configuration parser (docs/configuration.md).
//
// Structure: one "section" parser per top-level table, registered in kSections; each reads its
// keys through a TableReader, which records the keys it knows so that everything else in the
// table is reported as unknown. Parsers never stop at the first problem: each one reads every
// key it knows, validates what it can and records a diagnostic for the rest, so one run reports
// every problem in the file. Adding a table ([can], [daemon], [calibration]) = one parse
// function + one kSections entry + the fields in Config.
#include "gyroless/config/config.hpp"

#include "reader.hpp"

#include "gyroless/fileio/read.hpp"

#include "gyroless/can/candump.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <utility>

namespace gyroless {

// ------------------------------------------------------------------------------------------
// Public helpers
// ------------------------------------------------------------------------------------------

namespace {


std::string build_what(const std::vector<ConfigDiagnostic>& diagnostics) {
  std::string what;
  for (const auto& d : diagnostics) {
    if (!what.empty()) what += '\n';
    what += d.to_string();
  }
  return what.empty() ? std::string("invalid configuration") : what;
}

}  // namespace

can::ChannelScale AdcConfig::scale() const noexcept {
  can::ChannelScale s;
  for (std::size_t i = 0; i < 7; ++i) s.set_sensor(i, bits[i], range_v[i], sensitivity_v_per_g[i]);
  return s;
}

std::vector<can::ClusterSpec> Config::intake_specs() const {
  std::vector<can::ClusterSpec> specs;
  specs.reserve(clusters.size());
  for (const ClusterConfig& c : clusters) {
    can::ClusterSpec spec;
    spec.id = c.id;
    spec.scale = c.scale;
    if (can.phase_check) {
      for (std::size_t j = 0; j < 3; ++j) {
        spec.frequency_hz[j] = c.geometry.frequency_hz[static_cast<Eigen::Index>(j)];
      }
    }
    specs.push_back(spec);
  }
  return specs;
}

can::RateOutputOptions Config::rate_output_options() const noexcept {
  can::RateOutputOptions o = can.output;
  o.clusters_configured = static_cast<std::uint8_t>(std::min<std::size_t>(clusters.size(), 255));
  return o;
}

const ClusterConfig* Config::find_cluster(std::uint16_t id) const noexcept {
  for (const auto& c : clusters) {
    if (c.id == id) return &c;
  }
  return nullptr;
}

std::string ConfigDiagnostic::to_string() const {
  std::string s = file;
  if (line > 0) {
    s += ':' + std::to_string(line);
    if (column > 0) s += ':' + std::to_string(column);
  }
  s += ": ";
  if (!key_path.empty()) s += key_path + ": ";
  s += message;
  return s;
}

ConfigError::ConfigError(Kind kind, std::vector<ConfigDiagnostic> diagnostics)
    : std::runtime_error(build_what(diagnostics)),
      kind_(kind),
      diagnostics_(std::move(diagnostics)) {}

using namespace config_detail;

namespace {

// ------------------------------------------------------------------------------------------
// Sections
// ------------------------------------------------------------------------------------------

void parse_estimator(TableReader& r, Config& cfg) {
  if (auto m = r.enumeration("method", Need::kRequired, kMethodNames, kAllMethods)) cfg.method = *m;
  if (auto f = r.enumeration("fusion", Need::kRequired, kFusionNames, kAllFusions)) {
    cfg.fusion.method = *f;
  }
  if (auto v = r.integer("max_iterations", Need::kOptional, 1, 1000)) {
    cfg.estimator.max_iterations = static_cast<int>(*v);
  }
  if (auto v = r.real("outlier_chi2", Need::kOptional, positive())) cfg.fusion.outlier_chi2 = *v;
  // 0 = infer; otherwise a whole period needs >= 3 samples, and the Merhav estimator keeps at
  // most kMaxMerhavWindow.
  if (auto v = r.integer("merhav_window", Need::kOptional, 0, kMaxMerhavWindow)) {
    if (*v == 1 || *v == 2) {
      r.ctx().error(r.key_pos("merhav_window"), r.key_path("merhav_window"),
                    "must be 0 (infer) or within [3, " + std::to_string(kMaxMerhavWindow) +
                        "] samples per period (got " + std::to_string(*v) + ")");
    } else {
      cfg.estimator.merhav_window = static_cast<int>(*v);
    }
  }
}

void parse_sensor(TableReader& r, Config& cfg) {
  SensorUncertainty& s = cfg.estimator.sensor;
  if (auto v = r.real("noise_mps2", Need::kRequired, positive())) s.noise_mps2 = *v;
  if (auto v = r.real("scale_sigma", Need::kRequired, non_negative())) s.scale_sigma = *v;
  if (auto v = r.real("cross_axis_sigma", Need::kRequired, non_negative())) {
    s.cross_axis_sigma = *v;
  }
  s.bias_sigma_mps2 = 0.0;
  s.adc_lsb_mps2 = 0.0;
  if (auto v = r.real("bias_sigma_mps2", Need::kOptional, non_negative())) s.bias_sigma_mps2 = *v;
  if (auto v = r.real("adc_lsb_mps2", Need::kOptional, non_negative())) s.adc_lsb_mps2 = *v;
}

/// A network interface name as Linux allows it (IFNAMSIZ - 1 bytes, no whitespace or '/').
std::string interface_problem(std::string_view name, bool allow_empty) {
  if (name.empty()) return allow_empty ? std::string() : "must not be empty";
  if (name.size() > can::kMaxInterfaceName) {
    return "must be at most " + std::to_string(can::kMaxInterfaceName) +
           " characters (a Linux interface name), got " + std::to_string(name.size());
  }
  for (const char ch : name) {
    const auto c = static_cast<unsigned char>(ch);
    if (c <= 0x20 || c >= 0x7f || ch == '/' || ch == ':' || ch == '(' || ch == ')') {
      return "\"" + std::string(name) +
             "\" is not an interface name (no spaces, '/', ':', '(', ')' or control characters)";
    }
  }
  return {};
}

/// The ADC keys, in [can] (defaults) or in a [[cluster]] (overrides): one value for every
/// sensor, or 7 values F0 F1 F2 F3 V1 V2 V3.
void parse_adc(TableReader& r, AdcConfig& adc) {
  if (auto v = r.integers<7>("adc_bits", Need::kOptional, true, 2, 16)) {
    for (std::size_t i = 0; i < 7; ++i) adc.bits[i] = static_cast<int>((*v)[i]);
  }
  if (auto v = r.numbers<7>("adc_range_v", Need::kOptional, positive())) adc.range_v = *v;
  if (auto v = r.numbers<7>("sensitivity_v_per_g", Need::kOptional, positive())) {
    adc.sensitivity_v_per_g = *v;
  }
}

void parse_can(TableReader& r, Config& cfg) {
  CanConfig& c = cfg.can;
  const bool have_single = r.has("interface");
  if (auto s = r.string("interface", Need::kOptional)) {
    const std::string why = interface_problem(*s, false);
    if (why.empty()) {
      c.interface = *s;
      c.interfaces = {*s};
    } else {
      r.ctx().error(r.key_pos("interface"), r.key_path("interface"), why);
    }
  }
  if (auto s = r.string("output_interface", Need::kOptional)) {
    const std::string why = interface_problem(*s, true);
    if (why.empty()) {
      c.output_interface = *s;
    } else {
      r.ctx().error(r.key_pos("output_interface"), r.key_path("output_interface"), why);
    }
  }
  if (auto v = r.integer("node_id", Need::kOptional, 1, 255)) {
    c.output.node_id = static_cast<std::uint8_t>(*v);
  }
  if (auto v = r.boolean("canaerospace", Need::kOptional)) c.output.send_canas = *v;
  const auto rates = r.integers<3>("rate_ids", Need::kOptional, false, 0, can::kCanasMaxId);
  const auto accels = r.integers<3>("accel_ids", Need::kOptional, false, 0, can::kCanasMaxId);
  if (rates) {
    c.output.canas.roll_rate = static_cast<std::uint16_t>((*rates)[0]);
    c.output.canas.pitch_rate = static_cast<std::uint16_t>((*rates)[1]);
    c.output.canas.yaw_rate = static_cast<std::uint16_t>((*rates)[2]);
  }
  if (accels) {
    c.output.canas.roll_accel = static_cast<std::uint16_t>((*accels)[0]);
    c.output.canas.pitch_accel = static_cast<std::uint16_t>((*accels)[1]);
    c.output.canas.yaw_accel = static_cast<std::uint16_t>((*accels)[2]);
  }
  // The six identifiers of CanasIds::in_order(), for messages.
  static constexpr std::array<const char*, 6> kNames = {"rate_ids[0] (p)",  "rate_ids[1] (q)",
                                                        "rate_ids[2] (r)",  "accel_ids[0] (pdot)",
                                                        "accel_ids[1] (qdot)",
                                                        "accel_ids[2] (rdot)"};
  {
    // The six identifiers (0 = off) must differ: one identifier, one quantity.
    const auto ids = c.output.canas.in_order();
    for (std::size_t i = 0; i < 6; ++i) {
      if (ids[i] == 0) continue;
      for (std::size_t j = 0; j < i; ++j) {
        if (ids[j] != ids[i]) continue;
        const std::string key = i < 3 ? "rate_ids" : "accel_ids";
        r.ctx().error(r.key_pos(key), r.key_path(key),
                      "identifier " + std::to_string(ids[i]) + " of " + kNames[i] +
                          " is already used by " + kNames[j] + " (identifiers must be unique)");
        break;
      }
    }
  }
  if (auto v = r.boolean("rate_state", Need::kOptional)) c.output.send_rate_state = *v;
  if (auto v = r.boolean("roll_state", Need::kOptional)) c.output.send_roll_state = *v;
  {
    // The filter's roll angle: its own identifier too (checked also at its default, 312).
    const auto v = r.integer("roll_angle_id", Need::kOptional, 0, can::kCanasMaxId);
    if (v) c.output.canas.roll_angle = static_cast<std::uint16_t>(*v);
    const auto ids = c.output.canas.in_order();
    const std::uint16_t roll = c.output.canas.roll_angle;
    for (std::size_t i = 0; i < 6 && roll != 0; ++i) {
      if (ids[i] != roll) continue;
      if (v) {
        r.ctx().error(r.key_pos("roll_angle_id"), r.key_path("roll_angle_id"),
                      "identifier " + std::to_string(roll) + " is already used by " + kNames[i] +
                          " (identifiers must be unique)");
      } else {
        const std::string key = i < 3 ? "rate_ids" : "accel_ids";
        r.ctx().error(r.key_pos(key), r.key_path(key),
                      "identifier " + std::to_string(roll) + " of " + kNames[i] +
                          " is the default roll_angle_id (the filter's roll angle): set "
                          "roll_angle_id to another identifier, or 0");
      }
      break;
    }
  }
  if (auto v = r.real("health_period_s", Need::kOptional, positive())) c.health_period_s = *v;
  if (auto v = r.real("stale_timeout_s", Need::kOptional, positive())) c.stale_timeout_s = *v;
  // After the older keys, so that "allowed:" lists keep their order.
  if (const toml::node* n = r.get("interfaces", Need::kOptional)) {
    const auto* a = n->as_array();
    if (have_single) {
      r.ctx().error(r.key_pos("interfaces"), r.key_path("interfaces"),
                    "give either interface or interfaces, not both");
    } else if (a == nullptr) {
      r.type_error("interfaces", "an array of interface names", *n);
    } else if (a->empty()) {
      r.ctx().error(r.key_pos("interfaces"), r.key_path("interfaces"),
                    "must name at least one interface");
    } else {
      std::vector<std::string> names;
      bool good = true;
      for (std::size_t i = 0; i < a->size(); ++i) {
        const toml::node& e = *a->get(i);
        const std::string epath = r.key_path("interfaces") + "[" + std::to_string(i) + "]";
        Pos epos = pos_of(e.source());
        if (epos.line <= 0) epos = r.key_pos("interfaces");
        const auto* str = e.as_string();
        if (str == nullptr) {
          r.ctx().error(epos, epath, "expected a string, got " + type_name(e));
          good = false;
          continue;
        }
        std::string why = interface_problem(str->get(), false);
        if (why.empty() && std::find(names.begin(), names.end(), str->get()) != names.end()) {
          why = "\"" + str->get() + "\" is listed twice";
        }
        if (!why.empty()) {
          r.ctx().error(epos, epath, why);
          good = false;
          continue;
        }
        names.push_back(str->get());
      }
      if (good) {
        c.interfaces = std::move(names);
        c.interface = c.interfaces.front();
      }
    }
  }
  if (auto v = r.real("deadline_s", Need::kOptional, within(1e-6, 10.0, "s"))) c.deadline_s = *v;
  if (auto v = r.integer("output_every", Need::kOptional, 1, 10000)) {
    c.output_every = static_cast<int>(*v);
  }
  if (auto v = r.integer("max_counter_gap", Need::kOptional, 1, 32767)) {
    c.intake.max_counter_gap = static_cast<std::uint16_t>(*v);
  }
  if (auto v = r.real("phase_tolerance_rad", Need::kOptional, positive())) {
    c.intake.phase_tolerance_rad = *v;
  }
  if (auto v = r.boolean("phase_check", Need::kOptional)) c.phase_check = *v;
  if (auto v = r.boolean("require_drive_lock", Need::kOptional)) c.intake.require_drive_lock = *v;
  if (auto v = r.boolean("reject_saturated", Need::kOptional)) c.intake.reject_saturated = *v;
  if (auto v = r.boolean("reject_sensor_fault", Need::kOptional)) {
    c.intake.reject_sensor_fault = *v;
  }
  if (auto v = r.integer("receive_buffer_bytes", Need::kOptional, 4096, 64 << 20)) {
    c.receive_buffer_bytes = static_cast<int>(*v);
  }
  parse_adc(r, c.adc);
}

void parse_daemon(TableReader& r, Config& cfg) {
  DaemonConfig& d = cfg.daemon;
  if (auto v = r.integer("sched_fifo_priority", Need::kOptional, 0, 99)) {
    d.sched_fifo_priority = static_cast<int>(*v);
  }
  if (auto v = r.boolean("mlockall", Need::kOptional)) d.mlockall = *v;
  if (const toml::node* n = r.get("cpu_affinity", Need::kOptional)) {
    const auto* a = n->as_array();
    if (a == nullptr) {
      r.type_error("cpu_affinity", "an array of CPU numbers", *n);
    } else {
      std::vector<int> cpus;
      bool good = true;
      for (std::size_t i = 0; i < a->size(); ++i) {
        const toml::node& e = *a->get(i);
        const std::string epath = r.key_path("cpu_affinity") + "[" + std::to_string(i) + "]";
        Pos epos = pos_of(e.source());
        if (epos.line <= 0) epos = r.key_pos("cpu_affinity");
        const auto* v = e.as_integer();
        if (v == nullptr) {
          r.ctx().error(epos, epath, "expected an integer, got " + type_name(e));
          good = false;
        } else if (v->get() < 0 || v->get() > 1023) {
          r.ctx().error(epos, epath,
                        "must be within [0, 1023] (got " + std::to_string(v->get()) + ")");
          good = false;
        } else if (std::find(cpus.begin(), cpus.end(), static_cast<int>(v->get())) !=
                   cpus.end()) {
          r.ctx().error(epos, epath, "CPU " + std::to_string(v->get()) + " is listed twice");
          good = false;
        } else {
          cpus.push_back(static_cast<int>(v->get()));
        }
      }
      if (good) d.cpu_affinity = std::move(cpus);
    }
  }
  if (auto v = r.real("stats_period_s", Need::kOptional, positive())) d.stats_period_s = *v;
}

constexpr double kDegToRad = kPi / 180.0;

/// One [[cluster]] element; returns false if anything in it was wrong. `defaults` is [can].
bool parse_cluster(TableReader& r, ClusterConfig& c, const CanConfig& defaults) {
  const std::size_t errors_before = r.ctx().count();
  c.line = r.table_pos().line;
  c.adc = defaults.adc;

  if (auto id = r.integer("id", Need::kRequired, 0, 65535)) c.id = static_cast<std::uint16_t>(*id);
  if (auto p = r.vec3("position_m", Need::kRequired, false, any_value())) c.mount.position_m = *p;
  if (auto o = r.vec3("orientation_deg", Need::kRequired, false, within(-360.0, 360.0, "deg"))) {
    c.orientation_rad = *o * kDegToRad;
    c.mount.body_from_cluster =
        rotation_zyx(c.orientation_rad.x(), c.orientation_rad.y(), c.orientation_rad.z());
  }
  const auto spacing = r.vec3("spacing_m", Need::kRequired, true, positive());
  const auto amplitude = r.vec3("amplitude_m", Need::kRequired, true, positive());
  if (spacing) c.geometry.spacing_m = *spacing;
  if (amplitude) c.geometry.amplitude_m = *amplitude;
  if (spacing && amplitude) {
    static constexpr std::array<const char*, 3> kAxis = {"x", "y", "z"};
    std::string bad;
    for (Eigen::Index j = 0; j < 3; ++j) {
      const double n = (*amplitude)[j];
      const double half = 0.5 * (*spacing)[j];
      if (n < half) continue;
      if (!bad.empty()) bad += ", ";
      bad += std::string(kAxis[static_cast<std::size_t>(j)]) + ": " + format_number(n) +
             " m >= " + format_number(half) + " m";
    }
    if (!bad.empty()) {
      r.ctx().error(r.key_pos("amplitude_m"), r.key_path("amplitude_m"),
                    "must be < spacing_m / 2 (" + bad +
                        "): the vibrating sensor would reach F0 or Fj");
    }
  }
  if (auto f = r.vec3("frequency_hz", Need::kRequired, true, positive())) {
    c.geometry.frequency_hz = *f;
  }
  c.geometry.phase_rad.setZero();
  if (auto ph = r.vec3("phase_rad", Need::kOptional, true, any_value())) c.geometry.phase_rad = *ph;
  parse_adc(r, c.adc);
  c.scale = c.adc.scale();
  if (auto s = r.string("calibration", Need::kOptional)) {
    if (s->empty()) {
      r.ctx().error(r.key_pos("calibration"), r.key_path("calibration"),
                    "must name a file (omit the key for no calibration)");
    } else {
      const std::filesystem::path p(*s);
      const Pos at = r.key_pos("calibration");
      c.calibration_line = at.line;
      c.calibration_column = at.column;
      c.calibration_file =
          p.is_absolute() ? p : (std::filesystem::path(r.ctx().file()).parent_path() / p);
    }
  }
  return r.ctx().count() == errors_before;
}

void parse_clusters(Context& ctx, const toml::array& array, Pos array_pos, Config& cfg) {
  if (array.empty()) {
    ctx.error(array_pos, "cluster", "at least one [[cluster]] is required");
    return;
  }
  std::map<std::uint16_t, int> first_line;  // id -> line of its id key
  for (std::size_t i = 0; i < array.size(); ++i) {
    const toml::node& n = *array.get(i);
    const std::string path = "cluster[" + std::to_string(i) + "]";
    const toml::table* t = n.as_table();
    if (t == nullptr) {
      ctx.error(pos_of(n.source()), path, "expected a table, got " + type_name(n));
      continue;
    }
    TableReader r(ctx, *t, path, pos_of(t->source()), "[[cluster]] (" + path + ")");
    ClusterConfig c;
    const bool good = parse_cluster(r, c, cfg.can);
    r.finish();
    if (const auto* id_node = t->get_as<std::int64_t>("id")) {
      const std::int64_t id_value = id_node->get();
      if (id_value >= 0 && id_value <= 65535) {
        const auto id = static_cast<std::uint16_t>(id_value);
        const Pos p = r.key_pos("id");
        const auto [it, inserted] = first_line.emplace(id, p.line);
        if (!inserted) {
          ctx.error(p, r.key_path("id"),
                    "duplicate cluster id " + std::to_string(id) + " (already used at line " +
                        std::to_string(it->second) + ")");
          continue;
        }
      }
    }
    if (good) cfg.clusters.push_back(std::move(c));
  }
}

enum class Shape { kTable, kArrayOfTables };

struct Section {
  std::string_view name;
  Shape shape;
  bool required;
  // kTable sections:
  void (*parse_table)(TableReader&, Config&);
};

// The top-level tables the configuration understands, in parse order (not file order: [can]
// comes before [[cluster]] because it holds the clusters' ADC defaults). Future tables
// ([calibration]) are added here; anything not listed is reported as unknown.
constexpr std::array<Section, 7> kSections = {{
    {"estimator", Shape::kTable, true, &parse_estimator},
    {"sensor", Shape::kTable, true, &parse_sensor},
    {"can", Shape::kTable, false, &parse_can},
    {"daemon", Shape::kTable, false, &parse_daemon},
    {"fdir", Shape::kTable, false, &parse_fdir},
    {"filter", Shape::kTable, false, &parse_filter},
    {"cluster", Shape::kArrayOfTables, true, nullptr},
}};

Config parse_document(Context& ctx, const toml::table& root) {
  Config cfg;
  cfg.source = ctx.file();
  // Sensor fault detection is on unless [fdir] enabled = false.
  cfg.estimator.fdir.enabled = true;
  TableReader top(ctx, root, "", Pos{1, 1}, "the top level");
  for (const Section& s : kSections) {
    const std::string display = s.shape == Shape::kTable ? "[" + std::string(s.name) + "]"
                                                         : "[[" + std::string(s.name) + "]]";
    const toml::node* n =
        top.get(s.name, s.required ? Need::kRequired : Need::kOptional,
                s.shape == Shape::kTable ? "table " + display : "array of tables " + display);
    if (n == nullptr) continue;
    if (s.shape == Shape::kTable) {
      const toml::table* t = n->as_table();
      if (t == nullptr) {
        top.type_error(s.name, "a table (" + display + ")", *n);
        continue;
      }
      TableReader r(ctx, *t, std::string(s.name), pos_of(t->source()), display);
      s.parse_table(r, cfg);
      r.finish();
    } else {
      const toml::array* a = n->as_array();
      if (a == nullptr || !(a->empty() || a->is_array_of_tables())) {
        top.type_error(s.name, "an array of tables (" + display + ")", *n);
        continue;
      }
      parse_clusters(ctx, *a, top.key_pos(s.name), cfg);
    }
  }
  top.finish();
  // With FDIR, a saturated or faulted sensor in a frame's status excludes that sensor, not the
  // frame ([can] reject_saturated / reject_sensor_fault then say which status counts).
  cfg.can.intake.exclude_flagged_sensors = cfg.estimator.fdir.enabled;
  return cfg;
}

}  // namespace

namespace {

/// The motion-model filter cannot average static sensor errors (scale factor, cross-axis,
/// bias) away: on sensors that have them uncalibrated it opens on nearly every step and
/// follows the per-sample estimates, and with ml, whose covariance assumes calibrated
/// sensors, its sigma comes out too small (docs/estimators.md, section 7). A warning at the
/// [filter] mode key when the filter is on and a cluster without a calibration file is
/// assumed to have such errors.
void warn_filter_on_uncalibrated_sensors(Config& cfg, const toml::table& root,
                                         std::string_view source) {
  if (cfg.filter.mode == FilterMode::kOff) return;
  const SensorUncertainty& s = cfg.estimator.sensor;
  if (s.scale_sigma <= 0.0 && s.cross_axis_sigma <= 0.0 && s.bias_sigma_mps2 <= 0.0) return;
  std::string ids;
  for (const ClusterConfig& c : cfg.clusters)
    if (c.calibration_file.empty()) ids += (ids.empty() ? "" : ", ") + std::to_string(c.id);
  if (ids.empty()) return;
  const toml::node* mode = root.at_path("filter.mode").node();
  const int line = mode != nullptr ? static_cast<int>(mode->source().begin.line) : 0;
  const int column = mode != nullptr ? static_cast<int>(mode->source().begin.column) : 0;
  const auto g = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return std::string(buf);
  };
  cfg.warnings.push_back(ConfigDiagnostic{
      std::string(source), line, column, "filter.mode",
      "\"" + std::string(to_string(cfg.filter.mode)) + "\" on uncalibrated sensors: cluster(s) " +
          ids + " have no calibration file and [sensor] assumes static errors (scale " +
          g(s.scale_sigma) + ", cross-axis " + g(s.cross_axis_sigma) + ", bias " +
          g(s.bias_sigma_mps2) +
          " m/s^2). The filter cannot average static errors away: on these sensors it follows "
          "the per-sample estimates and gains nothing (and with method ml, whose sigma assumes "
          "calibrated sensors, its sigma is too small). Calibrate the clusters "
          "(docs/calibration.md) or use mode = \"off\" (docs/estimators.md, section 7)"});
}

}  // namespace

Config parse_config(std::string_view text, std::string_view source_name) {
  Context ctx{std::string(source_name)};
  toml::table root;
  try {
    root = toml::parse(text, source_name);
  } catch (const toml::parse_error& e) {
    ctx.error(pos_of(e.source()), "", "TOML syntax error: " + std::string(e.description()));
    throw ConfigError(ConfigError::Kind::kInvalid, ctx.take());
  }
  Config cfg = parse_document(ctx, root);
  if (!ctx.ok()) throw ConfigError(ConfigError::Kind::kInvalid, ctx.take());
  warn_filter_on_uncalibrated_sensors(cfg, root, source_name);
  return cfg;
}

Config load_config(const std::filesystem::path& file) {
  const std::string name = file.string();
  fileio::FileContents contents;
  try {
    contents = fileio::read_regular_file(file, "configuration file");
  } catch (const fileio::FileError& e) {
    // The message starts with the path, which the diagnostic names already.
    std::string what = e.what();
    if (what.rfind(name + ": ", 0) == 0) what.erase(0, name.size() + 2);
    throw ConfigError(ConfigError::Kind::kCannotOpen, {ConfigDiagnostic{name, 0, 0, "", what}});
  }
  Config cfg = parse_config(contents.text, name);
  if (std::string why = fileio::permission_warning(contents.info); !why.empty()) {
    cfg.warnings.push_back(ConfigDiagnostic{name, 0, 0, "", "configuration file is " + why});
  }
  return cfg;
}

}  // namespace gyroless
