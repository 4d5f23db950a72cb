// The [fdir] table: sensor fault detection, isolation and recovery (docs/configuration.md).
#include "reader.hpp"

namespace gyroless::config_detail {

void parse_fdir(TableReader& r, Config& cfg) {
  FdirOptions& f = cfg.estimator.fdir;
  if (auto v = r.boolean("enabled", Need::kOptional)) f.enabled = *v;
  if (auto v = r.real("false_alarm", Need::kOptional, within(0.0, 0.01, ""))) f.false_alarm = *v;
  if (auto v = r.integer("isolate_failures", Need::kOptional, 1, 32)) {
    f.isolate_failures = static_cast<int>(*v);
  }
  if (auto v = r.integer("isolate_window", Need::kOptional, 1, 32)) {
    f.isolate_window = static_cast<int>(*v);
  }
  if (f.isolate_failures > f.isolate_window) {
    r.ctx().error(r.key_pos("isolate_failures"), r.key_path("isolate_failures"),
                  "must be <= isolate_window (" + std::to_string(f.isolate_window) +
                      "): a sensor could never be isolated");
  }
  if (auto v = r.integer("readmit_samples", Need::kOptional, 1, 1000000)) {
    f.readmit_samples = static_cast<int>(*v);
  }
  if (auto v = r.integer("latch_after", Need::kOptional, 0, 1000)) {
    f.latch_after = static_cast<int>(*v);
  }
  if (auto v = r.integer("stuck_samples", Need::kOptional, 0, 100000)) {
    f.stuck_samples = static_cast<int>(*v);
  }
}

}  // namespace gyroless::config_detail
