// The [filter] table: the motion-model filter over the fused estimates (docs/configuration.md,
// docs/estimators.md "7. The motion-model filter and smoother").
#include "reader.hpp"

namespace gyroless::config_detail {

void parse_filter(TableReader& r, Config& cfg) {
  FilterOptions& f = cfg.filter;
  if (auto m = r.enumeration("mode", Need::kOptional, kFilterModeNames, kAllFilterModes)) {
    f.mode = *m;
  }
  if (auto v = r.real("jerk_radps3", Need::kOptional, within(1.0, 1e9, "rad/s^3"))) {
    f.jerk_radps3 = *v;
  }
  if (auto v = r.real("bandwidth_hz", Need::kOptional, within(0.01, 1e4, "Hz"))) {
    f.bandwidth_hz = *v;
  }
  if (auto v = r.real("sustained_crackle_radps5", Need::kOptional, within(1.0, 1e18, "rad/s^5"))) {
    f.sustained_crackle_radps5 = *v;
  }
  if (auto v = r.real("innovation_false_alarm", Need::kOptional, within(1e-12, 0.1, ""))) {
    f.innovation_false_alarm = *v;
  }
  if (auto v = r.real("reset_gap_s", Need::kOptional, within(1e-4, 60.0, "s"))) {
    f.reset_gap_s = *v;
  }
  if (auto v = r.real("static_bias_time_s", Need::kOptional, within(0.0, 10.0, "s"))) {
    f.static_bias_time_s = *v;
  }
}

}  // namespace gyroless::config_detail
