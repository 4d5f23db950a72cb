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
  // 0 (off), or a loop slower than a few samples of any rate the daemon runs at: shorter, the
  // estimate of a static error is all noise (estimators.md section 7).
  const Check off_or_slow = [](double v) {
    if (v == 0.0 || (v >= 0.005 && v <= 10.0)) return std::string();
    return "must be 0 (off) or within [0.005, 10] s (got " + format_number(v) + ")";
  };
  if (auto v = r.real("static_bias_time_s", Need::kOptional, off_or_slow)) {
    f.static_bias_time_s = *v;
  }
}

}  // namespace gyroless::config_detail
