// The [[cluster]] array: each cluster's id, mount, geometry, ADC (over the [can] defaults) and
// calibration file, and ids that repeat (docs/configuration.md, "[[cluster]]").
#include "reader.hpp"

#include <array>
#include <filesystem>
#include <map>
#include <string>
#include <utility>

namespace gyroless::config_detail {

namespace {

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

}  // namespace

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

}  // namespace gyroless::config_detail
