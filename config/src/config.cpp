// TOML configuration parser (docs/configuration.md).
//
// Structure: one "section" parser per top-level table, registered in kSections; each reads its
// keys through a TableReader, which records the keys it knows so that everything else in the
// table is reported as unknown. Parsers never stop at the first problem: each one reads every
// key it knows, validates what it can and records a diagnostic for the rest, so one run reports
// every problem in the file. Adding a table ([can], [daemon], [calibration]) = one parse
// function + one kSections entry + the fields in Config. The larger tables' parsers have files
// of their own (can.cpp, cluster.cpp, fdir.cpp, filter.cpp; declared in reader.hpp).
#include "gyroless/config/config.hpp"

#include "reader.hpp"

#include "gyroless/fileio/read.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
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
