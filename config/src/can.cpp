// The [can] table: the interfaces, the node, the intake's checks, the output's identifiers and
// periods, and the ADC defaults of every cluster (docs/configuration.md, "[can]").
#include "reader.hpp"

#include "gyroless/can/candump.hpp"

#include <algorithm>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless::config_detail {

namespace {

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

}  // namespace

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

}  // namespace gyroless::config_detail
