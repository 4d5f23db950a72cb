#include "gyroless/pipeline/can_log.hpp"

#include "gyroless/pipeline/health.hpp"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>

namespace gyroless {

std::uint64_t log_timestamp_us(double t) noexcept {
  if (!(t > 0.0) || !std::isfinite(t)) return 0;
  const double us = std::round(t * 1e6);
  if (us >= 1.8e19) return 0;
  return static_cast<std::uint64_t>(us);
}

CanLogWriter::CanLogWriter(std::filesystem::path final_path, const Config& config)
    : PartialOutputFile(std::move(final_path), {}),
      writer_(stream()),
      rates_(config.rate_output_options()),
      health_(config.can.output.node_id),
      iface_(config.can.output_iface()),
      health_grid_(config.can.health_period_s),
      clusters_(config.clusters.size()) {}

bool CanLogWriter::put(std::uint64_t ts, const can::Frame& f) noexcept {
  if (failed()) return false;
  if (!writer_.write(ts, iface_, f)) {
    fail(errno != 0 ? errno : EIO);
    return false;
  }
  return true;
}

bool CanLogWriter::write(const Estimate& e, const can::RollValue* roll) noexcept {
  std::array<can::Frame, can::RateOutput::kMaxFrames> out;
  const std::size_t k = rates_.encode(e, out, roll);
  const std::uint64_t ts = log_timestamp_us(e.t);
  for (std::size_t i = 0; i < k; ++i) {
    if (!put(ts, out[i])) return false;
  }
  ++estimates_;
  return true;
}

bool CanLogWriter::write_health(double t, can::Health page,
                                std::span<const can::HealthEntry> entries) noexcept {
  // entries has one entry per configured cluster (clusters_ of them).
  const can::Frame f =
      encode_health_page(health_, page, entries.first(std::min(entries.size(), clusters_)));
  // The grid t0 + k * period from the first health frame on, skipping periods without
  // estimates.
  health_grid_.advance(t);
  if (!put(log_timestamp_us(t), f)) return false;
  ++health_frames_;
  return true;
}

}  // namespace gyroless
