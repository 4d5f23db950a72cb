#include "filter_log.hpp"

#include <string_view>

namespace gyroless {

void log_filter_activity(spdlog::logger& log, const FilterActivity& a, bool whole_run) {
  constexpr std::string_view kWhy =
      "the motion model does not explain them, and the output follows the per-sample estimates "
      "(check the clusters' calibration and [sensor] noise; docs/estimators.md, section 7)";
  const bool unexplained = a.model_unexplained();
  if (whole_run || !unexplained) {
    log.info("filter: {} estimates fused, {} with the process noise opened ({:.1f} %), {} restarts",
             a.fused, a.opened, 100.0 * a.opened_share(), a.restarts);
  }
  if (!unexplained) return;
  if (whole_run) {
    log.warn("filter: the process noise was opened on {:.1f} % of the estimates: {}",
             100.0 * a.opened_share(), kWhy);
  } else {
    log.warn("filter: the process noise was opened on {:.1f} % of the last {} estimates: {}",
             100.0 * a.opened_share(), a.fused, kWhy);
  }
}

}  // namespace gyroless
