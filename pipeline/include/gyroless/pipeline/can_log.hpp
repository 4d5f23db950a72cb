// The replay's candump output (docs/file-formats.md, "Output candump log"): the frames the
// daemon would send for each fused estimate, CANaerospace + rate state + the filter's roll
// state (can::RateOutput), and a health frame every [can] health_period_s of sample time, as
// a can-utils candump log.
#pragma once

#include "gyroless/can/candump.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/config/config.hpp"
#include "gyroless/pipeline/period_grid.hpp"
#include "gyroless/pipeline/rates_csv.hpp"

#include <filesystem>
#include <span>
#include <string>

namespace gyroless {

/// candump log time stamp of a sample time: round(t * 1e6) µs, 0 for t < 0 or not finite.
std::uint64_t log_timestamp_us(double t) noexcept;

class CanLogWriter : public PartialOutputFile {
 public:
  /// Creates "<final>.partial" (see PartialOutputFile); frames go out on the configuration's
  /// output interface with its node id, identifiers and switches.
  CanLogWriter(std::filesystem::path final_path, const Config& config);

  /// Writes the frames of one estimate (0 .. 9, none for an invalid estimate's CANaerospace
  /// messages), time-stamped log_timestamp_us(e.t); with `roll` (the filter's roll angle and
  /// its sigma) also its CANaerospace message and the roll-state frame. Never allocates; false
  /// once a write failed.
  bool write(const Estimate& e, const can::RollValue* roll = nullptr) noexcept;

  /// Whether a health frame is due at sample time t: at the first estimate, then on the grid
  /// t0 + k * health_period_s (PeriodGrid: computed, not accumulated).
  bool health_due(double t) const noexcept { return health_grid_.due(t); }
  /// Writes one health frame at sample time t: `page` holds the state and the counters,
  /// `entries` one entry per configured cluster; the page's entries are taken from it.
  bool write_health(double t, can::Health page, std::span<const can::HealthEntry> entries) noexcept;

  std::uint64_t rows() const noexcept { return estimates_; }  // estimates written
  std::uint64_t frames() const noexcept { return writer_.lines(); }
  std::uint64_t health_frames() const noexcept { return health_frames_; }

 private:
  bool put(std::uint64_t ts, const can::Frame& f) noexcept;

  can::CandumpWriter writer_;
  can::RateOutput rates_;
  can::HealthOutput health_;
  std::string iface_;
  PeriodGrid health_grid_;
  std::size_t clusters_;
  std::uint64_t estimates_{0};
  std::uint64_t health_frames_{0};
};

}  // namespace gyroless
